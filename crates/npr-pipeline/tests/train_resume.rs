//! Training on a slice of the embedded body: a killed run resumes to exactly the result of an
//! uninterrupted one; resuming with other options is refused; model folders round-trip.

use std::path::Path;

use candle_core::Device;
use npr_data::{PoseSet, TransferSet};
use npr_pipeline::{
    LogLine, PipelineError, PoseModel, RunOptions, TrainOptions, TrainProgress, Trainer, Variant,
};

fn data() -> TransferSet {
    let body = npr_data::embedded::default_body().expect("assets/body is committed");
    let first = |set: &PoseSet, n: usize| set.select(&(0..n).collect::<Vec<_>>()).unwrap();
    let train = first(body.train(), 6);
    let watched = body.watched(2, None).unwrap();
    TransferSet::new("body", train)
        .with_eval(watched.eval().unwrap().clone())
        .unwrap()
}

fn options(variant: Variant) -> TrainOptions {
    TrainOptions {
        steps: 6,
        seed: 7,
        ..TrainOptions::small(variant)
    }
}

const RUN: RunOptions = RunOptions {
    eval_every: 2,
    checkpoint_every: 2,
};

fn weights(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("model/nets.safetensors")).unwrap()
}

/// The log without the wall-clock field.
fn log(dir: &Path) -> Vec<LogLine> {
    std::fs::read_to_string(dir.join("train-log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut line: LogLine = serde_json::from_str(l).unwrap();
            line.train_seconds = 0.0;
            line
        })
        .collect()
}

#[test]
fn killed_run_resumes_bit_for_bit() {
    let data = data();
    let root = tempfile::tempdir().unwrap();
    let (straight, killed) = (root.path().join("straight"), root.path().join("killed"));
    let opts = options(Variant::Jacobian);

    Trainer::new(&data, opts, &straight, false, &Device::Cpu)
        .unwrap()
        .run(&RUN, |_| {})
        .unwrap();

    // "Killed" after step 3: checkpoints at 2 exist, step 3's progress and its log are lost.
    let mut first = Trainer::new(&data, opts, &killed, false, &Device::Cpu).unwrap();
    let partial = first.run_until(3, &RUN, |_| {}).unwrap();
    assert_eq!(partial.steps, 3);
    assert!(
        !killed.join("model").exists(),
        "no final model before the end"
    );
    drop(first);

    let mut resumed = Trainer::new(&data, opts, &killed, false, &Device::Cpu).unwrap();
    assert_eq!(resumed.resumed_from(), 2);
    // The progress callback hears every step of this run and each evaluation before and after.
    let mut events = Vec::new();
    let summary = resumed
        .run(&RUN, |event| {
            events.push(match event {
                TrainProgress::Step { step, steps, loss } => {
                    assert!(loss.is_finite() && steps == 6);
                    format!("step {step}")
                }
                TrainProgress::Evaluating { step } => format!("evaluating {step}"),
                TrainProgress::Logged(line) => format!("logged {}", line.step),
            })
        })
        .unwrap();
    assert_eq!(
        events,
        [
            "step 3",
            "step 4",
            "evaluating 4",
            "logged 4",
            "step 5",
            "step 6",
            "evaluating 6",
            "logged 6"
        ]
    );
    assert_eq!((summary.resumed_from, summary.steps), (2, 6));
    // Every evaluated transfer is also checked face by face for inverted faces.
    let eval = summary.last.as_ref().and_then(|l| l.eval.as_ref()).unwrap();
    let faces = data.train().face_count();
    assert_eq!(eval.reconstruction_flips.meshes, 2);
    assert_eq!(eval.reconstruction_flips.total.faces, 2 * faces);
    for t in &eval.targets {
        assert_eq!(t.flips.meshes, 2, "{}", t.name);
        // The test identities share the source's topology; after 6 steps the transfers are
        // still close to the template, so hardly a face is inside out.
        assert_eq!(t.flips.total.faces, 2 * faces, "{}", t.name);
        assert!(
            t.flips.total.inverted * 100 <= t.flips.total.faces,
            "{:?}",
            t.flips
        );
        // Nor does any face pass through another.
        assert_eq!(t.crossings, 0, "{}", t.name);
    }

    assert_eq!(
        weights(&straight),
        weights(&killed),
        "weights differ after resuming"
    );
    assert_eq!(log(&straight), log(&killed));
    assert_eq!(log(&straight).len(), 3);
    // The two newest checkpoints are kept.
    let mut kept: Vec<String> = std::fs::read_dir(killed.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with("step-"))
        .collect();
    kept.sort();
    assert_eq!(kept, ["step-00000004", "step-00000006"]);
}

/// Rerunning a finished run takes no step and reports the evaluation it ended with.
#[test]
fn a_finished_run_rerun_reports_its_last_evaluation() {
    let data = data();
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("run");
    let opts = TrainOptions {
        steps: 3,
        ..options(Variant::Jacobian)
    };
    let first = Trainer::new(&data, opts, &out, false, &Device::Cpu)
        .unwrap()
        .run(&RUN, |_| {})
        .unwrap();
    let again = Trainer::new(&data, opts, &out, false, &Device::Cpu)
        .unwrap()
        .run(&RUN, |_| {})
        .unwrap();
    assert_eq!((again.resumed_from, again.steps), (3, 3));
    let (a, b) = (first.last.unwrap(), again.last.unwrap());
    assert_eq!(a.step, 3);
    assert_eq!(
        serde_json::to_value(&a).unwrap(),
        serde_json::to_value(&b).unwrap()
    );
    assert_eq!(log(&out).len(), 2, "no line appended");
}

#[test]
fn resuming_with_other_options_is_refused() {
    let data = data();
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("run");
    let opts = options(Variant::Vertex);
    Trainer::new(&data, opts, &out, false, &Device::Cpu)
        .unwrap()
        .run_until(2, &RUN, |_| {})
        .unwrap();
    let other = TrainOptions { lr: 5e-4, ..opts };
    let err = Trainer::new(&data, other, &out, false, &Device::Cpu).unwrap_err();
    match &err {
        PipelineError::ResumeMismatch { field, .. } => assert_eq!(*field, "lr"),
        e => panic!("expected a resume mismatch, got {e}"),
    }
    assert!(err.to_string().contains("--fresh"), "{err}");
    // --fresh starts over.
    let fresh = Trainer::new(&data, other, &out, true, &Device::Cpu).unwrap();
    assert_eq!(fresh.resumed_from(), 0);
    drop(fresh);
    // Other data is refused too.
    let less = data
        .clone()
        .with_train(data.train().select(&[0, 1, 2]).unwrap())
        .unwrap();
    let err = Trainer::new(&less, opts, &out, false, &Device::Cpu).unwrap_err();
    assert!(
        matches!(err, PipelineError::ResumeMismatch { field: "data", .. }),
        "{err}"
    );
}

#[test]
fn model_folder_round_trips_and_transfers_identically() {
    let data = data();
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("run");
    let opts = TrainOptions {
        steps: 2,
        ..options(Variant::Jacobian)
    };
    let summary = Trainer::new(&data, opts, &out, false, &Device::Cpu)
        .unwrap()
        .run(&RUN, |_| {})
        .unwrap();
    let model = PoseModel::load(&summary.model_dir, &Device::Cpu).unwrap();
    assert_eq!(model.variant(), Variant::Jacobian);
    assert_eq!(model.provenance()["steps"], 2);
    let target = npr_pipeline::TargetTemplate::new(
        data.eval().unwrap().targets()[0].template(),
        Variant::Jacobian,
    )
    .unwrap();
    let pose = &data.eval().unwrap().source().poses()[0];
    let a = model.transfer(pose, &target).unwrap();
    let again = PoseModel::load(&summary.model_dir, &Device::Cpu).unwrap();
    let b = again.transfer(pose, &target).unwrap();
    assert_eq!(a.positions(), b.positions());
    assert_eq!(
        a.vertex_count(),
        data.eval().unwrap().targets()[0].vertex_count()
    );

    let err = PoseModel::load(root.path(), &Device::Cpu).unwrap_err();
    assert!(err.to_string().contains("not a model folder"), "{err}");
}

/// `changed` differs from `base` in the training option `field`. Both train 4 steps from the same
/// initialization into `root`; the option must change the weights, a killed run of `changed`
/// must resume bit for bit, and its checkpoints must refuse `other` naming `field`. Returns the
/// first step's loss of `base` and of `changed`.
fn assert_option_is_used_and_resumes(
    data: &TransferSet,
    root: &Path,
    (base, changed, other): (TrainOptions, TrainOptions, TrainOptions),
    field: &str,
) -> (f32, f32) {
    let run = |options: TrainOptions, dir: &Path| {
        let mut first = None;
        Trainer::new(data, options, dir, false, &Device::Cpu)
            .unwrap()
            .run(&RUN, |p| {
                if let TrainProgress::Step { step: 1, loss, .. } = p {
                    first = Some(loss);
                }
            })
            .unwrap();
        first.unwrap()
    };
    let (plain, straight, killed) = (
        root.join("plain"),
        root.join("straight"),
        root.join("killed"),
    );
    let losses = (run(base, &plain), run(changed, &straight));
    assert_ne!(weights(&plain), weights(&straight), "{field} is used");
    Trainer::new(data, changed, &killed, false, &Device::Cpu)
        .unwrap()
        .run_until(3, &RUN, |_| {})
        .unwrap();
    let mut resumed = Trainer::new(data, changed, &killed, false, &Device::Cpu).unwrap();
    assert_eq!(resumed.resumed_from(), 2);
    resumed.run(&RUN, |_| {}).unwrap();
    drop(resumed);
    assert_eq!(weights(&straight), weights(&killed));
    match Trainer::new(data, other, &killed, false, &Device::Cpu).unwrap_err() {
        PipelineError::ResumeMismatch { field: f, .. } => assert_eq!(f, field),
        e => panic!("expected a resume mismatch on {field}, got {e}"),
    }
    losses
}

/// Each of `bad` is refused before training with an error naming `field`.
fn assert_refused(data: &TransferSet, root: &Path, bad: &[TrainOptions], field: &str) {
    for &options in bad {
        let err = Trainer::new(data, options, &root.join("bad"), false, &Device::Cpu).unwrap_err();
        assert!(err.to_string().contains(field), "{err}");
    }
}

#[test]
fn anchor_jitter_changes_training_and_resumes_bit_for_bit() {
    let data = data();
    let root = tempfile::tempdir().unwrap();
    let opts = TrainOptions {
        steps: 4,
        ..options(Variant::Jacobian)
    };
    let jitter = |anchor_jitter| TrainOptions {
        anchor_jitter,
        ..opts
    };
    assert_option_is_used_and_resumes(
        &data,
        root.path(),
        (opts, jitter(0.5), jitter(1.0)),
        "anchor_jitter",
    );
    assert_refused(&data, root.path(), &[jitter(f64::NAN)], "anchor_jitter");
}

#[test]
fn jacobian_loss_changes_training_and_resumes_bit_for_bit() {
    let data = data();
    let root = tempfile::tempdir().unwrap();
    // The paper's vertex loss alone, against the default's vertex loss plus the term.
    let opts = TrainOptions {
        steps: 4,
        jacobian_loss: 0.0,
        ..options(Variant::Jacobian)
    };
    let weighted = TrainOptions {
        jacobian_loss: TrainOptions::JACOBIAN_LOSS,
        ..opts
    };
    let (plain_loss, weighted_loss) = assert_option_is_used_and_resumes(
        &data,
        root.path(),
        (opts, weighted, opts),
        "jacobian_loss",
    );
    // The first step starts from the same weights and pose: the term adds to its loss.
    assert!(
        weighted_loss > plain_loss,
        "{weighted_loss} against {plain_loss}"
    );
    let vertex_with_term = TrainOptions {
        jacobian_loss: 0.1,
        ..options(Variant::Vertex)
    };
    let negative = TrainOptions {
        jacobian_loss: -1.0,
        ..opts
    };
    assert_refused(
        &data,
        root.path(),
        &[negative, vertex_with_term],
        "jacobian_loss",
    );
}

#[test]
fn average_decay_changes_the_saved_model_and_resumes_bit_for_bit() {
    let data = data();
    let root = tempfile::tempdir().unwrap();
    let opts = TrainOptions {
        steps: 4,
        average_decay: 0.0,
        ..options(Variant::Jacobian)
    };
    let averaged = |average_decay| TrainOptions {
        average_decay,
        ..opts
    };
    let (plain_loss, averaged_loss) = assert_option_is_used_and_resumes(
        &data,
        root.path(),
        (opts, averaged(TrainOptions::AVERAGE_DECAY), averaged(0.99)),
        "average_decay",
    );
    // The average is only read: the optimizer steps the same weights on the same loss.
    assert_eq!(plain_loss, averaged_loss);
    let (plain, straight) = (
        log(&root.path().join("plain")),
        log(&root.path().join("straight")),
    );
    assert_eq!(plain[0].train_loss, straight[0].train_loss);
    assert_ne!(
        plain[0].eval.as_ref().unwrap().reconstruction.pmd,
        straight[0].eval.as_ref().unwrap().reconstruction.pmd,
        "evaluations read the averaged weights"
    );
    assert_refused(
        &data,
        root.path(),
        &[averaged(1.0), averaged(-0.5), averaged(f64::NAN)],
        "average_decay",
    );
}

/// One run per output folder: a second trainer on a folder in use is refused with a message
/// naming the holder, and the folder is free again once the first is gone.
#[test]
fn a_second_trainer_on_a_busy_folder_is_refused() {
    let data = data();
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("run");
    let opts = options(Variant::Vertex);
    let first = Trainer::new(&data, opts, &out, false, &Device::Cpu).unwrap();
    let err = Trainer::new(&data, opts, &out, false, &Device::Cpu).unwrap_err();
    assert!(
        matches!(err, PipelineError::Fs(npr_fs::FsError::FolderBusy { .. })),
        "{err}"
    );
    assert!(
        err.to_string()
            .contains(&format!("pid {}", std::process::id())),
        "{err}"
    );
    drop(first);
    Trainer::new(&data, opts, &out, false, &Device::Cpu).unwrap();
}

/// A NaN that reaches the loss (injected into the weights) stops training with
/// `Diverged` naming the step, before the optimizer touches any weight: the checkpoint written
/// before it is unchanged and a new trainer resumes from it with finite weights.
#[test]
fn a_nan_loss_stops_training_and_keeps_the_last_checkpoint() {
    let data = data();
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("run");
    let opts = options(Variant::Jacobian);
    let mut trainer = Trainer::new(&data, opts, &out, false, &Device::Cpu).unwrap();
    trainer.run_until(2, &RUN, |_| {}).unwrap();
    let checkpoint = out.join("checkpoints/step-00000002/nets.safetensors");
    let before = std::fs::read(&checkpoint).unwrap();
    for var in trainer.model().nets().varmap().all_vars() {
        let nan = (var.as_tensor().ones_like().unwrap() * f64::NAN).unwrap();
        var.set(&nan).unwrap();
    }
    let err = trainer.run(&RUN, |_| {}).unwrap_err();
    assert!(
        matches!(err, PipelineError::Diverged { step: 3, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("at step 3"), "{err}");
    assert_eq!(trainer.step(), 2, "the diverged step is not counted");
    assert_eq!(std::fs::read(&checkpoint).unwrap(), before);
    assert!(!out.join("model").exists(), "no model from a diverged run");
    drop(trainer);
    let resumed = Trainer::new(&data, opts, &out, false, &Device::Cpu).unwrap();
    assert_eq!(resumed.resumed_from(), 2);
    for (name, var) in resumed
        .model()
        .nets()
        .varmap()
        .data()
        .lock()
        .unwrap()
        .iter()
    {
        let values = var
            .as_tensor()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        assert!(values.iter().all(|v| v.is_finite()), "{name}");
    }
}

/// Damaged artefacts are refused with an error naming the file, never loaded as wrong weights:
/// a bit flipped in the model's or a checkpoint's weights or optimizer moments (caught by the
/// CRC-32 in their metadata), a truncated weight file, a model.json without its variant, the
/// networks' JSON of another configuration.
#[test]
fn damaged_models_and_checkpoints_are_refused_naming_the_file() {
    let data = data();
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("run");
    let opts = TrainOptions {
        steps: 2,
        ..options(Variant::Jacobian)
    };
    let run = RunOptions {
        checkpoint_every: 1,
        ..RUN
    };
    Trainer::new(&data, opts, &out, false, &Device::Cpu)
        .unwrap()
        .run(&run, |_| {})
        .unwrap();
    let model = out.join("model");
    let checkpoint = out.join("checkpoints/step-00000002");
    let damage = |path: &Path, f: &dyn Fn(&mut Vec<u8>)| {
        let good = std::fs::read(path).unwrap();
        let mut bad = good.clone();
        f(&mut bad);
        std::fs::write(path, &bad).unwrap();
        good
    };
    let flip_middle = |b: &mut Vec<u8>| {
        let i = b.len() / 2;
        b[i] ^= 0x04;
    };
    let expect_named = |err: String, file: &str| {
        assert!(err.contains(file), "{file}: {err}");
    };

    let weights = model.join("nets.safetensors");
    let good = damage(&weights, &flip_middle);
    let err = PoseModel::load(&model, &Device::Cpu).unwrap_err();
    assert!(
        matches!(
            &err,
            PipelineError::Nets(npr_nets::NetsError::CorruptFile { .. })
        ),
        "{err}"
    );
    expect_named(err.to_string(), "nets.safetensors");
    std::fs::write(&weights, &good[..good.len() - 1000]).unwrap();
    expect_named(
        PoseModel::load(&model, &Device::Cpu)
            .unwrap_err()
            .to_string(),
        "nets.safetensors",
    );
    std::fs::write(&weights, &good).unwrap();
    PoseModel::load(&model, &Device::Cpu).unwrap();

    let info = model.join("model.json");
    let good_info = damage(&info, &|b| {
        let mut v: serde_json::Value = serde_json::from_slice(b).unwrap();
        v.as_object_mut().unwrap().remove("variant");
        *b = serde_json::to_vec(&v).unwrap();
    });
    expect_named(
        PoseModel::load(&model, &Device::Cpu)
            .unwrap_err()
            .to_string(),
        "model.json",
    );
    std::fs::write(&info, good_info).unwrap();

    let config = model.join("nets.json");
    let good_config = damage(&config, &|b| {
        let text = String::from_utf8(b.clone()).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let width = v
            .pointer_mut("/config/extractor/token_width")
            .unwrap_or_else(|| panic!("nets.json has no extractor token_width: {text}"));
        *width = serde_json::json!(width.as_u64().unwrap() * 2);
        *b = serde_json::to_vec(&v).unwrap();
    });
    expect_named(
        PoseModel::load(&model, &Device::Cpu)
            .unwrap_err()
            .to_string(),
        "nets.json",
    );
    std::fs::write(&config, good_config).unwrap();

    for file in ["nets.safetensors", "adam.safetensors"] {
        let path = checkpoint.join(file);
        let good = damage(&path, &flip_middle);
        let err = Trainer::new(&data, opts, &out, false, &Device::Cpu)
            .err()
            .unwrap_or_else(|| panic!("a flipped bit in {file} was loaded"));
        expect_named(err.to_string(), file);
        std::fs::write(&path, good).unwrap();
    }
    Trainer::new(&data, opts, &out, false, &Device::Cpu).unwrap();
}
