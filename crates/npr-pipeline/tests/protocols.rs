//! The evaluation protocols of docs/results.md on tiny torus sets: the body protocol through
//! a benchmark folder (manifest and caches), the animal protocol on a pair with held-out and
//! training poses, the generation protocol with a tiny diffusion model, the image protocol with
//! small renders, a small classifier and quadrant colours as image features. Each figure of the tables is checked against a computation of its own, and a
//! second run reuses the trainings and the α fits with the same figures.

use std::path::Path;

use npr_data::anny::MacroParams;
use npr_data::anny::benchmark::{BenchmarkConfig, BenchmarkManifest};
use npr_data::{PoseSet, TransferSet};
use npr_diffusion::{DenoiserConfig, DiffusionConfig, Standardization};
use npr_eval::{ErrorSummary, VertexErrors};
use npr_geom::primitives::torus;
use npr_geom::{DVec3, TriMesh};
use npr_nets::NetsConfig;
use npr_pipeline::protocol::{
    AnimalPair, AnimalProtocol, BodyBenchmark, BodyProtocol, GenerationProtocol, ProtocolEvent,
    RefineSettings, Training, animal_protocol, animal_table, body_protocol, generation_protocol,
};
use npr_pipeline::{PoseModel, PreparedMesh, Resume, Variant, measured_config};

/// Pose `k` of any torus: lifted and sheared by amounts that grow with `k`, so the same pose
/// reads alike on every identity.
fn posed(template: &TriMesh, k: usize) -> TriMesh {
    let a = 0.08 * (k as f64 + 1.0);
    let p = template
        .positions()
        .iter()
        .map(|p| *p + DVec3::new(0.0, 0.3 * a * p.z, a * p.x * p.x))
        .collect();
    template.with_positions(format!("pose-{k}"), p).unwrap()
}

fn identity(name: &str, minor: f64, poses: std::ops::Range<usize>) -> PoseSet {
    let template = torus(16, 8, 0.3, minor, 0.05, 1).unwrap();
    let posed = poses.map(|k| posed(&template, k)).collect();
    PoseSet::new(name, template, posed).unwrap()
}

/// Networks small enough for 128-vertex tori.
fn training() -> Training {
    let mut nets = NetsConfig::small_rest();
    nets.extractor.keypoints = 16;
    nets.extractor.mid_points = 64;
    Training {
        seed: 3,
        nets: Some(nets),
        ..Training::default()
    }
}

/// 3 steps of batch 2 of a diffusion model with denoisers small enough for these tests.
fn tiny_diffusion(standardization: Standardization) -> npr_diffusion::TrainOptions {
    let denoiser = DenoiserConfig {
        width: 16,
        depth: 1,
        heads: 2,
        mlp_hidden: 16,
        time_features: 8,
    };
    npr_diffusion::TrainOptions {
        config: DiffusionConfig {
            keypoint_denoiser: denoiser,
            feature_denoiser: denoiser,
            standardization,
            ..DiffusionConfig::small()
        },
        steps: 3,
        batch: 2,
        ..npr_diffusion::TrainOptions::small()
    }
}

/// A benchmark folder as `cargo xtask make-body-benchmark` lays it out: 4 training poses, 3
/// test poses, two close identities and one wide one, each also in the training poses.
fn write_benchmark(dir: &Path) {
    let config = BenchmarkConfig {
        train_poses: 4,
        test_poses: 3,
        close: 2,
        wide: 1,
        ood_poses: 0,
        reduced: true,
        ..BenchmarkConfig::default()
    };
    let manifest = BenchmarkManifest::new(&config, &[MacroParams::default(); 3], 128, 256);
    identity("source", 0.1, 0..4)
        .write_cache(dir.join(&manifest.train))
        .unwrap();
    identity("source", 0.1, 4..7)
        .write_cache(dir.join(&manifest.test_source))
        .unwrap();
    for (i, (entry, minor)) in manifest
        .test_identities
        .iter()
        .zip([0.11, 0.09, 0.15])
        .enumerate()
    {
        identity(&format!("identity-{i}"), minor, 4..7)
            .write_cache(dir.join(&entry.file))
            .unwrap();
        identity(&format!("identity-{i}"), minor, 0..4)
            .write_cache(dir.join(&entry.train_file))
            .unwrap();
    }
    manifest.write(dir).unwrap();
}

/// The no-transfer floor computed here: each reference against the target at rest, both in
/// the target's unit-cube frame.
fn floor(target: &PoseSet, poses: usize) -> ErrorSummary {
    let prepared = PreparedMesh::new(target.template()).unwrap();
    let mut sum = ErrorSummary::default();
    for pose in &target.poses()[..poses] {
        let reference = prepared.prepare_pose(pose).unwrap();
        sum.push(&VertexErrors::between(prepared.mesh(), &reference).unwrap());
    }
    sum
}

#[derive(Default)]
struct Heard {
    notes: Vec<String>,
    trainings: Vec<(u64, u64)>,
    steps: usize,
    counts: Vec<u64>,
}

impl Heard {
    fn hear(&mut self, event: ProtocolEvent<'_>) {
        match event {
            ProtocolEvent::Note(line) => self.notes.push(line.to_owned()),
            ProtocolEvent::TrainingStarted { step, steps } => self.trainings.push((step, steps)),
            ProtocolEvent::Training(npr_pipeline::TrainProgress::Step { .. }) => self.steps += 1,
            ProtocolEvent::CountStarted { total } => self.counts.push(total),
            _ => {}
        }
    }
}

#[test]
fn body_protocol_reproduces_its_table_and_reuses_its_runs() {
    let root = tempfile::tempdir().unwrap();
    let bench_dir = root.path().join("bench");
    std::fs::create_dir_all(&bench_dir).unwrap();
    write_benchmark(&bench_dir);
    let bench = BodyBenchmark::open(&bench_dir, 2).unwrap();
    assert_eq!(bench.set.held_out_marks(), [true, true, true, false, false]);
    assert_eq!(bench.spreads.len(), 3);
    assert!(bench.spreads[1] < 0.1 && bench.spreads[2] > 0.1);
    let protocol = BodyProtocol {
        steps: 3,
        test_poses: 2,
        variants: Variant::ALL.to_vec(),
        training: training(),
        refine: Some(RefineSettings {
            steps: 2,
            lr: None,
            weights: None,
            thick: None,
            seed: 0,
        }),
        refine_identities: Some(vec![0, 2]),
    };
    let out = root.path().join("out");
    let mut heard = Heard::default();
    let report = body_protocol(&bench, &protocol, &out, |e| heard.hear(e)).unwrap();
    // Two trainings from scratch, three steps each; two evaluations of 2 poses, two α fits.
    assert_eq!(heard.trainings, [(0, 3), (0, 3)]);
    assert_eq!(heard.steps, 6);
    assert_eq!(heard.counts, [2, 2, 2, 2]);
    assert!(heard.notes.iter().any(|n| n.starts_with("Jacobian + α")));

    let r = &report.results;
    assert_eq!(
        (r.vertices, r.faces, r.steps, r.test_poses),
        (128, 256, 3, 2)
    );
    assert_eq!((r.identities.len(), r.seen_poses), (3, 2));
    let held = bench.set.held_out().unwrap().unwrap();
    let targets = held.targets();
    let seen = bench.set.seen().unwrap().unwrap();
    for (i, row) in r.identities.iter().enumerate() {
        assert_eq!(row.name, format!("identity-{i}"));
        assert_eq!(row.spread, bench.spreads[i]);
        let expected = floor(&targets[i], 2);
        assert_eq!(row.no_transfer.count, 2);
        assert!((row.no_transfer.pmd - expected.pmd).abs() < 1e-12 * expected.pmd.max(1e-30));
        assert_eq!(row.refined.is_some(), i != 1, "identity {i}");
        assert!(row.vertex.is_some());
        // The paper's protocol: the first two training poses on the identity.
        let seen_floor = floor(&seen.targets()[i], 2);
        let got = row.seen_no_transfer.unwrap();
        assert!((got.pmd - seen_floor.pmd).abs() < 1e-12 * seen_floor.pmd);
        assert_eq!(row.seen_jacobian.as_ref().unwrap().0.count, 2);
        assert!(row.seen_vertex.is_some());
        // The poses move the tori: an untrained-for-long model does not sit exactly on the
        // references, and neither does the target at rest.
        assert!(row.jacobian.pmd > 0.0 && row.no_transfer.pmd > 0.0);
    }
    let refined = r.identities[0].refined.as_ref().unwrap();
    assert!(refined.2.is_some(), "fitted here, with its time");

    let table = r.table();
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| l.starts_with("| "))
        .skip(2)
        .collect();
    assert_eq!(rows.len(), 8, "{table}");
    assert!(rows[0].starts_with("| Jacobian (ours, small) | 2 close + 1 wide |"));
    assert!(rows[1].starts_with("| vertex (Sec. 3.2, small) | 2 close + 1 wide |"));
    assert!(rows[2].starts_with("| no transfer (target at rest) | 2 close + 1 wide |"));
    assert!(
        rows[3].starts_with("| Jacobian, training poses (paper's protocol) | 2 close + 1 wide |")
    );
    assert!(rows[5].starts_with("| no transfer, training poses | 2 close + 1 wide |"));
    assert!(rows[6].contains("| 1 close + 1 wide refined |"));
    assert!(rows[7].starts_with("| Jacobian + α (Sec. 3.4) |"));
    // The floor over all identities, as the table states it.
    let mut all = ErrorSummary::default();
    for t in targets {
        all.merge(&floor(t, 2));
    }
    assert!(
        rows[2].contains(&format!("| {:.4} |", all.pmd * 1e3)),
        "{table}"
    );
    assert!(
        table.contains("3 identities (2 close, 1 wide) × 2 test poses each (and 2 training poses)")
    );
    assert!(table.contains("α: 2 steps of batch"));

    // Rows: the refined close identity and the refined wide one; two poses of source,
    // reference, Jacobian, Jacobian + α and vertex each.
    let pictures = report.picture_rows().unwrap();
    assert_eq!(pictures.len(), 2);
    assert!(pictures.iter().all(|row| row.len() == 10));
    assert_eq!(pictures[1][1].1, "identity-2 reference");
    let seen_pictures = report.seen_picture_rows().unwrap().unwrap();
    assert_eq!(seen_pictures.len(), 2);
    assert_ne!(
        seen_pictures[0][0].0.positions(),
        pictures[0][0].0.positions(),
        "training poses, not test poses"
    );

    let json = serde_json::to_string(r).unwrap();
    let back: npr_pipeline::protocol::BodyResults = serde_json::from_str(&json).unwrap();
    assert_eq!(&back, r);

    // Again, not fresh: the finished trainings and the α fits are reused, the figures equal.
    let mut again = Heard::default();
    let second = body_protocol(&bench, &protocol, &out, |e| again.hear(e)).unwrap();
    assert_eq!(again.trainings, [(3, 3), (3, 3)]);
    assert_eq!(again.steps, 0);
    for (a, b) in r.identities.iter().zip(&second.results.identities) {
        assert_eq!(a.jacobian, b.jacobian);
        assert_eq!(a.vertex, b.vertex);
        assert_eq!(a.no_transfer, b.no_transfer);
        assert_eq!(a.seen_jacobian, b.seen_jacobian);
        assert_eq!(
            a.refined.as_ref().map(|(e, f, _)| (e, f)),
            b.refined.as_ref().map(|(e, f, _)| (e, f))
        );
        if let Some((_, _, seconds)) = &b.refined {
            assert_eq!(*seconds, None, "reused, not fitted again");
        }
    }
    assert!(
        second
            .results
            .table()
            .contains("reused from an earlier run")
    );
}

#[test]
fn body_protocol_refuses_bad_choices_by_name() {
    let set = TransferSet::new("tori", identity("source", 0.1, 0..2))
        .with_eval(
            npr_data::EvalPoses::new(
                identity("source", 0.1, 2..4),
                vec![identity("a", 0.12, 2..4)],
            )
            .unwrap(),
        )
        .unwrap();
    let bench = BodyBenchmark {
        label: "tori".into(),
        set,
        spreads: vec![0.05],
    };
    let dir = tempfile::tempdir().unwrap();
    let protocol = BodyProtocol {
        refine_identities: Some(vec![1]),
        ..BodyProtocol::default()
    };
    let err = body_protocol(&bench, &protocol, dir.path(), |_| {}).unwrap_err();
    assert!(
        err.to_string()
            .contains("1: the benchmark has 1 identities"),
        "{err}"
    );
    let bad = BodyBenchmark {
        spreads: vec![],
        ..bench
    };
    let err = body_protocol(&bad, &BodyProtocol::default(), dir.path(), |_| {}).unwrap_err();
    assert!(
        err.to_string().contains("0 spreads for 1 test identities"),
        "{err}"
    );
}

#[test]
fn animal_protocol_splits_held_out_and_training_poses() {
    let source = identity("cat", 0.1, 0..6);
    let target = identity("lion", 0.14, 0..6);
    let extra = vec![posed(source.template(), 9)];
    let pair = AnimalPair::split(
        "cat-lion",
        source,
        target.clone(),
        extra,
        |i| i % 2 == 0,
        true,
    )
    .unwrap();
    assert_eq!(
        pair.set.train().len(),
        4,
        "three seen poses and the extra one"
    );
    let protocol = AnimalProtocol {
        steps: 3,
        training: training(),
        refine: Some(RefineSettings {
            steps: 2,
            lr: None,
            weights: None,
            thick: None,
            seed: 0,
        }),
    };
    let dir = tempfile::tempdir().unwrap();
    let mut heard = Heard::default();
    let report = animal_protocol(&pair, &protocol, dir.path(), |e| heard.hear(e)).unwrap();
    assert_eq!(heard.trainings, [(0, 3)]);
    assert_eq!(heard.counts, [2], "one α fit of 2 steps");

    // Held out: poses 1, 3, 5; seen: 0, 2, 4; the floors computed here.
    let prepared = PreparedMesh::new(target.template()).unwrap();
    let mut floors = [ErrorSummary::default(), ErrorSummary::default()];
    for (i, pose) in target.poses().iter().enumerate() {
        let reference = prepared.prepare_pose(pose).unwrap();
        floors[i % 2].push(&VertexErrors::between(prepared.mesh(), &reference).unwrap());
    }
    let o = &report.outcome;
    assert_eq!((o.seen[0].count, o.held_out[0].count), (3, 3));
    assert!((o.seen[1].pmd - floors[0].pmd).abs() <= 1e-12 * floors[0].pmd);
    assert!((o.held_out[1].pmd - floors[1].pmd).abs() <= 1e-12 * floors[1].pmd);
    assert_eq!(o.flips[0].meshes + o.flips[1].meshes, 6);
    // The references are gently posed tori: no face crosses another.
    assert_eq!([o.crossings[0][1], o.crossings[1][1]], [0, 0]);
    // Tori thicker than a thin part: nothing to cross; every row has the column.
    assert_eq!(o.thin_crossed, [[0, 0], [0, 0]]);
    assert!(report.refined.is_some());

    let table = animal_table(std::slice::from_ref(&report));
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| l.starts_with("| cat-lion"))
        .collect();
    assert_eq!(rows.len(), 4, "{table}");
    assert!(rows[0].starts_with("| cat-lion | 3 held-out | "));
    assert!(rows[1].starts_with("| cat-lion | 3 training | "));
    assert!(rows[2].starts_with("| cat-lion + α | 3 held-out | "));
    assert!(
        rows[0].contains(&format!("| {:.4} |", floors[1].pmd * 1e3)),
        "{table}"
    );
    assert!(table.contains("cat-lion: α 2 steps of batch"), "{table}");

    let pictures = report.picture_rows();
    assert_eq!(pictures.len(), 3);
    assert_eq!(pictures[0][0].1, "source 1");
    assert!(pictures.iter().all(|row| row.len() == 4));
    // The animation: the target at rest, back in its own frame, and one frame per pose.
    let (base, frames) = report.frames().unwrap();
    assert_eq!(frames.len(), 6);
    let worst = base
        .positions()
        .iter()
        .zip(target.template().positions())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "{worst}");
}

#[test]
fn generation_protocol_scores_generated_poses_against_held_out_ones() {
    use candle_core::Device;
    use npr_diffusion::{SampleOptions, Sampler};
    use npr_nets::PoseNets;

    let source = identity("source", 0.1, 0..5);
    let set = TransferSet::new("tori", source.clone())
        .with_eval(
            npr_data::EvalPoses::new(
                identity("source", 0.1, 5..8),
                vec![identity("target", 0.14, 5..8)],
            )
            .unwrap(),
        )
        .unwrap();
    let nets = training().options(Variant::Jacobian, 1).config;
    let nets = measured_config(nets, source.template()).unwrap();
    let model = PoseModel::new(
        PoseNets::new(nets, 3, &Device::Cpu).unwrap(),
        source.template(),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let options = tiny_diffusion(Standardization::PerChannel);
    model
        .train_diffusion(
            dir.path(),
            source.poses(),
            options,
            Resume::DIFFUSION,
            |_| {},
        )
        .unwrap();
    let diffusion = model.load_diffusion(dir.path(), &Device::Cpu).unwrap();
    let protocol = GenerationProtocol {
        count: 4,
        sample: SampleOptions {
            sampler: Sampler::Ddim { steps: 4 },
            seed: 5,
            ..SampleOptions::default()
        },
    };
    let report = generation_protocol(&model, dir.path(), &diffusion, &set, &protocol).unwrap();
    assert_eq!(
        (report.count, report.references, report.training_poses),
        (4, 3, 5)
    );
    let rows: Vec<(&str, &str)> = report
        .rows
        .iter()
        .map(|r| (r.target.as_str(), r.poses.as_str()))
        .collect();
    let src = model.source().name();
    assert_eq!(
        rows,
        [
            (src, "generated"),
            (src, "Gaussian floor"),
            (src, "training poses (ceiling)"),
            (src, "held-out references"),
            ("target", "generated"),
            ("target", "Gaussian floor"),
            ("target", "held-out references"),
        ]
    );
    for r in &report.rows {
        let s = r.scores;
        assert!((0.0..=1.0).contains(&s.coverage) && (0.0..=1.0).contains(&s.nna));
        if r.poses == "held-out references" {
            // The references against themselves: all covered, matched at 0, copies.
            assert_eq!((s.coverage, s.mmd, s.nna), (1.0, 0.0, 0.0));
            assert!(r.edge_distortion > 0.0, "posed, so edges change");
            // Gently posed tori: nothing passes through anything.
            assert_eq!((r.self_intersecting, r.crossing_pairs), (0.0, 0.0));
        } else {
            assert!(s.mmd > 0.0);
        }
        assert!((0.0..=1.0).contains(&r.self_intersecting) && r.crossing_pairs >= 0.0);
    }
    // The training latents' leave-one-out distance is to another pose, never 0.
    let m = report.memorization;
    assert!(m.training > 0.0 && m.training.is_finite() && m.generated.is_finite());
    assert_eq!(report.picture.len(), 2);
    assert!(report.picture.iter().all(|row| row.len() == 4));
    let table = report.table();
    assert!(table.starts_with("memorization: "));
    assert!(
        table.contains("| target | held-out references | 100.0 | 0.000 | 0.0 |"),
        "{table}"
    );
    // The same seed, the same figures (the training latents now come from the cache).
    let again = generation_protocol(&model, dir.path(), &diffusion, &set, &protocol).unwrap();
    assert_eq!(again.rows, report.rows);
    assert_eq!(again.memorization, report.memorization);
}

/// Image features for the image protocol's test: the mean colour of each quadrant (12 values),
/// so FID and KID see where the silhouette is without an Inception network.
struct QuadrantColours;

impl npr_pipeline::protocol::ImageFeatures for QuadrantColours {
    fn features(
        &self,
        name: &str,
        images: &[npr_render::Image],
    ) -> npr_pipeline::Result<npr_eval::Features> {
        let rows: Vec<Vec<f32>> = images.iter().map(quadrant_colours).collect();
        Ok(npr_eval::Features::from_rows(name, &rows)?)
    }
}

fn quadrant_colours(image: &npr_render::Image) -> Vec<f32> {
    let (w, h) = (image.width(), image.height());
    let mut sums = [0.0f32; 12];
    for y in 0..h {
        for x in 0..w {
            let q = 2 * (2 * y / h) + 2 * x / w;
            let p = image.pixel(x, y);
            for c in 0..3 {
                sums[3 * q + c] += f32::from(p[c]) / 255.0;
            }
        }
    }
    let per = (w * h / 4) as f32;
    sums.iter().map(|s| s / per).collect()
}

#[test]
fn image_protocol_scores_renders_of_transfers_between_identities() {
    use npr_data::animals::AnimalIdentity;
    use npr_diffusion::{SampleOptions, Sampler};
    use npr_eval::{FeatureStats, KidOptions, frechet_distance};
    use npr_pipeline::protocol::{GeneratedPoses, ImageFeatures, ImageProtocol, image_protocol};
    use npr_render::{EvalProtocol, Orientation};

    // "horse" → "elephant" has pose-wise references (the same poses), "wolf" does not.
    let identities: Vec<AnimalIdentity> = [("horse", 0.1), ("elephant", 0.14), ("wolf", 0.07)]
        .into_iter()
        .map(|(name, minor)| AnimalIdentity {
            poses: identity(name, minor, 0..8),
            source: "tori".into(),
        })
        .collect();
    let render = EvalProtocol {
        size: 32,
        supersample: 1,
        ..EvalProtocol::v1()
    };
    let protocol = ImageProtocol {
        render: render.clone(),
        sources: vec!["horse".into()],
        steps: 2,
        training: training(),
        poses_per_source: 2,
        classifier: npr_vision::classifier::TrainOptions {
            epochs: 1,
            batch_size: 16,
            ..npr_vision::classifier::TrainOptions::default()
        },
        classifier_width: 4,
        kid: KidOptions {
            subsets: 5,
            subset_size: 8,
            seed: 1,
        },
        refine: Some(RefineSettings {
            steps: 2,
            lr: None,
            weights: None,
            thick: None,
            seed: 0,
        }),
        generated: Some(GeneratedPoses {
            // g samples at rest (`training()`).
            train: tiny_diffusion(Standardization::suited(true)),
            sample: SampleOptions {
                sampler: Sampler::Ddim { steps: 4 },
                ..SampleOptions::default()
            },
        }),
    };
    let dir = tempfile::tempdir().unwrap();
    let mut heard = Heard::default();
    let report = image_protocol(&identities, &QuadrantColours, &protocol, dir.path(), |e| {
        heard.hear(e)
    })
    .unwrap();
    let views = render.views.len();
    assert_eq!(report.bounds.len(), 3);
    assert!(
        report
            .bounds
            .iter()
            .all(|b| b.variations == 8 && b.split_fid >= 0.0)
    );
    let cells: Vec<(&str, &str)> = report
        .cells
        .iter()
        .map(|c| (c.method.as_str(), c.target.as_str()))
        .collect();
    assert_eq!(
        cells,
        [
            ("no transfer", "elephant"),
            ("no transfer", "wolf"),
            ("vertex", "elephant"),
            ("vertex", "wolf"),
            ("jacobian", "elephant"),
            ("jacobian + α", "elephant"),
            ("jacobian", "wolf"),
            ("jacobian + α", "wolf"),
            // Generated poses go onto the source's own template too, first.
            ("generated", "horse"),
            ("generated", "elephant"),
            ("generated", "wolf"),
        ]
    );
    for c in &report.cells {
        assert_eq!(c.images, 2 * views, "{} {}", c.method, c.target);
        assert!((0.0..=1.0).contains(&c.accuracy));
        assert!(
            c.fid.is_finite() && c.fid >= 0.0,
            "{} {}",
            c.method,
            c.target
        );
        let pose_wise =
            c.target == "elephant" && !matches!(c.method.as_str(), "no transfer" | "generated");
        assert_eq!(c.pmd.map(|p| p.count), pose_wise.then_some(2));
    }
    // α starts as the identity and moves only a little in 2 steps: close to the plain
    // transfers, but fitted (not the same cell).
    let (plain, refined) = (&report.cells[4], &report.cells[5]);
    let (p, r) = (plain.pmd.unwrap().pmd, refined.pmd.unwrap().pmd);
    assert!(p != r && (p - r).abs() < 0.05 * p, "{p} {r}");
    // 6 training variations: the protocol says the diffusion model has too few.
    assert!(
        heard.notes.iter().any(|n| n
            .starts_with("horse: training the diffusion model on the latents of 6 poses")
            && n.contains("fewer than 32")),
        "{:?}",
        heard.notes
    );
    // One diffusion training of 3 steps and one α fit of 2 steps per target were counted.
    assert_eq!(heard.counts.iter().filter(|&&c| c == 3).count(), 1);
    assert_eq!(heard.counts.iter().filter(|&&c| c == 2).count(), 2);
    // The no-transfer FID onto the elephant, computed here: its template's renders, once per
    // transferred pose, against the renders of all its variations.
    let elephant = &identities[1].poses;
    let frame = render
        .frame(elephant.template(), Orientation::Y_UP)
        .unwrap();
    let template = render.render(elephant.template(), &frame).unwrap();
    let mut truth = Vec::new();
    for pose in elephant.poses() {
        truth.extend(render.render(pose, &frame).unwrap());
    }
    let twice: Vec<_> = template.iter().chain(&template).cloned().collect();
    let expected = frechet_distance(
        &FeatureStats::of(&QuadrantColours.features("t", &twice).unwrap()).unwrap(),
        &FeatureStats::of(&QuadrantColours.features("gt", &truth).unwrap()).unwrap(),
    )
    .unwrap();
    assert!((report.cells[0].fid - expected).abs() <= 1e-9 * expected.max(1.0));
    let sheets: Vec<&str> = report
        .transfer_sheets
        .iter()
        .map(|(n, _)| n.as_str())
        .collect();
    assert_eq!(
        sheets,
        [
            "horse-vertex",
            "horse-jacobian",
            "horse-jacobian-refined",
            "horse-generated"
        ]
    );
    // The generated sheet: a row per identity, the front view of each generated pose.
    let generated = &report.transfer_sheets[3].1;
    assert_eq!(generated.height(), 4 + 3 * (32 + 4));
    assert_eq!(generated.width(), 4 + 2 * (32 + 4));

    let table = report.table(&protocol);
    assert!(table.contains("| no transfer | 2 | "), "{table}");
    assert!(
        table.contains("| horse → elephant | jacobian | 8 | "),
        "{table}"
    );
    // Again: the classifier and the pose models are reused, the cells equal.
    let mut again = Heard::default();
    let second = image_protocol(&identities, &QuadrantColours, &protocol, dir.path(), |e| {
        again.hear(e)
    })
    .unwrap();
    assert!(
        again
            .notes
            .iter()
            .any(|n| n.starts_with("classifier: reusing"))
    );
    assert!(
        again
            .notes
            .iter()
            .any(|n| n == "horse: reusing its diffusion model")
    );
    // Nothing trained or fitted again.
    assert_eq!(again.steps, 0);
    assert!(again.counts.is_empty(), "{:?}", again.counts);
    assert_eq!(second.cells, report.cells);
    assert!(
        heard
            .notes
            .iter()
            .any(|n| n.starts_with("classifier epoch 0"))
    );
}
