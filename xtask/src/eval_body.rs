//! `cargo xtask eval-body`: both variants trained on the default body identity and evaluated on
//! the 40 test identities of the body benchmark, next to the no-transfer floor.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use candle_core::Device;
use clap::Args;
use npr_data::PoseSet;
use npr_data::anny::benchmark::BenchmarkManifest;
use npr_eval::{ErrorSummary, FlipSummary};
use npr_nets::SamplingFrame;
use npr_pipeline::{
    EvalReport, EvalSet, PoseModel, RunOptions, TrainData, TrainOptions, Trainer, Variant,
};
use npr_refine::{FitOptions, Refinement};
use npr_render::View;
use serde::Serialize;

use crate::refine::fit_or_reuse;
use crate::workspace_root;
use npr_cli::pictures::{Row, write_rows};

/// Options of `cargo xtask eval-body`.
#[derive(Args, Debug)]
pub struct EvalBodyArgs {
    /// The benchmark folder (`cargo xtask make-body-benchmark --reduced` writes
    /// target/body-benchmark-reduced, the default).
    #[arg(long)]
    benchmark: Option<PathBuf>,
    /// Training steps of each variant (small configuration, batch 1).
    #[arg(long, default_value_t = 1500)]
    steps: u64,
    /// Test poses evaluated per identity (the first N of the 300; 0: all).
    #[arg(long, default_value_t = 30)]
    test_poses: usize,
    /// Identities (indices into the benchmark's 40) that get an α fitted and a refined row,
    /// comma-separated (default: all).
    #[arg(long, value_delimiter = ',')]
    refine_identities: Vec<usize>,
    /// Train and evaluate the Jacobian variant only (no vertex rows).
    #[arg(long)]
    jacobian_only: bool,
    #[command(flatten)]
    run: EvalRunArgs,
}

/// Options shared by the evaluation drivers.
#[derive(Args, Debug)]
pub struct EvalRunArgs {
    /// Seed of the trainings.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (default target/eval-body or target/eval-animals).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Retrain from scratch instead of resuming / reusing finished trainings.
    #[arg(long)]
    pub fresh: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Where g samples its keypoints and h looks them up (`posed` or `rest`; default: the
    /// small configuration's).
    #[arg(long)]
    pub sampling: Option<SamplingFrame>,
    /// Gaussian jitter of the keypoint anchors during training, in applier length scales.
    #[arg(long, default_value_t = 0.0)]
    pub anchor_jitter: f64,
    #[command(flatten)]
    pub refine: crate::refine::RefineArgs,
}

impl EvalRunArgs {
    /// The small configuration of `variant` with `--sampling` applied.
    pub fn train_options(&self, variant: Variant, steps: u64) -> TrainOptions {
        let mut options = TrainOptions {
            steps,
            seed: self.seed,
            anchor_jitter: self.anchor_jitter,
            ..TrainOptions::small(variant)
        };
        if let Some(sampling) = self.sampling {
            options.config.extractor.sampling = sampling;
        }
        options
    }
}

/// One identity's errors and inverted faces, per method.
#[derive(Serialize)]
struct IdentityRow {
    name: String,
    spread: f64,
    jacobian: ErrorSummary,
    jacobian_flips: FlipSummary,
    /// The Jacobian variant through the identity's α, and the seconds its fit took (`None`:
    /// reused from an earlier run), for the identities refined.
    refined: Option<(ErrorSummary, FlipSummary, Option<f64>)>,
    /// The vertex variant's (`None` with `--jacobian-only`).
    vertex: Option<(ErrorSummary, FlipSummary)>,
    no_transfer: ErrorSummary,
}

#[derive(Serialize)]
struct Results {
    benchmark: String,
    vertices: usize,
    faces: usize,
    steps: u64,
    test_poses: usize,
    train_seconds: [f64; 2],
    eval_seconds: [f64; 2],
    identities: Vec<IdentityRow>,
    /// The fit of every α (`None`: no refinement).
    refine: Option<FitOptions>,
}

pub fn eval_body(args: &EvalBodyArgs) -> Result<()> {
    let root = workspace_root();
    let bench = args
        .benchmark
        .clone()
        .unwrap_or_else(|| root.join("target/body-benchmark-reduced"));
    let index = BenchmarkManifest::read(&bench)?;
    let out = args
        .run
        .out
        .clone()
        .unwrap_or_else(|| root.join("target/eval-body"));
    let load = |file: &str| {
        PoseSet::read_cache(bench.join(file)).with_context(|| format!("reading {file}"))
    };
    let t = Instant::now();
    let train = load(&index.train)?;
    let test_source = load(&index.test_source)?;
    let targets: Vec<PoseSet> = index
        .test_identities
        .iter()
        .map(|e| load(&e.file))
        .collect::<Result<_>>()?;
    let poses = if args.test_poses == 0 {
        test_source.len()
    } else {
        args.test_poses.min(test_source.len())
    };
    let picked: Vec<usize> = (0..poses).collect();
    println!(
        "body benchmark {}: {} train poses, {} identities × {} of {} test poses, {} vertices \
         (loaded in {:.1} s)",
        bench.display(),
        train.len(),
        targets.len(),
        poses,
        test_source.len(),
        index.vertices,
        t.elapsed().as_secs_f64()
    );
    // Training watches the first 16 test poses on a close and a wide identity.
    let watch: Vec<usize> = (0..16.min(test_source.len())).collect();
    let data = TrainData {
        train,
        held_out: Some(test_source.select(&watch)?),
        targets: [0usize, 10]
            .iter()
            .filter_map(|&i| targets.get(i))
            .map(|t| t.select(&watch))
            .collect::<npr_data::Result<_>>()?,
        out_of_distribution: None,
    };
    if let Some(&bad) = args.refine_identities.iter().find(|&&i| i >= targets.len()) {
        bail!(
            "--refine-identities {bad}: the benchmark has {} identities (0 to {})",
            targets.len(),
            targets.len() - 1
        );
    }
    let mut models = Vec::new();
    let (mut train_seconds, mut eval_seconds) = ([0.0; 2], [0.0; 2]);
    let mut reports: Vec<EvalReport> = Vec::new();
    let mut refined: Option<(EvalReport, Vec<Option<f64>>)> = None;
    let mut fit_options = None;
    let variants: &[Variant] = if args.jacobian_only {
        &[Variant::Jacobian]
    } else {
        &Variant::ALL
    };
    let mut alphas: Vec<Option<Refinement>> = Vec::new();
    for (k, &variant) in variants.iter().enumerate() {
        let options = args.run.train_options(variant, args.steps);
        let dir = out.join(variant.name());
        println!(
            "training the {variant} variant, {} steps -> {}",
            args.steps,
            dir.display()
        );
        let mut trainer = Trainer::new(&data, options, &dir, args.run.fresh, &Device::Cpu)?;
        let bar = npr_cli::train::TrainBar::new(&trainer, !args.run.quiet, true);
        let summary = trainer.run(
            &RunOptions {
                eval_every: 250,
                checkpoint_every: 100,
            },
            |event| bar.update(event),
        )?;
        bar.finish();
        train_seconds[k] = summary.train_seconds;
        let model = PoseModel::load(&summary.model_dir, &Device::Cpu)?;
        let t = Instant::now();
        let set = EvalSet::new(&model, &test_source, &targets, Some(&picked))?;
        let bar = if args.run.quiet {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::new(poses as u64)
        };
        let report = set.evaluate(&model, || bar.inc(1))?;
        bar.finish_and_clear();
        eval_seconds[k] = t.elapsed().as_secs_f64();
        println!(
            "{variant}: transfer {}; no transfer {} ({:.0} s)",
            report.transfer(),
            report.no_transfer(),
            eval_seconds[k]
        );
        reports.push(report);
        if variant == Variant::Jacobian
            && let Some(options) = args.run.refine.fit_options(&model)
        {
            fit_options = Some(options);
            let mut fitted = Vec::new();
            let mut seconds = Vec::new();
            for (i, t) in set.targets().iter().enumerate() {
                let chosen =
                    args.refine_identities.is_empty() || args.refine_identities.contains(&i);
                if chosen {
                    let (alpha, s) = fit_or_reuse(
                        &model,
                        &summary.model_dir,
                        data.train.poses(),
                        t.target(),
                        options,
                        args.run.fresh,
                        args.run.quiet,
                    )?;
                    fitted.push(Some(alpha));
                    seconds.push(s);
                } else {
                    fitted.push(None);
                    seconds.push(None);
                }
            }
            let refs: Vec<_> = fitted.iter().map(Option::as_ref).collect();
            let report = set.evaluate_refined(&model, &refs, || {})?;
            println!("Jacobian + α: transfer {}", report.transfer());
            refined = Some((report, seconds));
            alphas = fitted;
        }
        models.push((model, set));
    }
    let identities: Vec<IdentityRow> = index
        .test_identities
        .iter()
        .enumerate()
        .map(|(i, e)| IdentityRow {
            name: reports[0].targets[i].name.clone(),
            spread: e.spread,
            jacobian: reports[0].targets[i].transfer,
            jacobian_flips: reports[0].targets[i].flips.clone(),
            refined: refined.as_ref().and_then(|(report, seconds)| {
                let t = &report.targets[i];
                alphas
                    .get(i)
                    .is_some_and(Option::is_some)
                    .then(|| (t.transfer, t.flips.clone(), seconds[i]))
            }),
            vertex: reports
                .get(1)
                .map(|r| (r.targets[i].transfer, r.targets[i].flips.clone())),
            no_transfer: reports[0].targets[i].no_transfer,
        })
        .collect();
    let results = Results {
        benchmark: bench.display().to_string(),
        vertices: index.vertices,
        faces: index.faces,
        steps: args.steps,
        test_poses: poses,
        train_seconds,
        eval_seconds,
        identities,
        refine: fit_options,
    };
    std::fs::create_dir_all(&out)?;
    let json = out.join("results.json");
    std::fs::write(&json, serde_json::to_string_pretty(&results)?)?;
    let md = out.join("report.md");
    let table = table(&results);
    std::fs::write(&md, &table)?;
    let grid = out.join("grid.png");
    let spreads: Vec<f64> = index.test_identities.iter().map(|e| e.spread).collect();
    picture(&models, &alphas, &spreads, &grid)?;
    println!("{table}");
    println!(
        "results: {}\nreport:  {}\ngrid:    {}",
        json.display(),
        md.display(),
        grid.display()
    );
    Ok(())
}

/// The markdown table: PMD, distances and inverted faces per method, over close, wide and all
/// identities; with refinement, the Jacobian variant with and without α over the refined ones.
fn table(r: &Results) -> String {
    type Keep = fn(&IdentityRow) -> bool;
    let groups: [Keep; 3] = [|i| i.spread < 0.1, |i| i.spread >= 0.1, |_| true];
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| method | identities | PMD ×10⁻³ close | PMD ×10⁻³ wide | PMD ×10⁻³ all | mean dist ×10⁻² all | max dist ×10⁻² all | inverted faces per pose |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    type Pick = fn(&IdentityRow) -> Option<(&ErrorSummary, Option<&FlipSummary>)>;
    let mut methods: Vec<(&str, bool, Pick)> = vec![
        ("Jacobian (ours, small)", false, |i| {
            Some((&i.jacobian, Some(&i.jacobian_flips)))
        }),
        ("vertex (Sec. 3.2, small)", false, |i| {
            i.vertex.as_ref().map(|(e, f)| (e, Some(f)))
        }),
        ("no transfer (target at rest)", false, |i| {
            Some((&i.no_transfer, None))
        }),
    ];
    if r.identities.iter().any(|i| i.refined.is_some()) {
        methods.push(("Jacobian (ours, small)", true, |i| {
            i.refined
                .as_ref()
                .map(|_| (&i.jacobian, Some(&i.jacobian_flips)))
        }));
        methods.push(("Jacobian + α (Sec. 3.4)", true, |i| {
            i.refined.as_ref().map(|(e, f, _)| (e, Some(f)))
        }));
    }
    for (name, subset, pick) in methods {
        let mut counts = [0usize; 2];
        let sums: Vec<(ErrorSummary, FlipSummary)> = groups
            .iter()
            .enumerate()
            .map(|(g, keep)| {
                let mut sum = (ErrorSummary::default(), FlipSummary::default());
                for (e, f) in r.identities.iter().filter(|i| keep(i)).filter_map(pick) {
                    sum.0.merge(e);
                    if let Some(f) = f {
                        sum.1.merge(f);
                    }
                    if g < 2 {
                        counts[g] += 1;
                    }
                }
                sum
            })
            .collect();
        if counts[0] + counts[1] == 0 {
            continue;
        }
        let pmd = |g: usize| {
            if counts[g] == 0 {
                "–".to_owned()
            } else {
                format!("{:.4}", sums[g].0.pmd * 1e3)
            }
        };
        let who = if subset {
            format!("{} close + {} wide refined", counts[0], counts[1])
        } else {
            format!("{} close + {} wide", counts[0], counts[1])
        };
        let (all, flips) = &sums[2];
        let per_pose = if flips.meshes == 0 {
            "–".to_owned()
        } else {
            format!("{:.2}", flips.total.inverted as f64 / flips.meshes as f64)
        };
        let _ = writeln!(
            s,
            "| {name} | {who} | {} | {} | {:.4} | {:.4} | {:.4} | {per_pose} |",
            pmd(0),
            pmd(1),
            all.pmd * 1e3,
            all.mean_distance * 1e2,
            all.max_distance * 1e2
        );
    }
    let close = r.identities.iter().filter(|i| i.spread < 0.1).count();
    let _ = writeln!(
        s,
        "\n{} identities ({close} close, {} wide) × {} test poses each, {} vertices / {} faces; \
         {} steps per variant (train {:.0} s / {:.0} s, evaluation {:.0} s / {:.0} s).",
        r.identities.len(),
        r.identities.len() - close,
        r.test_poses,
        r.vertices,
        r.faces,
        r.steps,
        r.train_seconds[0],
        r.train_seconds[1],
        r.eval_seconds[0],
        r.eval_seconds[1]
    );
    if let Some(o) = &r.refine {
        let fits: Vec<f64> = r
            .identities
            .iter()
            .filter_map(|i| i.refined.as_ref().and_then(|(_, _, s)| *s))
            .collect();
        let timing = if fits.is_empty() {
            "reused from an earlier run".to_owned()
        } else {
            format!(
                "{} fitted here, {:.0} s each on average",
                fits.len(),
                fits.iter().sum::<f64>() / fits.len() as f64
            )
        };
        let _ = writeln!(s, "α: {}; {timing}.", crate::refine::describe(o));
    }
    s
}

/// Rows = two close and two wide identities (refined ones when there are): per test pose,
/// source, reference, Jacobian, Jacobian + α where the identity has one, vertex where trained.
fn picture(
    models: &[(PoseModel, EvalSet)],
    alphas: &[Option<Refinement>],
    spreads: &[f64],
    path: &Path,
) -> Result<()> {
    let (jac, jac_set) = &models[0];
    let n = jac_set.targets().len();
    let refined = |i: usize| alphas.get(i).is_some_and(Option::is_some);
    let pick = |close: bool| -> Vec<usize> {
        let of_kind = (0..n).filter(|&i| (spreads[i] < 0.1) == close);
        let preferred: Vec<usize> = of_kind.clone().filter(|&i| refined(i)).take(2).collect();
        if preferred.is_empty() {
            of_kind.take(2).collect()
        } else {
            preferred
        }
    };
    let rows_of: Vec<usize> = pick(true).into_iter().chain(pick(false)).collect();
    let poses = [0usize, 1];
    let mut meshes: Vec<Row> = Vec::new();
    for &t in &rows_of {
        let mut row = Vec::new();
        let target = jac_set.targets()[t].target();
        for &p in &poses {
            let source = &jac_set.source_poses()[p];
            let latent = jac.extract_prepared(source)?;
            let name = target.name().to_owned();
            row.push((source.clone(), format!("source pose {p}"), [150, 170, 200]));
            row.push((
                jac_set.targets()[t].references()[p].clone(),
                format!("{name} reference"),
                [140, 190, 140],
            ));
            row.push((
                jac.decode(&latent, target)?,
                "Jacobian".to_owned(),
                [235, 160, 90],
            ));
            if let Some(Some(alpha)) = alphas.get(t) {
                let refined = jac.decode(&jac.refine(&latent, alpha)?, target)?;
                row.push((refined, "Jacobian + alpha".to_owned(), [235, 130, 170]));
            }
            if let Some((vert, vert_set)) = models.get(1) {
                let vs = &vert_set.source_poses()[p];
                let b = vert.decode(&vert.extract_prepared(vs)?, vert_set.targets()[t].target())?;
                row.push((b, "vertex".to_owned(), [220, 120, 120]));
            }
        }
        meshes.push(row);
    }
    write_rows(&meshes, View::Front, path)
}
