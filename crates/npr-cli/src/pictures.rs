//! Picture grids of transfers, so results can be looked at without a 3D viewer.

use std::path::Path;

use anyhow::Result;
use npr_data::EvalPoses;
use npr_pipeline::protocol::colors::{REFERENCE, RESULT, SOURCE};
use npr_pipeline::{EvalSet, PoseModel};
use npr_render::{Framing, GridOptions, Orientation, Panel, View, render_grid, write_png};

/// Rows of (source pose, its reconstruction, then per target: reference, transfer) for the
/// first four of `held_out`, written as a PNG.
pub fn transfer_grid(model: &PoseModel, held_out: &EvalPoses, path: &Path) -> Result<()> {
    let shown: Vec<usize> = (0..held_out.len().min(4)).collect();
    let set = EvalSet::new(model, held_out, Some(&shown))?;
    write_rows(&decoded_rows(model, &set)?, View::Front, path)
}

/// A row of captioned, coloured meshes.
pub use npr_pipeline::protocol::PictureRow as Row;

/// Renders rows of meshes seen from `view` (Y up, each row framed together) to `path`.
pub fn write_rows(rows: &[Row], view: View, path: &Path) -> Result<()> {
    let panels: Vec<Vec<Panel<'_>>> = rows
        .iter()
        .map(|row| {
            row.iter()
                .map(|(mesh, label, color)| {
                    Panel::new(mesh, view)
                        .with_color(*color)
                        .with_label(label.clone())
                })
                .collect()
        })
        .collect();
    write_grid(&panels, Orientation::Y_UP, path)
}

fn decoded_rows(model: &PoseModel, set: &EvalSet) -> Result<Vec<Row>> {
    set.source_poses()
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            let latent = model.extract_prepared(pose)?;
            let mut row: Row = vec![
                (pose.clone(), format!("source pose {i}"), SOURCE),
                (
                    model.decode(&latent, model.source())?,
                    "reconstruction".into(),
                    RESULT,
                ),
            ];
            for t in set.targets() {
                row.push((
                    t.references()[i].clone(),
                    format!("{} reference", t.target().name()),
                    REFERENCE,
                ));
                row.push((
                    model.decode(&latent, t.target())?,
                    format!("{} {}", t.target().name(), model.variant()),
                    RESULT,
                ));
            }
            Ok(row)
        })
        .collect()
}

/// Renders panel rows (each row framed together) to `path`.
fn write_grid(rows: &[Vec<Panel<'_>>], orientation: Orientation, path: &Path) -> Result<()> {
    let mut options = GridOptions {
        framing: Framing::PerRow,
        orientation,
        ..GridOptions::default()
    };
    options.render.width = 200;
    options.render.height = 260;
    let image = render_grid(rows, &options)?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    write_png(path, &image)?;
    Ok(())
}
