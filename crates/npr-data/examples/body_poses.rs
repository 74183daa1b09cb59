//! Pose-sampler diagnostics: statistics over sampled poses, optionally OBJ exports for a look.
//!
//! `cargo run --release -p npr-data --example body_poses -- [POSES] [OUT_DIR]` prints, for each
//! sampler (main and broad with the training seed, wide with the out-of-distribution seed) and the first
//! POSES (300) draws, the [`pose_statistics`] of the raw draws and of the plausible
//! (rejection-filtered) poses on the default identity, the rejection count, the
//! [`joint_angle_statistics`] against the main ranges, and the statistics of the plausible poses
//! on the two heaviest test identities, at full resolution; with OUT_DIR it writes the first 12
//! plausible poses of each sampler and every fifth test identity at rest as OBJ. Needs
//! `cargo xtask fetch-data`.

use npr_data::anny::benchmark::{BenchmarkConfig, Resolution};
use npr_data::anny::pose_stats::{Regions, joint_angle_statistics, pose_statistics};
use npr_data::anny::{AnnyModel, MAIN_JOINT_LIMITS, MacroParams, PoseSampler, SamplerKind, fetch};
use npr_io::obj::write_obj;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(300);
    let out = args.get(2).map(std::path::PathBuf::from);
    let model = AnnyModel::load(fetch::data_root(&fetch::dir_in(std::path::Path::new(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../.."),
    ))))?;
    let config = BenchmarkConfig::default();
    let regions = Regions::new(model.rig(), model.weights());
    let default = MacroParams::default();
    let identities = config.identities();
    let mut heaviest: Vec<(usize, &MacroParams)> = identities.iter().enumerate().collect();
    heaviest.sort_by(|a, b| b.1.weight.total_cmp(&a.1.weight));

    for (kind, seed) in [
        (SamplerKind::Main, config.train_seed),
        (SamplerKind::Wide, config.ood_seed),
        (SamplerKind::Broad, config.train_seed),
    ] {
        let name = kind.description();
        let raw = PoseSampler::of(model.rig(), kind, seed)?.take(count);
        let set = Resolution::Full.posed_set(&model, "raw", &default, &raw)?;
        let s = pose_statistics(set.template(), set.poses(), &regions)?;
        println!("[{name}] raw draws, default identity: {s:#?}");

        let t = std::time::Instant::now();
        let (poses, rejected) = model.plausible_poses(kind, seed, count)?;
        let secs = t.elapsed().as_secs_f64();
        println!("[{name}] plausible poses: {count} kept, {rejected} rejected, {secs:.2} s");
        let angles = joint_angle_statistics(model.rig(), &MAIN_JOINT_LIMITS, &poses)?;
        println!("[{name}] joint angles against MAIN_JOINT_LIMITS: {angles:#?}");
        let set = Resolution::Full.posed_set(&model, "plausible", &default, &poses)?;
        let s = pose_statistics(set.template(), set.poses(), &regions)?;
        println!("[{name}] plausible poses, default identity: {s:#?}");

        for &(i, p) in heaviest.iter().take(2) {
            let id = Resolution::Full.posed_set(&model, "id", p, &poses)?;
            let s = pose_statistics(id.template(), id.poses(), &regions)?;
            println!("[{name}] plausible poses, test identity {i} (heaviest; {p:?}): {s:#?}");
        }
        if let Some(out) = &out {
            std::fs::create_dir_all(out)?;
            write_obj(out.join("rest.obj"), set.template())?;
            let prefix = match kind {
                SamplerKind::Main => "pose",
                SamplerKind::Wide => "wide-pose",
                SamplerKind::Broad => "broad-pose",
            };
            for (i, p) in set.poses().iter().take(12).enumerate() {
                write_obj(out.join(format!("{prefix}-{i:02}.obj")), p)?;
            }
        }
    }
    if let Some(out) = &out {
        for (i, p) in identities.iter().enumerate().step_by(5) {
            write_obj(
                out.join(format!("identity-{i:02}.obj")),
                &model.identity(p)?,
            )?;
        }
    }
    Ok(())
}
