//! `npr report` end to end on each input kind it reads: a mesh file with animation clips, a pose
//! cache, and a name of no known kind.

use std::path::{Path, PathBuf};
mod common;

use common::npr;

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

fn vertex_lines(obj: &Path) -> Vec<String> {
    std::fs::read_to_string(obj)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("v "))
        .map(str::to_owned)
        .collect()
}

#[test]
fn reports_a_pose_cache_template_and_how_far_its_poses_move() {
    let out = tempfile::tempdir().unwrap();
    let cache = assets().join("body/test-source.poseset.gz");
    let set = npr_data::PoseSet::read_cache_gz(&cache).unwrap();
    let run = npr(&[
        "report",
        cache.to_str().unwrap(),
        "--out",
        out.path().to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let poses_line = stdout
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("{} poses:", set.len())))
        .unwrap_or_else(|| panic!("no pose summary in:\n{stdout}"));
    let displacement: f64 = poses_line
        .split("max vertex displacement ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        displacement > 0.01 && displacement < 2.0,
        "{poses_line}: posed bodies move by a fraction of the unit cube"
    );
    // Named by the cache's stem, without `.poseset`; the last pose in the template's frame.
    let rest = vertex_lines(&out.path().join("test-source.normalized.obj"));
    let last = vertex_lines(&out.path().join("test-source.last-pose.obj"));
    assert_eq!(rest.len(), set.template().vertex_count());
    assert_eq!(last.len(), rest.len());
    assert_ne!(last, rest);
}

#[test]
fn reports_each_clip_of_an_animated_gltf() {
    let out = tempfile::tempdir().unwrap();
    let fox = assets().join("gltf/Fox.glb");
    let run = npr(&[
        "report",
        fox.to_str().unwrap(),
        "--frames",
        "3",
        "--out",
        out.path().to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stdout}");
    for clip in ["Survey", "Walk", "Run"] {
        assert!(
            stdout.contains(&format!("clip '{clip}'")) && stdout.contains("3 frames"),
            "{clip} missing in:\n{stdout}"
        );
        assert!(
            out.path()
                .join(format!("Fox.{clip}.last-frame.obj"))
                .is_file()
        );
    }
}

#[test]
fn refuses_a_file_of_no_known_kind_naming_it_and_the_kinds_it_reads() {
    let out = tempfile::tempdir().unwrap();
    let odd = out.path().join("poses.txt");
    std::fs::write(&odd, "not a mesh").unwrap();
    let run = npr(&[
        "report",
        odd.to_str().unwrap(),
        "--out",
        out.path().to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("poses.txt"), "{stderr}");
    assert!(stderr.contains(".poseset"), "{stderr}");
}
