//! Renders the body benchmark for a look: `docs/images/body-poses.png` (4 identities, each at
//! rest and in the first 6 test poses, full resolution, front view) and
//! `docs/images/body-reduced.png` (the same identities and poses on the 1229-vertex topology,
//! side view from the left).
//!
//! `cargo run --release -p npr-data --example body_grid [OUT_DIR]` (default `docs/images`).
//! Needs `cargo xtask fetch-data`.

use npr_data::anny::benchmark::{BenchmarkConfig, Resolution};
use npr_data::anny::{AnnyModel, MacroParams, REDUCED_TOPOLOGY, Retopology, fetch};
use npr_render::{Framing, GridOptions, Panel, View, render_grid, write_png};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/images").into());
    std::fs::create_dir_all(&out)?;
    let model = AnnyModel::load(fetch::data_root(&fetch::dir_in(std::path::Path::new(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../.."),
    ))))?;
    let config = BenchmarkConfig::default();
    let poses = &config.test_rotations(&model)?[..6];
    let ids = config.identities();
    let people = [
        ("default", MacroParams::default()),
        ("test-00 (close)", ids[0]),
        ("test-10 (wide)", ids[10]),
        ("test-29 (wide)", ids[29]),
    ];
    let reduced = Resolution::Reduced(Box::new(Retopology::load(&model, REDUCED_TOPOLOGY)?));
    for (file, resolution, view) in [
        ("body-poses.png", Resolution::Full, View::Front),
        ("body-reduced.png", reduced, View::Left),
    ] {
        let sets = people
            .iter()
            .map(|(name, p)| resolution.posed_set(&model, name, p, poses))
            .collect::<Result<Vec<_>, _>>()?;
        let rows: Vec<Vec<Panel<'_>>> = sets
            .iter()
            .zip(&people)
            .map(|(set, (name, _))| {
                std::iter::once(Panel::new(set.template(), view).with_label(format!("{name} rest")))
                    .chain(
                        set.poses()
                            .iter()
                            .enumerate()
                            .map(|(i, m)| Panel::new(m, view).with_label(format!("test pose {i}"))),
                    )
                    .collect()
            })
            .collect();
        let mut options = GridOptions {
            framing: Framing::PerRow,
            ..GridOptions::default()
        };
        options.render.width = 220;
        options.render.height = 300;
        let image = render_grid(&rows, &options)?;
        write_png(out.join(file), &image)?;
        println!("{}", out.join(file).display());
    }
    Ok(())
}
