//! The identity classifier: a synthetic task learned, save / load, exact resume, the errors.

use std::ops::ControlFlow;
use std::path::Path;

use npr_render::Image;
use npr_vision::classifier::{Augmentation, LabelledImages, Progress, TrainOptions, TrainingData};
use npr_vision::{Classifier, ResNet18Config, Stem, VisionError, train_classifier};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Class 0: a disc, 1: a square, 2: a cross, dark grey on white, 48 px, at a random position
/// and size (the "pose"), like a render of one of three identities.
fn shapes(count: usize, seed: u64) -> (Vec<Image>, Vec<usize>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut images, mut labels) = (Vec::new(), Vec::new());
    for i in 0..count {
        let class = i % 3;
        let mut image = Image::filled(48, 48, [255, 255, 255, 255]).unwrap();
        let r = rng.random_range(8.0f32..14.0);
        let (cx, cy) = (
            rng.random_range(18.0f32..30.0),
            rng.random_range(18.0f32..30.0),
        );
        for y in 0..48 {
            for x in 0..48 {
                let (dx, dy) = ((x as f32 - cx).abs(), (y as f32 - cy).abs());
                let inside = match class {
                    0 => dx * dx + dy * dy <= r * r,
                    1 => dx <= r * 0.8 && dy <= r * 0.8,
                    _ => (dx <= r && dy <= r * 0.3) || (dy <= r && dx <= r * 0.3),
                };
                if inside {
                    image.set_pixel(x, y, [60, 60, 70, 255]);
                }
            }
        }
        images.push(image);
        labels.push(class);
    }
    (images, labels)
}

fn names() -> Vec<String> {
    ["disc", "square", "cross"].map(String::from).to_vec()
}

fn small_config() -> ResNet18Config {
    ResNet18Config {
        classes: 3,
        input_size: 32,
        base_width: 8,
        stem: Stem::ImageNet,
    }
}

fn options(epochs: usize) -> TrainOptions {
    TrainOptions {
        epochs,
        batch_size: 16,
        learning_rate: 3e-3,
        weight_decay: 1e-2,
        seed: 7,
        augmentation: Augmentation::default(),
    }
}

fn continue_always(_: &Progress) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

struct Sets {
    train: (Vec<Image>, Vec<usize>),
    validation: (Vec<Image>, Vec<usize>),
    names: Vec<String>,
}

impl Sets {
    fn new(train: usize, validation: usize) -> Self {
        Self {
            train: shapes(train, 1),
            validation: shapes(validation, 2),
            names: names(),
        }
    }

    fn data(&self) -> TrainingData<'_> {
        TrainingData {
            train: LabelledImages {
                images: &self.train.0,
                labels: &self.train.1,
            },
            validation: LabelledImages {
                images: &self.validation.0,
                labels: &self.validation.1,
            },
            class_names: &self.names,
        }
    }
}

fn train(sets: &Sets, epochs: usize, checkpoint: &Path) -> Classifier {
    train_classifier(
        &sets.data(),
        small_config(),
        &options(epochs),
        json!({"side": 48}),
        checkpoint,
        continue_always,
    )
    .unwrap()
}

/// Three shapes at random positions and sizes: ≥ 95 % on held-out images in a few seconds; the
/// callback sees every step and epoch; a saved and loaded classifier predicts the same.
#[test]
fn learns_shapes_and_round_trips() {
    let sets = Sets::new(192, 96);
    let root = tempfile::tempdir().unwrap();
    let (mut steps, mut epochs) = (0, Vec::new());
    let config = ResNet18Config {
        base_width: 16,
        ..small_config()
    };
    let classifier = train_classifier(
        &sets.data(),
        config,
        &options(12),
        json!({"side": 48}),
        &root.path().join("checkpoint"),
        |p| {
            match p {
                Progress::Step { loss, .. } => {
                    assert!(loss.is_finite());
                    steps += 1
                }
                Progress::Epoch(summary) => epochs.push(summary.clone()),
            }
            ControlFlow::Continue(())
        },
    )
    .unwrap();
    assert_eq!(steps, 12 * (192 / 16));
    assert_eq!(epochs.len(), 12);
    let (images, labels) = &sets.validation;
    let accuracy = classifier.accuracy(images, labels).unwrap();
    assert!(
        accuracy >= 0.95,
        "validation accuracy {accuracy}, epochs {epochs:?}"
    );
    assert_eq!(classifier.info().validation_accuracy, Some(accuracy));
    assert!(epochs[11].loss < epochs[0].loss, "{epochs:?}");

    let dir = root.path().join("classifier");
    classifier.save(&dir).unwrap();
    let loaded = Classifier::load(&dir).unwrap();
    assert_eq!(loaded.info(), classifier.info());
    assert_eq!(
        loaded.probabilities(images).unwrap(),
        classifier.probabilities(images).unwrap()
    );
    assert_eq!(
        loaded.predict(images).unwrap(),
        classifier.predict(images).unwrap()
    );
    loaded.check_protocol(&json!({"side": 48})).unwrap();
    assert!(matches!(
        loaded.check_protocol(&json!({"side": 64})),
        Err(VisionError::ProtocolMismatch { .. })
    ));
}

/// Stopped by the callback in the middle of epoch 2 and run again from its checkpoint, training
/// ends with the same weights, bit for bit, as an uninterrupted run; a finished checkpoint gives
/// the classifier back at once.
#[test]
fn resume_is_exact() {
    let sets = Sets::new(48, 12);
    let root = tempfile::tempdir().unwrap();
    let straight = train(&sets, 3, &root.path().join("straight"));

    let resumed_dir = root.path().join("resumed");
    let stopped = train_classifier(
        &sets.data(),
        small_config(),
        &options(3),
        json!({"side": 48}),
        &resumed_dir,
        |p| match p {
            Progress::Step {
                epoch: 1, step: 1, ..
            } => ControlFlow::Break(()),
            _ => ControlFlow::Continue(()),
        },
    );
    assert!(
        matches!(
            stopped,
            Err(VisionError::Interrupted { epochs_done: 1, .. })
        ),
        "{stopped:?}"
    );
    let resumed = train(&sets, 3, &resumed_dir);
    let again = train(&sets, 3, &resumed_dir);
    for (classifier, name) in [
        (&straight, "straight"),
        (&resumed, "resumed"),
        (&again, "again"),
    ] {
        classifier
            .save(&root.path().join(format!("out-{name}")))
            .unwrap();
    }
    let weights = |name: &str| {
        std::fs::read(root.path().join(format!("out-{name}/model.safetensors"))).unwrap()
    };
    assert!(
        weights("straight") == weights("resumed"),
        "resumed weights differ"
    );
    assert!(
        weights("straight") == weights("again"),
        "finished checkpoint not reused"
    );
    assert_eq!(straight.info(), resumed.info());

    // Another run's options: the checkpoint is refused, not silently mixed.
    let other = train_classifier(
        &sets.data(),
        small_config(),
        &options(4),
        json!(null),
        &resumed_dir,
        continue_always,
    );
    assert!(
        matches!(other, Err(VisionError::CheckpointMismatch { .. })),
        "{other:?}"
    );
}

/// An empty set, a label count that differs from the image count, a label ≥ classes, and a
/// folder whose JSON describes another network are refused with their own errors.
#[test]
fn refuses_bad_inputs() {
    let sets = Sets::new(6, 3);
    let root = tempfile::tempdir().unwrap();
    let run = |data: TrainingData<'_>| {
        train_classifier(
            &data,
            small_config(),
            &options(1),
            json!(null),
            &root.path().join("c"),
            continue_always,
        )
        .unwrap_err()
    };
    let mut data = sets.data();
    data.train.images = &[];
    data.train.labels = &[];
    assert!(matches!(run(data), VisionError::EmptySet { set: "train" }));
    let mut data = sets.data();
    data.train.labels = &sets.train.1[..5];
    assert!(matches!(
        run(data),
        VisionError::LabelCount {
            set: "train",
            images: 6,
            labels: 5
        }
    ));
    let bad_labels = vec![0, 1, 3];
    let mut data = sets.data();
    data.validation.labels = &bad_labels;
    let err = run(data);
    assert!(
        matches!(
            err,
            VisionError::LabelOutOfRange {
                set: "validation",
                index: 2,
                label: 3,
                classes: 3
            }
        ),
        "{err}"
    );

    let classifier = train(&sets, 1, &root.path().join("ok"));
    let (images, labels) = &sets.validation;
    assert!(matches!(
        classifier.accuracy(&[], &[]),
        Err(VisionError::EmptySet { .. })
    ));
    assert!(matches!(
        classifier.accuracy(images, &labels[..2]),
        Err(VisionError::LabelCount { .. })
    ));

    // The JSON edited to another width: the weights are not that network's.
    let dir = root.path().join("classifier");
    classifier.save(&dir).unwrap();
    let json_path = dir.join("classifier.json");
    let text = std::fs::read_to_string(&json_path).unwrap();
    std::fs::write(
        &json_path,
        text.replace("\"base_width\": 8", "\"base_width\": 16"),
    )
    .unwrap();
    match Classifier::load(&dir) {
        Err(VisionError::WeightsMismatch {
            mismatched,
            missing,
            unexpected,
            ..
        }) => {
            assert!(
                mismatched.iter().any(|m| m.starts_with("conv1.weight")),
                "{mismatched:?}"
            );
            assert!(missing.is_empty() && unexpected.is_empty());
        }
        other => panic!("expected a weights mismatch, got {other:?}"),
    }
}
