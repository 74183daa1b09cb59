//! Fuzzing every public loader of npr and the `npr` command-line parser with mutated seed
//! files (see [`npr_tests::fuzz`] for the mutations).
//!
//! Each case writes its input under `target/fuzz/current/<target>/`, runs the target's loaders
//! on it under `catch_unwind` with a time limit, and is judged: accepted, or refused with an
//! error naming the file or folder, never a panic, never past [`CASE_LIMIT`], and never taking
//! the heap more than [`HEAP_BOUND`] above the harness's own (the global allocator is a
//! [`cap::Cap`] that refuses such an allocation, which aborts the process: the input that did
//! it is then the one left in `target/fuzz/current/`). A panicking or hanging input is copied
//! to `target/fuzz/found/`; once fixed it goes to `tests/fuzz-regressions/<target>/`, which
//! [`regression_inputs_are_refused_cleanly`] replays on every run.
//!
//! `fuzz_smoke` (CI) runs 3,000 cases; `fuzz_long` (`#[ignore]`d; `cargo test -p npr-tests
//! --release --test fuzz fuzz_long -- --ignored --nocapture`) runs 100,000, or
//! `NPR_FUZZ_CASES`, from seed `NPR_FUZZ_SEED`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use clap::Parser;
use npr_tests::fuzz::{Format, Mutator, Verdict, mutate_args, run_case};
use rand::Rng;

#[global_allocator]
static ALLOCATOR: cap::Cap<std::alloc::System> = cap::Cap::new(std::alloc::System, usize::MAX);

/// Live heap a case may add to the harness's own: 256 MiB, a hundred times the largest seed.
/// A loader that believes a header's counts (a pose cache claiming 10¹² vertices) goes past it.
const HEAP_BOUND: usize = 256 << 20;

/// Wall-clock limit of one case; the slowest target (resuming a training run) takes well under
/// a second.
const CASE_LIMIT: Duration = Duration::from_secs(30);

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn assets() -> PathBuf {
    workspace().join("assets")
}

fn fuzz_dir() -> PathBuf {
    workspace().join("target/fuzz")
}

/// Errors with their causes, as a user sees them.
fn chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        out.push_str(": ");
        out.push_str(&s.to_string());
        source = s.source();
    }
    out
}

fn err<E: std::error::Error>(e: E) -> String {
    chain(&e)
}

/// One mutable file of a seed (path relative to the seed's root) and its bytes.
#[derive(Clone)]
struct SeedFile {
    rel: PathBuf,
    bytes: Vec<u8>,
}

/// A seed: a single file (`root` is that file) or a folder whose files are all copied and one
/// of `mutable` changed.
#[derive(Clone)]
struct Seed {
    /// The folder copied for each case (`None` for a single-file seed).
    folder: Option<PathBuf>,
    mutable: Vec<SeedFile>,
}

impl Seed {
    fn file(path: &Path) -> Self {
        Self {
            folder: None,
            mutable: vec![SeedFile {
                rel: PathBuf::from(path.file_name().unwrap()),
                bytes: std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
            }],
        }
    }

    fn text(name: &str, text: &str) -> Self {
        Self {
            folder: None,
            mutable: vec![SeedFile {
                rel: PathBuf::from(name),
                bytes: text.as_bytes().to_vec(),
            }],
        }
    }

    /// `folder` with the files under it named in `mutable` (relative paths).
    fn folder(folder: &Path, mutable: &[&str]) -> Self {
        Self {
            folder: Some(folder.to_path_buf()),
            mutable: mutable
                .iter()
                .map(|rel| SeedFile {
                    rel: PathBuf::from(rel),
                    bytes: std::fs::read(folder.join(rel))
                        .unwrap_or_else(|e| panic!("{}: {e}", folder.join(rel).display())),
                })
                .collect(),
        }
    }
}

type Runner = fn(&Path) -> Result<(), String>;

/// A loader under test: its seeds, its share of the cases and what it runs on a case path
/// (the file, or the copied folder).
struct Target {
    name: &'static str,
    seeds: Vec<Seed>,
    weight: usize,
    run: Runner,
}

fn run_obj(path: &Path) -> Result<(), String> {
    let mesh = npr_data::open_template(path).map_err(err)?;
    npr_pipeline::PreparedMesh::new(&mesh).map_err(err)?;
    Ok(())
}

fn run_pose_set(path: &Path) -> Result<(), String> {
    let options = npr_data::PoseFileOptions {
        frames_per_clip: 3,
        ..Default::default()
    };
    npr_data::open_poses(path, &options).map_err(err)?;
    Ok(())
}

fn run_glb(path: &Path) -> Result<(), String> {
    npr_data::open_template(path).map_err(err)?;
    run_pose_set(path)
}

fn run_png(path: &Path) -> Result<(), String> {
    npr_render::read_png(path).map_err(err)?;
    Ok(())
}

fn run_lbs_text(path: &Path) -> Result<(), String> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("dmat") => npr_data::lbs::read_dmat(path).map(|_| ()),
        Some("tgf") => npr_data::lbs::read_tgf(path).map(|_| ()),
        _ => npr_data::lbs::read_tmat(path).map(|_| ()),
    }
    .map_err(err)
}

fn run_model(dir: &Path) -> Result<(), String> {
    npr_pipeline::PoseModel::load(&dir.join("model"), &candle_core::Device::Cpu).map_err(err)?;
    Ok(())
}

fn run_refinement(dir: &Path) -> Result<(), String> {
    let weights = dir.join("model/refined/test-10/refiner.safetensors");
    npr_refine::Refinement::load(&weights, &candle_core::Device::Cpu).map_err(err)?;
    Ok(())
}

fn run_diffusion(dir: &Path) -> Result<(), String> {
    npr_diffusion::LatentDiffusion::load(&dir.join("model/diffusion"), &candle_core::Device::Cpu)
        .map_err(err)?;
    Ok(())
}

fn run_checkpoint(dir: &Path) -> Result<(), String> {
    let out = dir.join("run");
    let args = train_args(&out);
    let cli = npr_cli::Cli::try_parse_from(&args).map_err(|e| e.to_string())?;
    npr_cli::run(&cli.command).map_err(|e| format!("{e:#}"))
}

fn run_embedded(dir: &Path) -> Result<(), String> {
    npr_data::embedded::load_from(&dir.join("body")).map_err(err)?;
    Ok(())
}

/// The command line that made the seed run (and resumes it in the checkpoint target).
fn train_args(out: &Path) -> Vec<String> {
    let poses = assets().join("body/test-00.poseset.gz");
    [
        "npr",
        "train",
        "--poses",
        poses.to_str().unwrap(),
        "--held-out",
        "2",
        "--steps",
        "2",
        "--eval-every",
        "1",
        "--checkpoint-every",
        "1",
        "--seed",
        "3",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]
    .map(str::to_owned)
    .to_vec()
}

/// A trained model folder with a refinement and a diffusion model, and its run's checkpoints,
/// made once per test process by the `npr` commands themselves (two steps each).
fn seed_run(test: &str) -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        // One folder per test: a runner may run the tests of this file side by side.
        let root = fuzz_dir().join(format!("seeds-{test}"));
        let _ = std::fs::remove_dir_all(&root);
        let out = root.join("run");
        let poses = assets().join("body/test-00.poseset.gz");
        let model = out.join("model");
        let commands = [
            train_args(&out),
            [
                "npr",
                "refine",
                "--model",
                model.to_str().unwrap(),
                "--target",
                assets().join("body/test-10.poseset.gz").to_str().unwrap(),
                "--poses",
                poses.to_str().unwrap(),
                "--steps",
                "2",
            ]
            .map(str::to_owned)
            .to_vec(),
            [
                "npr",
                "train-diffusion",
                "--model",
                model.to_str().unwrap(),
                "--poses",
                poses.to_str().unwrap(),
                "--steps",
                "2",
                "--batch",
                "4",
            ]
            .map(str::to_owned)
            .to_vec(),
        ];
        for args in commands {
            let cli = npr_cli::Cli::try_parse_from(&args).unwrap();
            npr_cli::run(&cli.command).unwrap_or_else(|e| panic!("{args:?}: {e:#}"));
        }
        root
    })
}

/// The command lines of the README and the seeds' own, for the parser target.
fn command_lines() -> Vec<Vec<String>> {
    let lines = [
        "npr train --poses assets/body/train.poseset.gz --steps 100 --out x",
        "npr train --variant vertex --config paper --sampling ood --batch 4 --lr 1e-3",
        "npr report assets/gltf/Fox.glb --keypoints 100",
        "npr render assets/gltf/Fox.glb --out fox.png --wireframe --clip 0 --frames 4",
        "npr transfer --model m --source assets/body/test-source.poseset.gz \
         --target assets/body/test-10.poseset.gz --render --glb",
        "npr refine --model m --target t.obj --poses p.poseset.gz --steps 10 --reg 5e-4",
        "npr train-diffusion --model m --steps 10 --batch 4 --lr 1e-3 --config small",
        "npr generate --model m --target assets/body/test-10.poseset.gz --sampler ddim \
         --steps 50 --glb --count 8 --seed 2",
    ];
    lines
        .iter()
        .map(|l| l.split_whitespace().map(str::to_owned).collect())
        .collect()
}

fn targets(test: &str) -> Vec<Target> {
    let golden = assets().join("golden");
    let run = seed_run(test);
    let ckpt = std::fs::read_to_string(run.join("run/checkpoints/latest")).unwrap();
    let ckpt = format!("run/checkpoints/{}", ckpt.trim());
    let body_copy = run.join("embedded");
    if !body_copy.is_dir() {
        copy_dir(&assets().join("body"), &body_copy.join("body"));
    }
    let gz = |n: &str| Seed::file(&assets().join("body").join(n));
    let plain_cache = {
        let path = run.join("test-00.poseset");
        npr_data::PoseSet::read_cache_gz(assets().join("body/test-00.poseset.gz"))
            .unwrap()
            .write_cache(&path)
            .unwrap();
        Seed::file(&path)
    };
    vec![
        Target {
            name: "obj",
            seeds: ["tetrahedron.obj", "torus.obj", "fox.obj"]
                .iter()
                .map(|n| Seed::file(&golden.join(n)))
                .collect(),
            weight: 10,
            run: run_obj,
        },
        Target {
            name: "glb",
            seeds: ["RiggedSimple.glb", "RiggedFigure.glb", "Fox.glb"]
                .iter()
                .map(|n| Seed::file(&assets().join("gltf").join(n)))
                .collect(),
            weight: 10,
            run: run_glb,
        },
        Target {
            name: "pose-cache",
            seeds: vec![
                plain_cache,
                gz("test-00.poseset.gz"),
                gz("ood-00.poseset.gz"),
            ],
            weight: 10,
            run: run_pose_set,
        },
        Target {
            name: "png",
            seeds: vec![Seed::file(&workspace().join("docs/images/fox-walk.png"))],
            weight: 3,
            run: run_png,
        },
        Target {
            name: "lbs-text",
            seeds: vec![
                Seed::text("w.dmat", "2 3\n0.5\n1\n0\n0.5\n0\n1\n"),
                Seed::text("j.tgf", "1 0 0 0\n2 0 1 0\n3 0 2 0\n#\n1 2\n2 3\n#\n"),
                Seed::text(
                    "t.tmat",
                    "1 0 0\n0 1 0\n0 0 1\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n0 1 0\n",
                ),
            ],
            weight: 5,
            run: run_lbs_text,
        },
        Target {
            name: "model",
            seeds: vec![Seed::folder(
                run,
                &[
                    "run/model/model.json",
                    "run/model/nets.json",
                    "run/model/nets.safetensors",
                    "run/model/source.obj",
                ],
            )],
            weight: 6,
            run: |dir| run_model(&dir.join("run")),
        },
        Target {
            name: "refinement",
            seeds: vec![Seed::folder(
                run,
                &[
                    "run/model/refined/test-10/refiner.json",
                    "run/model/refined/test-10/refiner.safetensors",
                ],
            )],
            weight: 4,
            run: |dir| run_refinement(&dir.join("run")),
        },
        Target {
            name: "diffusion",
            seeds: vec![Seed::folder(
                run,
                &[
                    "run/model/diffusion/config.json",
                    "run/model/diffusion/weights.safetensors",
                    "run/model/diffusion/stats.safetensors",
                ],
            )],
            weight: 4,
            run: |dir| run_diffusion(&dir.join("run")),
        },
        Target {
            name: "checkpoint",
            seeds: vec![Seed::folder(
                run,
                &[
                    &format!("{ckpt}/state.json"),
                    &format!("{ckpt}/nets.safetensors"),
                    &format!("{ckpt}/adam.safetensors"),
                    "run/checkpoints/latest",
                    "run/train-log.jsonl",
                ],
            )],
            weight: 1,
            run: run_checkpoint,
        },
        Target {
            name: "embedded-body",
            seeds: vec![Seed::folder(
                &body_copy,
                &["body/identities.json", "body/test-00.poseset.gz"],
            )],
            weight: 1,
            run: run_embedded,
        },
    ]
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let dest = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &dest);
        } else {
            std::fs::copy(entry.path(), &dest).unwrap();
        }
    }
}

/// Writes a case: the seed (its folder copied, or nothing) with `file` replaced by `bytes`;
/// returns what the runner takes (the single file, or the case folder).
fn materialize(case_dir: &Path, seed: &Seed, file: &SeedFile, bytes: &[u8]) -> PathBuf {
    let _ = std::fs::remove_dir_all(case_dir);
    std::fs::create_dir_all(case_dir).unwrap();
    match &seed.folder {
        Some(folder) => {
            copy_dir(folder, case_dir);
            std::fs::write(case_dir.join(&file.rel), bytes).unwrap();
            case_dir.to_path_buf()
        }
        None => {
            let path = case_dir.join(&file.rel);
            std::fs::write(&path, bytes).unwrap();
            path
        }
    }
}

/// What a run of cases found, per target.
#[derive(Default, Debug)]
struct Tally {
    accepted: usize,
    refused: usize,
    unnamed: Vec<String>,
    failures: Vec<String>,
    seconds: f64,
}

/// Whether an error names the input: the mutated file, its folder or the case folder.
fn names_input(message: &str, case: &Path, file: &SeedFile) -> bool {
    let name = file.rel.file_name().unwrap().to_string_lossy();
    message.contains(name.as_ref())
        || message.contains(case.to_string_lossy().as_ref())
        || file
            .rel
            .parent()
            .and_then(|p| p.file_name())
            .is_some_and(|p| message.contains(p.to_string_lossy().as_ref()))
}

fn fuzz(test: &str, cases: usize, seed: u64) -> BTreeMap<&'static str, Tally> {
    let targets = targets(test);
    let current = fuzz_dir().join(format!("current-{test}"));
    let found = fuzz_dir().join("found");
    ALLOCATOR
        .set_limit(ALLOCATOR.allocated() + HEAP_BOUND)
        .unwrap();
    let total_weight: usize = targets.iter().map(|t| t.weight).sum();
    let mut tallies = BTreeMap::new();
    for (t, target) in targets.iter().enumerate() {
        let n = (cases * target.weight).div_ceil(total_weight);
        let mut m = Mutator::new(seed ^ ((t as u64) << 40));
        let mut tally = Tally::default();
        let start = Instant::now();
        let case_dir = current.join(target.name);
        for i in 0..n {
            let s = m.rng().random_range(0..target.seeds.len());
            let seed_def = &target.seeds[s];
            let file = &seed_def.mutable[m.rng().random_range(0..seed_def.mutable.len())];
            let donor_seed = &target.seeds[m.rng().random_range(0..target.seeds.len())];
            let donor = &donor_seed.mutable[m.rng().random_range(0..donor_seed.mutable.len())];
            let format = Format::of(&file.rel.to_string_lossy());
            let bytes = m.mutate(&format, &file.bytes, &donor.bytes);
            let input = materialize(&case_dir, seed_def, file, &bytes);
            let run = target.run;
            let case_path = input.clone();
            match run_case(CASE_LIMIT, move || run(&case_path)) {
                Verdict::Accepted => tally.accepted += 1,
                Verdict::Refused(message) => {
                    tally.refused += 1;
                    if !names_input(&message, &input, file) && tally.unnamed.len() < 5 {
                        tally.unnamed.push(message);
                    }
                }
                verdict => {
                    let keep = found.join(format!("{}-{seed}-{i}", target.name));
                    let _ = std::fs::create_dir_all(&keep);
                    let _ = std::fs::write(keep.join(file.rel.file_name().unwrap()), &bytes);
                    let _ =
                        std::fs::write(keep.join("path"), file.rel.to_string_lossy().as_bytes());
                    tally.failures.push(format!(
                        "case {i} ({}): {verdict:?}; kept in {}",
                        file.rel.display(),
                        keep.display()
                    ));
                    if matches!(verdict, Verdict::Hung) {
                        break;
                    }
                }
            }
        }
        tally.seconds = start.elapsed().as_secs_f64();
        eprintln!(
            "{:<14} {:>7} cases: {:>7} accepted, {:>7} refused, {} failures, {:.1} s",
            target.name,
            tally.accepted + tally.refused + tally.failures.len(),
            tally.accepted,
            tally.refused,
            tally.failures.len(),
            tally.seconds
        );
        tallies.insert(target.name, tally);
    }
    let _ = std::fs::remove_dir_all(&current);
    tallies
}

fn command_line_cases(cases: usize, seed: u64) -> (usize, usize, Vec<String>) {
    let lines = command_lines();
    let mut m = Mutator::new(seed);
    let (mut ok, mut refused, mut failures) = (0, 0, Vec::new());
    for i in 0..cases {
        let base = &lines[m.rng().random_range(0..lines.len())];
        let donor = &lines[m.rng().random_range(0..lines.len())];
        let args = mutate_args(m.rng(), base, donor);
        let shown = args.clone();
        match run_case(CASE_LIMIT, move || {
            npr_cli::Cli::try_parse_from(&args)
                .map(|_| ())
                .map_err(|e| e.to_string())
        }) {
            Verdict::Accepted => ok += 1,
            Verdict::Refused(_) => refused += 1,
            verdict => failures.push(format!("case {i} {shown:?}: {verdict:?}")),
        }
    }
    eprintln!(
        "{:<14} {:>7} cases: {ok:>7} accepted, {refused:>7} refused, {} failures",
        "command-line",
        cases,
        failures.len()
    );
    (ok, refused, failures)
}

fn check(tallies: &BTreeMap<&'static str, Tally>, args: &(usize, usize, Vec<String>)) {
    let mut problems = Vec::new();
    for (name, t) in tallies {
        for f in &t.failures {
            problems.push(format!("{name}: {f}"));
        }
        for u in &t.unnamed {
            problems.push(format!("{name}: an error that names no file: {u}"));
        }
    }
    problems.extend(args.2.iter().map(|f| format!("command-line: {f}")));
    let total: usize = tallies
        .values()
        .map(|t| t.accepted + t.refused + t.failures.len())
        .sum::<usize>()
        + args.0
        + args.1;
    eprintln!("{total} cases in all");
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The tests of this file one at a time when they share a process (`cargo test`): the heap
/// bound is the process's, and they share the seed folder.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn fuzz_smoke() {
    let _serial = serial();
    let seed = env_or("NPR_FUZZ_SEED", 20261217);
    let tallies = fuzz("smoke", 2_500, seed);
    let args = command_line_cases(500, seed);
    check(&tallies, &args);
}

#[test]
#[ignore = "100,000 cases, tens of minutes: run by name (release)"]
fn fuzz_long() {
    let _serial = serial();
    let cases = env_or("NPR_FUZZ_CASES", 100_000) as usize;
    let seed = env_or("NPR_FUZZ_SEED", 1);
    let tallies = fuzz("long", cases * 9 / 10, seed);
    let args = command_line_cases(cases / 10, seed);
    check(&tallies, &args);
}

/// Inputs that once panicked, hung or allocated past the bound, each kept as
/// `tests/fuzz-regressions/<target>/<case>/` (the mutated file, and `path`, its place in the
/// seed): all must now be refused with an error (none was a valid input).
#[test]
fn regression_inputs_are_refused_cleanly() {
    let _serial = serial();
    let root = workspace().join("tests/fuzz-regressions");
    let Ok(dirs) = std::fs::read_dir(&root) else {
        return;
    };
    let targets = targets("regressions");
    let current = fuzz_dir().join("current-regressions");
    let mut replayed = 0;
    for dir in dirs {
        let dir = dir.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        let name = dir.file_name().unwrap().to_string_lossy().into_owned();
        let target = targets
            .iter()
            .find(|t| t.name == name)
            .unwrap_or_else(|| panic!("{}: no fuzz target named {name}", dir.display()));
        for case in std::fs::read_dir(&dir).unwrap() {
            let case = case.unwrap().path();
            let rel = PathBuf::from(std::fs::read_to_string(case.join("path")).unwrap().trim());
            let bytes = std::fs::read(case.join(rel.file_name().unwrap())).unwrap();
            let seed = target
                .seeds
                .iter()
                .find(|s| s.mutable.iter().any(|f| f.rel == rel))
                .unwrap_or_else(|| {
                    panic!(
                        "{}: no seed of {name} has {}",
                        case.display(),
                        rel.display()
                    )
                });
            let file = seed.mutable.iter().find(|f| f.rel == rel).unwrap();
            let input = materialize(&current.join(&name), seed, file, &bytes);
            let run = target.run;
            let verdict = run_case(CASE_LIMIT, move || run(&input));
            assert!(
                matches!(verdict, Verdict::Refused(_)),
                "{}: {verdict:?}",
                case.display()
            );
            replayed += 1;
        }
    }
    let _ = std::fs::remove_dir_all(&current);
    eprintln!("{replayed} regression inputs refused");
}
