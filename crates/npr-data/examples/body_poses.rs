//! Pose-sampler diagnostics: statistics over sampled poses, optionally OBJ exports for a look.
//!
//! `cargo run --release -p npr-data --example body_poses -- [POSES] [OUT_DIR]` prints, for the
//! first POSES (300) draws of the training seed, the [`pose_statistics`] of the raw draws and of
//! the plausible (rejection-filtered) poses on the default identity, and of the plausible poses
//! on the widest test identities, at full resolution; with OUT_DIR it writes the first 12
//! plausible poses and every fifth test identity at rest as OBJ. Needs `cargo xtask fetch-data`.

use npr_data::anny::benchmark::{BenchmarkConfig, Resolution};
use npr_data::anny::pose_stats::{Regions, pose_statistics};
use npr_data::anny::{AnnyModel, MacroParams, PoseSampler, fetch};
use npr_geom::io::obj::write_obj;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(300);
    let out = args.get(2).map(std::path::PathBuf::from);
    let model = AnnyModel::load(fetch::data_root(&fetch::default_dir()))?;
    let config = BenchmarkConfig::default();
    let regions = Regions::new(model.rig(), model.weights());
    let default = MacroParams::default();

    let raw = PoseSampler::main(model.rig(), config.train_seed)?.take(count);
    let set = Resolution::Full.posed_set(&model, "raw", &default, &raw)?;
    let s = pose_statistics(set.template(), set.poses(), &regions)?;
    println!("raw draws, default identity: {s:#?}");

    let t = std::time::Instant::now();
    let (poses, rejected) = model.plausible_poses(config.train_seed, count)?;
    let secs = t.elapsed().as_secs_f64();
    println!("plausible poses: {count} kept, {rejected} rejected, {secs:.2} s");
    let set = Resolution::Full.posed_set(&model, "plausible", &default, &poses)?;
    let s = pose_statistics(set.template(), set.poses(), &regions)?;
    println!("plausible poses, default identity: {s:#?}");

    let identities = config.identities();
    let mut wide: Vec<(usize, &MacroParams)> = identities.iter().enumerate().collect();
    wide.sort_by(|a, b| b.1.weight.total_cmp(&a.1.weight));
    for &(i, p) in wide.iter().take(2) {
        let id = Resolution::Full.posed_set(&model, "id", p, &poses)?;
        let s = pose_statistics(id.template(), id.poses(), &regions)?;
        println!("plausible poses, test identity {i} (heaviest; {p:?}): {s:#?}");
    }
    if let Some(out) = out {
        std::fs::create_dir_all(&out)?;
        write_obj(out.join("rest.obj"), set.template())?;
        for (i, p) in set.poses().iter().take(12).enumerate() {
            write_obj(out.join(format!("pose-{i:02}.obj")), p)?;
        }
        for (i, p) in identities.iter().enumerate().step_by(5) {
            write_obj(
                out.join(format!("identity-{i:02}.obj")),
                &model.identity(p)?,
            )?;
        }
    }
    Ok(())
}
