//! `cargo xtask eval-animals`: cat → lion and horse gallop → elephant (Sumner & Popović data in
//! ../shared/data), PMD against the deformation-transfer references, pictures and the
//! elephant's gallop as an animated glTF.

use anyhow::{Result, bail};
use clap::Args;
use npr_cli::pictures::write_rows;
use npr_cli::protocol::ProtocolBars;
use npr_io::gltf::{MorphExportOptions, write_morph_animation};
use npr_pipeline::protocol::{AnimalPair, AnimalProtocol, animal_protocol, animal_table};
use npr_render::View;

use crate::eval_body::EvalRunArgs;
use crate::workspace_root;

/// Options of `cargo xtask eval-animals`.
#[derive(Args, Debug)]
pub struct EvalAnimalsArgs {
    /// Training steps per source animal (Jacobian variant; sizes from --config).
    #[arg(long, default_value_t = 400)]
    steps: u64,
    /// Only these source animals (`cat-lion`, `horse-elephant`; repeatable; default: both).
    #[arg(long = "pair")]
    pairs: Vec<String>,
    #[command(flatten)]
    run: EvalRunArgs,
}

pub fn eval_animals(args: &EvalAnimalsArgs) -> Result<()> {
    let paths = crate::shared_data("eval-animals needs the Sumner & Popović meshes")?;
    let out = args
        .run
        .out
        .clone()
        .unwrap_or_else(|| workspace_root().join("target/eval-animals"));
    let all = AnimalPair::sumner(&paths)?;
    if let Some(unknown) = args
        .pairs
        .iter()
        .find(|name| !all.iter().any(|p| p.name() == name.as_str()))
    {
        bail!("--pair {unknown}: expected one of cat-lion, horse-elephant");
    }
    let protocol = AnimalProtocol {
        steps: args.steps,
        training: args.run.training(),
        refine: args.run.refine.settings(),
    };
    let mut bars = ProtocolBars::new(args.run.quiet);
    let mut reports = Vec::new();
    for pair in all
        .iter()
        .filter(|p| args.pairs.is_empty() || args.pairs.iter().any(|n| n == p.name()))
    {
        let dir = out.join(pair.name());
        let report = animal_protocol(pair, &protocol, &dir, |event| bars.update(event))?;
        let picture = dir.join("held-out.png");
        write_rows(&report.picture_rows(), View::Left, &picture)?;
        println!("picture: {}", picture.display());
        if pair.sequence {
            let (base, frames) = report.frames()?;
            let path = dir.join(format!("{}.glb", report.target_name()));
            let options = MorphExportOptions {
                name: report.target_name().to_owned(),
                frame_rate: 24.0,
                ..MorphExportOptions::default()
            };
            write_morph_animation(&path, &base, &frames, &options)?;
            println!("animation: {}", path.display());
        }
        reports.push(report);
    }
    let table = animal_table(&reports);
    std::fs::create_dir_all(&out)?;
    std::fs::write(out.join("report.md"), &table)?;
    println!("{table}\nreport: {}", out.join("report.md").display());
    Ok(())
}
