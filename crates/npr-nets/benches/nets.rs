//! Forward and forward+backward of the pose extractor g and the pose applier h, for the small
//! and the default configuration, on generated tori of 2k and 14k faces (face tokens, Jacobian
//! output). Run with `cargo bench -p npr-nets` on a quiet machine; `scripts/bench/nets.sh` runs
//! it against the same architecture in PyTorch (`scripts/bench/nets_torch.py`).
//!
//! Group `g_fox_blocks`: g alone on the face tokens of the bundled Fox frame (576 faces) for the
//! small configuration with each of the authors' block options alone, all three, and
//! `NetsConfig::small_authors` (`cargo bench -p npr-nets --bench nets -- g_fox_blocks`).
//!
//! Group `applier_large`: h of the small configuration on a torus of 84,872 faces, the size of
//! the Sumner elephant (`cargo bench -p npr-nets --bench nets -- applier_large`).
//!
//! Group `parameter_average`: one update of the moving average of the default configuration's
//! parameters ([`ParameterAverage`]).
//!
//! Prints each configuration's parameter count; with `NPR_NETS_PEER_DIR` set it also writes the
//! weights and reference outputs that the PyTorch script checks itself against
//! ([`dump_for_peer`]). With `NPR_NETS_CPU_TIME` set, criterion measures the CPU time of the
//! whole process ([`ProcessCpuTime`]) instead of wall time, for runs on a shared machine.

use std::hint::black_box;
use std::time::Duration;

use candle_core::{Device, Tensor};
use criterion::Criterion;
use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use npr_geom::ops::{FaceGradients, face_centroids};
use npr_geom::primitives::torus;
use npr_geom::{DVec3, UnitCubeTransform};
use npr_nets::{
    ExtractorPlan, FinalBlockKind, NetsConfig, ParameterAverage, PoseExtractor, PoseLatent,
    PoseNets, Tokens, TransitionKind,
};

/// The allocator of the binaries that run the networks (npr, xtask), so the bench measures what
/// users get: with glibc's, every freed block of a large op is unmapped and faulted in again.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[path = "../tests/common/mod.rs"]
mod common;

struct Case {
    tokens: Tokens,
    queries: Vec<DVec3>,
}

/// A unit-cube torus with `2·n²` faces; its own tokens (the Jacobians are the tangent
/// projectors, which costs the same as any pose).
fn case(n: usize) -> Case {
    let mesh = torus(n, n, 1.0, 0.35, 0.1, 1).expect("valid torus");
    let mesh = UnitCubeTransform::of_mesh(&mesh)
        .and_then(|t| t.apply_mesh(&mesh))
        .expect("normalizes");
    let grads = FaceGradients::new(&mesh).expect("gradients");
    Case {
        tokens: Tokens::faces(&grads, &mesh).expect("tokens"),
        queries: face_centroids(&mesh),
    }
}

/// Prints the parameter count of `nets`. With `NPR_NETS_PEER_DIR` set, also writes for the
/// PyTorch peer: the checkpoint `<dir>/<config_name>.safetensors` (+ `.json`), and
/// `<dir>/<config_name>-2k.safetensors` with g's latent on the 2k case, h's output, and the
/// gradients of `extractor.embed.weight` and `applier.out.weight` under the benchmarked losses,
/// so the peer can check that it computes the same function.
fn dump_for_peer(config_name: &str, nets: &PoseNets, case: &Case) {
    print_parameters(config_name, nets);
    let Some(dir) = std::env::var_os("NPR_NETS_PEER_DIR") else {
        return;
    };
    let dir = std::path::Path::new(&dir);
    std::fs::create_dir_all(dir).expect("peer folder");
    nets.save(&dir.join(format!("{config_name}.safetensors")))
        .expect("checkpoint");
    let var = |name: &str| {
        nets.varmap().data().lock().expect("parameter map")[name]
            .as_tensor()
            .clone()
    };
    let (g, h) = (nets.extractor(), nets.applier());
    let plan = g.plan(&case.tokens, 0).expect("plan");
    let z = g.forward(&case.tokens, &plan).unwrap();
    let loss = (squared_sum(z.features()) + squared_sum(z.global())).unwrap();
    let g_grads = loss.backward().unwrap();
    let z = PoseLatent::new(
        z.keypoints().detach(),
        z.features().detach(),
        z.global().detach(),
        nets.config().extractor.latent_dim,
    )
    .unwrap();
    let j = h.forward(&z, &case.queries).unwrap();
    let h_grads = squared_sum(&j).backward().unwrap();
    let grad = |store: &candle_core::backprop::GradStore, name: &str| {
        store.get(&var(name)).expect("gradient").clone()
    };
    let out = std::collections::HashMap::from([
        ("keypoints", z.keypoints().clone()),
        ("features", z.features().clone()),
        ("global", z.global().clone()),
        ("jacobians", j.detach()),
        (
            "grad.extractor.embed.weight",
            grad(&g_grads, "extractor.embed.weight"),
        ),
        (
            "grad.applier.out.weight",
            grad(&h_grads, "applier.out.weight"),
        ),
    ]);
    candle_core::safetensors::save(&out, dir.join(format!("{config_name}-2k.safetensors")))
        .expect("outputs");
}

/// Prints how many parameter tensors and parameters `nets` has.
fn print_parameters(config_name: &str, nets: &PoseNets) {
    let count: usize = nets
        .varmap()
        .all_vars()
        .iter()
        .map(|v| v.elem_count())
        .sum();
    let tensors = nets.varmap().all_vars().len();
    println!("npr-nets {config_name}: {tensors} tensors, {count} parameters");
}

fn squared_sum(t: &Tensor) -> Tensor {
    t.sqr().unwrap().sum_all().unwrap()
}

/// CPU time of all of the process's threads (the sum of `/proc/self/task/*/schedstat`'s time on
/// CPU, in ns): unlike wall time it does not count the time other processes hold the cores.
/// Reported in criterion's duration units.
struct ProcessCpuTime;

fn process_cpu_ns() -> u64 {
    std::fs::read_dir("/proc/self/task")
        .expect("/proc/self/task")
        .filter_map(|task| {
            let stat = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
            stat.split_whitespace().next()?.parse::<u64>().ok()
        })
        .sum()
}

static WALL: WallTime = WallTime;

impl Measurement for ProcessCpuTime {
    type Intermediate = u64;
    type Value = u64;

    fn start(&self) -> u64 {
        process_cpu_ns()
    }

    fn end(&self, start: u64) -> u64 {
        process_cpu_ns().saturating_sub(start)
    }

    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }

    fn zero(&self) -> u64 {
        0
    }

    fn to_f64(&self, ns: &u64) -> f64 {
        *ns as f64
    }

    fn formatter(&self) -> &dyn ValueFormatter {
        WALL.formatter()
    }
}

fn nets<M: Measurement>(c: &mut Criterion<M>) {
    let cases = [("2k", case(32)), ("14k", case(84))];
    for (config_name, config) in [
        ("small", NetsConfig::small()),
        ("default", NetsConfig::default()),
    ] {
        let nets = PoseNets::new(config, 0, &Device::Cpu).expect("builds");
        dump_for_peer(config_name, &nets, &cases[0].1);
        let (g, h) = (nets.extractor(), nets.applier());
        let mut group = c.benchmark_group(format!("nets_{config_name}"));
        group
            .sample_size(10)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(5));
        for (faces, case) in &cases {
            let plan = g.plan(&case.tokens, 0).expect("plan");
            group.bench_function(format!("g_forward_{faces}"), |b| {
                b.iter(|| g.forward(black_box(&case.tokens), &plan).unwrap())
            });
            group.bench_function(format!("g_forward_backward_{faces}"), |b| {
                b.iter(|| {
                    let z = g.forward(&case.tokens, &plan).unwrap();
                    let loss = (squared_sum(z.features()) + squared_sum(z.global())).unwrap();
                    loss.backward().unwrap()
                })
            });
            let latents = alternating_latents(g, &case.tokens, &plan);
            let mut calls = 0usize;
            group.bench_function(format!("h_forward_{faces}"), |b| {
                b.iter(|| {
                    calls += 1;
                    h.forward(black_box(&latents[calls % 2]), &case.queries)
                        .unwrap()
                })
            });
            group.bench_function(format!("h_forward_backward_{faces}"), |b| {
                b.iter(|| {
                    calls += 1;
                    squared_sum(&h.forward(&latents[calls % 2], &case.queries).unwrap())
                        .backward()
                        .unwrap()
                })
            });
        }
        group.finish();
    }
}

/// Two detached latents of one pose whose keypoints differ by 1e-6, so that h, called on them
/// in turn, redoes its keypoint kNN every call (its one-entry memo never hits), as PyTorch's
/// side of the comparison does.
fn alternating_latents(
    g: &PoseExtractor,
    tokens: &Tokens,
    plan: &ExtractorPlan,
) -> [PoseLatent; 2] {
    let z = g.forward(tokens, plan).unwrap();
    let latent = |shift: f64| {
        PoseLatent::new(
            (z.keypoints().detach() + shift).unwrap(),
            z.features().detach(),
            z.global().detach(),
            z.features().dim(1).unwrap(),
        )
        .unwrap()
    };
    [latent(0.0), latent(1e-6)]
}

/// h of the small configuration on a torus of 84,872 faces (the Sumner elephant has 84,638),
/// forward with the autograd graph (`forward`) and without (`infer`): issue 14's "one pose onto
/// the elephant" without the Poisson solve. Peak memory: run one routine alone under
/// `/usr/bin/time -v`.
fn applier_large<M: Measurement>(c: &mut Criterion<M>) {
    let case = case(206);
    let config = NetsConfig::small();
    let nets = PoseNets::new(config, 0, &Device::Cpu).expect("builds");
    let plan = nets.extractor().plan(&case.tokens, 0).expect("plan");
    let latents = alternating_latents(nets.extractor(), &case.tokens, &plan);
    let mut group = c.benchmark_group("applier_large");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    let mut calls = 0usize;
    group.bench_function("h_forward_85k", |b| {
        b.iter(|| {
            calls += 1;
            nets.applier()
                .forward(black_box(&latents[calls % 2]), &case.queries)
                .unwrap()
        })
    });
    group.bench_function("h_infer_85k", |b| {
        b.iter(|| {
            calls += 1;
            nets.applier()
                .infer(black_box(&latents[calls % 2]), &case.queries)
                .unwrap()
        })
    });
    group.finish();
}

/// g on the Fox frame's face tokens, small configuration, with the authors' block options.
fn fox_blocks<M: Measurement>(c: &mut Criterion<M>) {
    let (template, pose) = common::fox_frame();
    let grads = FaceGradients::new(&template).expect("gradients");
    let tokens = Tokens::faces(&grads, &pose).expect("tokens");
    let small = NetsConfig::small();
    let mut attention = small;
    attention.extractor.transition = TransitionKind::Attention;
    let mut vector = small;
    vector.extractor.final_blocks = FinalBlockKind::Vector;
    let mut after = small;
    after.extractor.mlp_after_blocks = true;
    let mut group = c.benchmark_group("g_fox_blocks");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    for (name, config) in [
        ("small", small),
        ("attention_transitions", attention),
        ("vector_final_blocks", vector),
        ("mlp_after_blocks", after),
        ("all_three", small.with_authors_blocks()),
        ("small_authors", NetsConfig::small_authors()),
    ] {
        let nets = PoseNets::new(config, 0, &Device::Cpu).expect("builds");
        print_parameters(&format!("fox {name}"), &nets);
        let g = nets.extractor();
        let plan = g.plan(&tokens, 0).expect("plan");
        group.bench_function(format!("forward/{name}"), |b| {
            b.iter(|| g.forward(black_box(&tokens), &plan).unwrap())
        });
        group.bench_function(format!("forward_backward/{name}"), |b| {
            b.iter(|| {
                let z = g.forward(&tokens, &plan).unwrap();
                let loss = (squared_sum(z.features()) + squared_sum(z.global())).unwrap();
                loss.backward().unwrap()
            })
        });
    }
    group.finish();
}

/// One update of the moving average of every parameter of the CPU default configuration, the
/// per-step cost `TrainOptions::average_decay` adds to training (`cargo bench -p npr-nets --bench
/// nets -- parameter_average`).
fn parameter_average<M: Measurement>(c: &mut Criterion<M>) {
    let nets = PoseNets::new(NetsConfig::small_rest(), 0, &Device::Cpu).expect("builds");
    print_parameters("small_rest", &nets);
    let mut average = ParameterAverage::new(nets.varmap(), 0.999).expect("valid decay");
    let mut group = c.benchmark_group("parameter_average");
    group.bench_function("update/small_rest", |b| {
        b.iter(|| average.update().unwrap())
    });
    group.finish();
}

fn run<M: Measurement>(mut c: Criterion<M>) {
    nets(&mut c);
    applier_large(&mut c);
    fox_blocks(&mut c);
    parameter_average(&mut c);
    c.final_summary();
}

fn main() {
    if std::env::var_os("NPR_NETS_CPU_TIME").is_some() {
        run(Criterion::default()
            .with_measurement(ProcessCpuTime)
            .configure_from_args());
    } else {
        run(Criterion::default().configure_from_args());
    }
}
