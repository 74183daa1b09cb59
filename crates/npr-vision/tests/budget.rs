//! The training budget: 10,000 renders for the default epochs in at most 30 minutes on two CPU
//! cores. Ignored by default (≈ 1 minute); run it on a quiet machine with
//! `cargo test -p npr-vision --release --test budget -- --ignored --nocapture`.

use std::ops::ControlFlow;
use std::time::Instant;

use npr_render::Image;
use npr_vision::classifier::{LabelledImages, TrainOptions, TrainingData};
use npr_vision::{ResNet18Config, train_classifier};

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// 10 steps of the default configuration and options (batch 64 of 64 px inputs from 128 px
/// images, 16 classes) timed in wall and process CPU time, projected to 10,000 images × the
/// default epochs; the CPU time over two cores must fit 30 minutes (the wall time does too on
/// an idle machine; on a shared one it is reported).
#[test]
#[ignore = "a timing, about a minute; run on a quiet machine"]
fn ten_thousand_renders_fit_thirty_minutes() {
    let options = TrainOptions::default();
    let classes = 16;
    let images: Vec<Image> = (0..10 * options.batch_size)
        .map(|i| {
            let mut image = Image::filled(128, 128, [250, 250, 250, 255]).unwrap();
            image.fill_rect(20 + i % 40, 30, 30 + i % classes * 3, 60, [90, 80, 70, 255]);
            image
        })
        .collect();
    let labels: Vec<usize> = (0..images.len()).map(|i| i % classes).collect();
    let names: Vec<String> = (0..classes).map(|c| format!("identity {c}")).collect();
    let data = TrainingData {
        train: LabelledImages {
            images: &images,
            labels: &labels,
        },
        validation: LabelledImages {
            images: &[],
            labels: &[],
        },
        class_names: &names,
    };
    let root = tempfile::tempdir().unwrap();
    let (mut steps, mut last) = (0usize, None);
    let (wall, cpu) = (Instant::now(), cpu_time::ProcessTime::now());
    train_classifier(
        &data,
        ResNet18Config::new(classes),
        &TrainOptions {
            epochs: 1,
            ..options.clone()
        },
        serde_json::Value::Null,
        &root.path().join("checkpoint"),
        |_| {
            steps += 1;
            last = Some((wall.elapsed(), cpu.elapsed()));
            ControlFlow::Continue(())
        },
    )
    .unwrap();
    let (wall, cpu) = last.unwrap();
    let per_step_wall = wall.as_secs_f64() / (steps - 1) as f64;
    let per_step_cpu = cpu.as_secs_f64() / (steps - 1) as f64;
    let total_steps = (10_000 / options.batch_size * options.epochs) as f64;
    let projected_wall = per_step_wall * total_steps / 60.0;
    let projected_two_cores = per_step_cpu / 2.0 * total_steps / 60.0;
    println!(
        "per step: {per_step_wall:.2} s wall, {per_step_cpu:.2} s CPU; 10,000 images × {} epochs ({total_steps} steps): {projected_wall:.1} min at this load, {projected_two_cores:.1} min of two cores' CPU time",
        options.epochs
    );
    assert!(
        projected_two_cores <= 30.0,
        "{projected_two_cores:.1} min > 30 min"
    );
}
