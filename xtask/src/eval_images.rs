//! `cargo xtask eval-images`: npr-pipeline's image protocol
//! ([`npr_pipeline::protocol::image_protocol`]: FID, KID and ResNet-18 identity accuracy of
//! renders of transfers between the identities of the shared data's animal set, under
//! [`EvalProtocol::v1`]) with the Inception-v3 features; writes the report, the results and
//! the contact sheets.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use candle_core::Device;
use clap::Args;
use npr_cli::protocol::ProtocolBars;
use npr_data::animals::{ANIMAL_NAMES, animal_set};
use npr_diffusion::{DiffusionConfig, SampleOptions, Sampler, Standardization};
use npr_eval::KidOptions;
use npr_nets::SamplingFrame;
use npr_pipeline::protocol::{GeneratedPoses, ImageProtocol, Training, image_protocol};
use npr_render::{EvalProtocol, write_png};
use npr_vision::InceptionV3;
use npr_vision::classifier::TrainOptions;

use crate::workspace_root;

/// Options of `cargo xtask eval-images`.
#[derive(Args, Debug)]
pub struct EvalImagesArgs {
    /// Identities of the set (repeatable; default: all nine of the animal set).
    #[arg(long = "identity")]
    identities: Vec<String>,
    /// Source identities whose poses are transferred onto every other identity (repeatable;
    /// default: horse, cat, wolf).
    #[arg(long = "source")]
    sources: Vec<String>,
    /// Training steps of each source's pose models (small configuration).
    #[arg(long, default_value_t = 400)]
    steps: u64,
    /// Where g samples its keypoints (`posed`, the paper's and the better one across species,
    /// or `rest`).
    #[arg(long, default_value = "posed")]
    sampling: SamplingFrame,
    /// Frames sampled from each clip of the glTF characters.
    #[arg(long, default_value_t = 40)]
    frames_per_clip: usize,
    /// Source poses transferred per (source, target) pair, evenly spaced over the source's
    /// variations (all of them when it has fewer).
    #[arg(long, default_value_t = 24)]
    poses_per_source: usize,
    /// Epochs of the identity classifier's training.
    #[arg(long, default_value_t = 8)]
    classifier_epochs: usize,
    /// The `jacobian + α` rows: α fitted per (source, target) pair.
    #[command(flatten)]
    refine: crate::refine::RefineArgs,
    /// Steps of each source's diffusion model (`npr train-diffusion`'s small configuration,
    /// batch and learning rate; standardized per anchor when g samples at rest) for the
    /// `generated` rows; 0: no generated rows.
    #[arg(long, default_value_t = 3000)]
    diffusion_steps: u64,
    /// The generated rows' sampler: `ddim` or `ddpm`.
    #[arg(long, default_value = "ddim")]
    sampler: String,
    /// DDIM steps.
    #[arg(long, default_value_t = 50)]
    ddim_steps: usize,
    /// Seed of the trainings and of KID's subsets.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The Inception weights (default: target/inception/, written by `cargo xtask
    /// fetch-inception`).
    #[arg(long)]
    inception: Option<PathBuf>,
    /// Output folder (default target/eval-images).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Retrain the pose models and the classifier instead of reusing finished ones.
    #[arg(long)]
    fresh: bool,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
}

pub fn eval_images(args: &EvalImagesArgs) -> Result<()> {
    let sampler = match args.sampler.as_str() {
        "ddpm" => Sampler::Ddpm,
        "ddim" => Sampler::Ddim {
            steps: args.ddim_steps,
        },
        other => bail!("--sampler {other}: use ddpm or ddim"),
    };
    let paths = crate::shared_data("eval-images needs its meshes")?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| workspace_root().join("target/eval-images"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let protocol = ImageProtocol {
        render: EvalProtocol::v1(),
        sources: if args.sources.is_empty() {
            ["horse", "cat", "wolf"].map(String::from).to_vec()
        } else {
            args.sources.clone()
        },
        steps: args.steps,
        training: Training {
            seed: args.seed,
            sampling: Some(args.sampling),
            fresh: args.fresh,
            ..Training::default()
        },
        poses_per_source: args.poses_per_source,
        classifier: TrainOptions {
            epochs: args.classifier_epochs,
            seed: args.seed,
            ..TrainOptions::default()
        },
        classifier_width: 64,
        kid: KidOptions {
            seed: args.seed,
            ..KidOptions::default()
        },
        refine: args.refine.settings(),
        generated: (args.diffusion_steps > 0).then(|| GeneratedPoses {
            train: npr_diffusion::TrainOptions {
                config: DiffusionConfig {
                    standardization: Standardization::suited(args.sampling == SamplingFrame::Rest),
                    ..DiffusionConfig::small()
                },
                steps: args.diffusion_steps,
                seed: args.seed,
                ..npr_diffusion::TrainOptions::small()
            },
            sample: SampleOptions {
                sampler,
                seed: args.seed,
                ..SampleOptions::default()
            },
        }),
    };
    std::fs::write(
        out.join("protocol.json"),
        serde_json::to_string_pretty(&protocol.render)?,
    )?;
    let set = animal_set(&paths, &args.identities, args.frames_per_clip)?;
    if let Some(s) = protocol
        .sources
        .iter()
        .find(|s| !set.iter().any(|a| a.poses.name() == s.as_str()))
    {
        bail!(
            "--source {s}: not among the identities evaluated ({}); the set is {}",
            set.iter()
                .map(|a| a.poses.name())
                .collect::<Vec<_>>()
                .join(", "),
            ANIMAL_NAMES.join(", ")
        );
    }
    let inception_dir = args
        .inception
        .clone()
        .unwrap_or_else(|| workspace_root().join("target/inception"));
    let inception = InceptionV3::load(
        &npr_vision::inception::weights::safetensors_path(&inception_dir),
        &Device::Cpu,
    )?;
    let mut bars = ProtocolBars::new(args.quiet);
    let report = image_protocol(&set, &inception, &protocol, &out, |e| bars.update(e))?;
    write_png(out.join("ground-truth.png"), &report.ground_truth_sheet)?;
    for (name, sheet) in &report.transfer_sheets {
        write_png(out.join(format!("transfers-{name}.png")), sheet)?;
    }
    let table = report.table(&protocol);
    std::fs::write(out.join("report.md"), &table)?;
    std::fs::write(
        out.join("results.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "protocol": protocol.render,
            "bounds": report.bounds,
            "cells": report.cells,
            "timings": report.timings,
            "kid": protocol.kid,
        }))?,
    )?;
    println!("{table}\nreport: {}", out.join("report.md").display());
    Ok(())
}
