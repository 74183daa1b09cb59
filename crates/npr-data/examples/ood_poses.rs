//! Renders `docs/images/ood-poses.png`: the default identity (full resolution) in the first
//! COUNT main-sampler test poses and in the first COUNT out-of-distribution poses of the wide
//! sampler (the poses of the body benchmark with its default seeds), each from the front and
//! from the subject's left, one row per sampler and view, all at one scale.
//!
//! `cargo run --release -p npr-data --example ood_poses [OUT_FILE] [COUNT]` (default
//! `docs/images/ood-poses.png`, 6). Needs `cargo xtask fetch-data`.

use npr_data::PoseSet;
use npr_data::anny::benchmark::{BenchmarkConfig, Resolution};
use npr_data::anny::{AnnyModel, MacroParams, fetch};
use npr_render::{Framing, GridOptions, Panel, View, render_grid, write_png};

/// One panel per pose of `set`, captioned `label i`.
fn row<'a>(set: &'a PoseSet, view: View, label: &str) -> Vec<Panel<'a>> {
    set.poses()
        .iter()
        .enumerate()
        .map(|(i, m)| Panel::new(m, view).with_label(format!("{label} {i}")))
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = args
        .get(1)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../docs/images/ood-poses.png"
            )
            .into()
        });
    let count: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(6);
    let model = AnnyModel::load(fetch::data_root(&fetch::dir_in(std::path::Path::new(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../.."),
    ))))?;
    let config = BenchmarkConfig {
        test_poses: count,
        ood_poses: count,
        ..BenchmarkConfig::default()
    };
    let default = MacroParams::default();
    let main =
        Resolution::Full.posed_set(&model, "main", &default, &config.test_rotations(&model)?)?;
    let wide =
        Resolution::Full.posed_set(&model, "wide", &default, &config.ood_rotations(&model)?)?;
    let rows = vec![
        row(&main, View::Front, "main"),
        row(&main, View::Left, "main side"),
        row(&wide, View::Front, "ood"),
        row(&wide, View::Left, "ood side"),
    ];
    let mut options = GridOptions {
        framing: Framing::Shared,
        ..GridOptions::default()
    };
    options.render.width = 220;
    options.render.height = 300;
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    write_png(&out, &render_grid(&rows, &options)?)?;
    println!("{}", out.display());
    Ok(())
}
