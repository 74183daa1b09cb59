//! `npr train` under interruption, contention and a full disk, as separate processes: killed
//! with SIGKILL at seeded random moments (inside checkpoint writes too) it resumes to the
//! uninterrupted run's weights and log bit for bit; a second run on a busy output folder is
//! refused and a killed run's lock is taken over; a checkpoint write that runs out of space
//! fails with an error naming the file and leaves the previous checkpoint loadable.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use candle_core::Device;
use npr_nets::PoseNets;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// 14 training poses of a 1229-vertex body (and 2 held out): a step takes a fraction of a
/// second, so a run is mostly start-up, steps and checkpoint writes.
fn poses() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/body/test-00.poseset.gz")
}

/// `npr train` on [`poses`] for `steps` steps into `out`, a checkpoint after every step.
fn train(out: &Path, steps: u64) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_npr"));
    cmd.args(["train", "--poses"])
        .arg(poses())
        .args([
            "--held-out",
            "2",
            "--eval-every",
            "5",
            "--checkpoint-every",
            "1",
        ])
        .args([
            "--steps",
            &steps.to_string(),
            "--seed",
            "3",
            "--quiet",
            "--out",
        ])
        .arg(out)
        .env("RUST_BACKTRACE", "0");
    cmd
}

fn run_to_end(mut cmd: Command) {
    let o = cmd.output().unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The final weights and configuration, and the log without its wall-clock field.
fn result(out: &Path) -> (Vec<u8>, Vec<u8>, Vec<serde_json::Value>) {
    let model = out.join("model");
    let log = std::fs::read_to_string(out.join("train-log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("train_seconds");
            v
        })
        .collect();
    (
        std::fs::read(model.join("nets.safetensors")).unwrap(),
        std::fs::read(model.join("nets.json")).unwrap(),
        log,
    )
}

/// The checkpoint `checkpoints/latest` names, checked whole: its state parses, its networks load
/// and its optimizer moments are a complete safetensors file. `None` before the first one.
fn latest_checkpoint(out: &Path) -> Option<(PathBuf, u64)> {
    let root = out.join("checkpoints");
    let name = std::fs::read_to_string(root.join("latest")).ok()?;
    let dir = root.join(name.trim());
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("state.json")).unwrap())
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    PoseNets::load(&dir.join("nets.safetensors"), &Device::Cpu)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let adam = std::fs::read(dir.join("adam.safetensors")).unwrap();
    safetensors::SafeTensors::deserialize(&adam)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    Some((dir, state["step"].as_u64().unwrap()))
}

/// Whether a checkpoint write is under way (or was, when the run died): a temporary sibling of
/// `write_dir_atomically` in `parent`, the folder that holds the checkpoint.
fn write_in_progress(parent: &Path) -> bool {
    std::fs::read_dir(parent).is_ok_and(|entries| {
        entries
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .any(|n| n.ends_with(".tmp") || n.ends_with(".old"))
    })
}

/// Kills `child` at a moment drawn from `rng`: in a third of the lives at 50–400 ms (mostly in
/// start-up); otherwise once 1–3 checkpoint writes have begun (`writing` polled every 200 µs),
/// either inside that write (0–0.5 ms in) or 5–60 ms after it began. Counting writes instead of
/// milliseconds bounds what a life gets done whatever the machine's speed, so the runs do not
/// finish before the last kill. `false` when the child had already ended.
fn kill_at_a_seeded_moment(
    child: &mut Child,
    rng: &mut ChaCha8Rng,
    life: usize,
    writing: &dyn Fn() -> bool,
) -> bool {
    let sleep = std::thread::sleep;
    match life % 3 {
        0 => sleep(Duration::from_millis(rng.random_range(50..400))),
        kind => {
            let writes = rng.random_range(1..=3);
            let (mut seen, mut was) = (0, false);
            let start = Instant::now();
            while seen < writes && start.elapsed() < Duration::from_secs(60) {
                let now = writing();
                seen += usize::from(now && !was);
                was = now;
                if child.try_wait().unwrap().is_some() {
                    return false;
                }
                sleep(Duration::from_micros(200));
            }
            sleep(if kind == 1 {
                Duration::from_micros(rng.random_range(0..500))
            } else {
                Duration::from_millis(rng.random_range(5..60))
            });
        }
    }
    if child.try_wait().unwrap().is_some() {
        return false;
    }
    kill(child);
    true
}

fn kill(child: &mut Child) {
    child.kill().unwrap();
    child.wait().unwrap();
}

/// Waits until `done` holds (polling), panicking after `limit`.
fn wait_for(limit: Duration, what: &str, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn training_killed_at_random_moments_resumes_to_the_uninterrupted_result() {
    const STEPS: u64 = 40;
    const KILLS: usize = 20;
    let root = tempfile::tempdir().unwrap();
    let (straight, killed) = (root.path().join("straight"), root.path().join("killed"));
    run_to_end(train(&straight, STEPS));

    let checkpoints = killed.join("checkpoints");
    let mut rng = ChaCha8Rng::seed_from_u64(20261217);
    let (mut mid_write, mut steps_seen) = (0, Vec::new());
    for life in 0..KILLS {
        let mut child = train(&killed, STEPS)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        if !kill_at_a_seeded_moment(&mut child, &mut rng, life, &|| {
            write_in_progress(&checkpoints)
        }) {
            break;
        }
        mid_write += usize::from(write_in_progress(&checkpoints));
        steps_seen.push(latest_checkpoint(&killed).map_or(0, |(_, step)| step));
    }
    assert_eq!(
        steps_seen.len(),
        KILLS,
        "the run ended before {KILLS} kills"
    );
    eprintln!(
        "{KILLS} kills, {mid_write} during a checkpoint write; checkpoint step after each: \
         {steps_seen:?}"
    );
    assert!(
        mid_write >= 4,
        "only {mid_write} kills fell inside a checkpoint write"
    );
    assert!(
        steps_seen.windows(2).all(|w| w[0] <= w[1]),
        "a checkpoint went backwards: {steps_seen:?}"
    );
    assert!(
        *steps_seen.last().unwrap() > 0,
        "no kill came after the first checkpoint: {steps_seen:?}"
    );
    run_to_end(train(&killed, STEPS));
    let (a, b) = (result(&straight), result(&killed));
    assert!(a.0 == b.0, "weights differ after {KILLS} kills");
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2, "logs differ");
    assert_eq!(a.2.len(), (STEPS / 5) as usize);
}

#[test]
fn a_second_run_on_a_busy_folder_is_refused_and_a_killed_runs_lock_is_taken_over() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("run");
    let mut first = train(&out, 1000)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for(Duration::from_secs(120), "the first checkpoint", || {
        out.join("checkpoints/latest").is_file()
    });
    let second = train(&out, 1000).output().unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success());
    assert!(
        stderr.contains("another run is writing to this folder")
            && stderr.contains(&format!("pid {}", first.id())),
        "{stderr}"
    );
    assert!(first.try_wait().unwrap().is_none(), "the first run goes on");
    kill(&mut first);
    // The killed run leaves its lock file but not the lock.
    let mut third = train(&out, 1000)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(third.stdout.take().unwrap()).lines();
    let resumed = lines
        .by_ref()
        .map_while(|l| l.ok())
        .find(|l| l.starts_with("resuming from step"));
    kill(&mut third);
    assert!(resumed.is_some(), "the third run did not resume");
}

/// Starts a `steps`-step `npr train` into `out`, kills it once two checkpoints exist and returns
/// the latest one (checked whole) with its step.
fn killed_after_two_checkpoints(out: &Path, steps: u64) -> (PathBuf, u64) {
    let mut child = train(out, steps)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for(Duration::from_secs(120), "two checkpoints", || {
        std::fs::read_to_string(out.join("checkpoints/latest"))
            .is_ok_and(|n| n.trim() >= "step-00000002")
    });
    kill(&mut child);
    latest_checkpoint(out).unwrap()
}

/// A file-size limit stands in for a full disk (`ulimit -f`, with SIGXFSZ ignored so the
/// write fails with EFBIG instead of killing the process): the checkpoint write fails with an
/// error naming the file, the previous checkpoint stays as it was and loads, and once space is
/// back the run resumes to the uninterrupted result.
#[test]
fn a_checkpoint_write_on_a_full_disk_fails_clearly_and_keeps_the_previous_checkpoint() {
    const STEPS: u64 = 10;
    let root = tempfile::tempdir().unwrap();
    let (straight, limited) = (root.path().join("straight"), root.path().join("limited"));
    run_to_end(train(&straight, STEPS));

    let (dir, step) = killed_after_two_checkpoints(&limited, STEPS);
    let before: Vec<Vec<u8>> = ["state.json", "nets.safetensors", "adam.safetensors"]
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap())
        .collect();
    assert!(step < STEPS);

    // 512 KiB: less than one network file (about 780 kB), more than the log.
    let program = train(&limited, STEPS);
    let args: Vec<String> = std::iter::once(program.get_program())
        .chain(program.get_args())
        .map(|a| format!("'{}'", a.to_str().unwrap()))
        .collect();
    let o = Command::new("bash")
        .arg("-c")
        .arg(format!(
            "ulimit -f 512; trap '' XFSZ; exec {}",
            args.join(" ")
        ))
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the limited run succeeded: {stderr}");
    assert!(
        stderr.contains("File too large") && stderr.contains("nets.safetensors"),
        "{stderr}"
    );
    let (after_dir, after_step) = latest_checkpoint(&limited).unwrap();
    assert_eq!((&after_dir, after_step), (&dir, step));
    for (f, bytes) in ["state.json", "nets.safetensors", "adam.safetensors"]
        .iter()
        .zip(&before)
    {
        assert!(std::fs::read(dir.join(f)).unwrap() == *bytes, "{f} changed");
    }
    run_to_end(train(&limited, STEPS));
    let (a, b) = (result(&straight), result(&limited));
    assert!(a.0 == b.0, "weights differ after the failed write");
    assert_eq!(a.2, b.2, "logs differ");
}

/// `npr` with `args`, quiet about its progress.
fn npr(args: &[&str], paths: &[(&str, &Path)]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_npr"));
    cmd.args(args).env("RUST_BACKTRACE", "0");
    for (flag, path) in paths {
        cmd.arg(flag).arg(path);
    }
    cmd
}

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

/// Every file of `dir` (not below it), by name.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| {
            let e = e.unwrap();
            e.file_type().unwrap().is_file().then(|| {
                (
                    e.file_name().to_string_lossy().into_owned(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
        })
        .collect();
    out.sort();
    out
}

/// A model folder trained for two steps, copied to `copies` (their `model/`).
fn trained_model(root: &Path, copies: &[&Path]) {
    let base = root.join("base");
    run_to_end(train(&base, 2));
    for copy in copies {
        let dest = copy.join("model");
        std::fs::create_dir_all(&dest).unwrap();
        for (name, bytes) in files(&base.join("model")) {
            std::fs::write(dest.join(name), bytes).unwrap();
        }
    }
}

/// Kills `command(dir)` `KILLS` times at seeded moments ([`kill_at_a_seeded_moment`], a third
/// of them inside a checkpoint write in `result(dir)`), resumes it to the end, and checks that `result`
/// then holds what an uninterrupted run wrote there, byte for byte. Returns the kills that fell
/// inside a checkpoint write.
fn killed_fit_equals_straight(
    straight: &Path,
    killed: &Path,
    command: impl Fn(&Path) -> Command,
    result: impl Fn(&Path) -> PathBuf,
) -> usize {
    const KILLS: usize = 20;
    run_to_end(command(straight));
    let checkpoint_parent = result(killed);
    let writing = || write_in_progress(&checkpoint_parent);
    let mut rng = ChaCha8Rng::seed_from_u64(20261218);
    let mut mid_write = 0;
    for life in 0..KILLS {
        let mut child = command(killed)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        assert!(
            kill_at_a_seeded_moment(&mut child, &mut rng, life, &writing),
            "the fit ended before {KILLS} kills (life {life})"
        );
        mid_write += usize::from(writing());
    }
    run_to_end(command(killed));
    let (a, b) = (files(&result(straight)), files(&result(killed)));
    let names = |f: &[(String, Vec<u8>)]| f.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b));
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{name} differs after {KILLS} kills");
    }
    mid_write
}

#[test]
fn a_refinement_fit_killed_at_random_moments_resumes_to_the_uninterrupted_result() {
    let root = tempfile::tempdir().unwrap();
    let (straight, killed) = (root.path().join("straight"), root.path().join("killed"));
    trained_model(root.path(), &[&straight, &killed]);
    let target = assets().join("body/test-10.poseset.gz");
    let mid_write = killed_fit_equals_straight(
        &straight,
        &killed,
        |dir| {
            npr(
                &["refine", "--steps", "40", "--checkpoint-every", "1"],
                &[
                    ("--model", &dir.join("model")),
                    ("--target", &target),
                    ("--poses", &poses()),
                ],
            )
        },
        |dir| dir.join("model/refined/test-10"),
    );
    eprintln!("refinement: 20 kills, {mid_write} inside a checkpoint write");
    assert!(
        mid_write >= 4,
        "only {mid_write} kills inside a checkpoint write"
    );
}

#[test]
fn a_diffusion_training_killed_at_random_moments_resumes_to_the_uninterrupted_result() {
    let root = tempfile::tempdir().unwrap();
    let (straight, killed) = (root.path().join("straight"), root.path().join("killed"));
    trained_model(root.path(), &[&straight, &killed]);
    let mid_write = killed_fit_equals_straight(
        &straight,
        &killed,
        |dir| {
            npr(
                &[
                    "train-diffusion",
                    "--steps",
                    "100",
                    "--batch",
                    "4",
                    "--checkpoint-every",
                    "1",
                ],
                &[("--model", &dir.join("model")), ("--poses", &poses())],
            )
        },
        |dir| dir.join("model/diffusion"),
    );
    eprintln!("diffusion: 20 kills, {mid_write} inside a checkpoint write");
    assert!(
        mid_write >= 4,
        "only {mid_write} kills inside a checkpoint write"
    );
}

/// Makes `dir` refuse new entries: `chmod 555`, or `chattr +i` for root (whom permissions do
/// not stop). `false` when neither is possible here (the caller skips).
fn set_read_only(dir: &Path, read_only: bool) -> bool {
    let root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    let status = if root {
        Command::new("chattr")
            .arg(if read_only { "+i" } else { "-i" })
            .arg(dir)
            .status()
    } else {
        Command::new("chmod")
            .arg(if read_only { "555" } else { "755" })
            .arg(dir)
            .status()
    };
    status.is_ok_and(|s| s.success())
}

/// A checkpoint folder that became read-only: the next checkpoint write fails with an error
/// naming the folder, the previous checkpoint stays as it was, and once writable again the run
/// resumes to the uninterrupted result.
#[test]
fn a_read_only_checkpoint_folder_fails_clearly_and_keeps_the_previous_checkpoint() {
    const STEPS: u64 = 10;
    let root = tempfile::tempdir().unwrap();
    let (straight, limited) = (root.path().join("straight"), root.path().join("read-only"));
    run_to_end(train(&straight, STEPS));
    let (dir, step) = killed_after_two_checkpoints(&limited, STEPS);
    let before = std::fs::read(dir.join("nets.safetensors")).unwrap();
    let checkpoints = limited.join("checkpoints");
    if !set_read_only(&checkpoints, true) {
        eprintln!(
            "skipped: cannot make {} read-only here",
            checkpoints.display()
        );
        return;
    }
    let o = train(&limited, STEPS).output().unwrap();
    assert!(set_read_only(&checkpoints, false));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the run wrote into a read-only folder");
    assert!(
        stderr.contains(&checkpoints.display().to_string()),
        "the error does not name the folder: {stderr}"
    );
    assert_eq!(latest_checkpoint(&limited).unwrap(), (dir.clone(), step));
    assert!(std::fs::read(dir.join("nets.safetensors")).unwrap() == before);
    run_to_end(train(&limited, STEPS));
    let (a, b) = (result(&straight), result(&limited));
    assert!(a.0 == b.0, "weights differ after the failed write");
    assert_eq!(a.2, b.2, "logs differ");
}
