//! α on a tiny synthetic problem (`common`): identity at initialization, frozen g and h,
//! gradients, exact resume, decreasing loss, and refusal of another target.

mod common;

use candle_core::Device;
use npr_refine::{
    Checkpoints, FitOptions, Fitter, FrozenNets, GradientPath, LossWeights, RefineError,
    RefineTarget, Refinement, fit,
};

use common::{bits, max_abs, options, parameter_bits, problem, problem_sampled};
use npr_nets::SamplingFrame;

/// The Jacobian and vertex variants sampling posed, and the Jacobian variant sampling at rest.
const VARIANTS: [(bool, SamplingFrame); 3] = [
    (true, SamplingFrame::Posed),
    (false, SamplingFrame::Posed),
    (true, SamplingFrame::Rest),
];

/// At step 0 the refined decode equals the unrefined one bit for bit, for both variants, and
/// freezing g and h does not change a bit of h's output.
#[test]
fn alpha_is_the_identity_at_initialization() {
    for (jacobian, sampling) in VARIANTS {
        let p = problem_sampled(jacobian, 2, sampling);
        let frozen = FrozenNets::new(&p.nets).unwrap();
        let alpha = Refinement::new(options(&p, 1).refiner, 11, &Device::Cpu).unwrap();
        for latent in &p.latents {
            let refined = alpha.refiner().refine(latent, frozen.extractor()).unwrap();
            assert_eq!(bits(refined.keypoints()), bits(latent.keypoints()));
            assert_eq!(bits(refined.features()), bits(latent.features()));
            assert_eq!(bits(refined.global()), bits(latent.global()));
            assert_eq!(bits(refined.anchors()), bits(latent.anchors()));
            assert_eq!(
                refined.separate_anchors().is_some(),
                sampling == SamplingFrame::Rest
            );
            let plain = frozen.decode(latent, &p.target).unwrap();
            assert_eq!(
                bits(&frozen.decode(&refined, &p.target).unwrap()),
                bits(&plain)
            );
            let trained = p
                .nets
                .applier()
                .forward(latent, p.target.queries())
                .unwrap();
            let frozen_out = frozen
                .applier()
                .forward(latent, p.target.queries())
                .unwrap();
            assert_eq!(bits(&frozen_out), bits(&trained));
        }
    }
}

/// The decode is not the template (h depends on the latent), so the identity test above is
/// not trivially true, and the loss starts above zero.
#[test]
fn the_problem_is_not_trivial() {
    let p = problem(true, 2);
    let fitter = Fitter::new(&p.nets, &p.latents, &p.target, options(&p, 1), None).unwrap();
    let terms = fitter.loss_terms(&[0, 1]).unwrap().values().unwrap();
    assert!(terms.lap > 0.0 && terms.edge > 0.0, "{terms:?}");
    assert_eq!(terms.reg, 0.0, "α starts as the identity");
}

/// Fitting changes α and leaves every parameter of g and h unchanged bit for bit.
#[test]
fn fitting_leaves_g_and_h_unchanged() {
    let p = problem(true, 3);
    let before = parameter_bits(p.nets.varmap());
    let o = options(&p, 4);
    let fitted = fit(&p.nets, &p.latents, &p.target, o, None, |_| {}).unwrap();
    assert_eq!(parameter_bits(p.nets.varmap()), before);
    let initial = Refinement::new(o.refiner, o.seed, &Device::Cpu).unwrap();
    assert_ne!(
        parameter_bits(fitted.refinement.varmap()),
        parameter_bits(initial.varmap()),
        "four Adam steps move α"
    );
    assert_eq!(fitted.log.len(), 4);
}

/// The loss's gradient store holds a gradient for every parameter of α (non-zero for the
/// zero-initialized output layer at step 0, and for the layers before it after one step) and
/// none for any parameter of g or h, along both gradient paths.
#[test]
fn gradients_reach_alpha_only() {
    let p = problem(true, 2);
    // Some entry is neither +0 nor −0.
    let nonzero = |g: &candle_core::Tensor| bits(g).iter().any(|&b| b << 1 != 0);
    for path in [GradientPath::WholeGraph, GradientPath::Blocked] {
        let mut fitter = Fitter::new(&p.nets, &p.latents, &p.target, options(&p, 2), None).unwrap();
        for step in 0..2 {
            let (_, grads) = fitter.gradients_along(&[0, 1], path).unwrap();
            for var in p.nets.varmap().all_vars() {
                assert!(
                    grads.get(var.as_tensor()).is_none(),
                    "{path:?}: g or h got a gradient"
                );
            }
            let vars = fitter.refinement().varmap().data().lock().unwrap().clone();
            for (name, var) in &vars {
                let g = grads
                    .get(var.as_tensor())
                    .unwrap_or_else(|| panic!("{path:?}: no gradient for {name}"));
                if name.starts_with("out.") || (step == 1 && name == "embed.weight") {
                    assert!(
                        nonzero(g),
                        "{path:?}: zero gradient for {name} at step {step}"
                    );
                }
            }
            fitter.train_step().unwrap();
        }
    }
}

/// Both gradient paths (latent by latent; h's part kept whole or carried back block by block)
/// give the values of `loss_terms` exactly and the gradient of its whole graph to rounding,
/// for both variants and both sampling frames, at initialization and after α has moved.
#[test]
fn gradient_paths_match_the_whole_graph() {
    for (jacobian, sampling) in VARIANTS {
        let p = problem_sampled(jacobian, 3, sampling);
        let mut fitter = Fitter::new(&p.nets, &p.latents, &p.target, options(&p, 3), None).unwrap();
        for step in 0..3 {
            let whole = fitter.loss_terms(&[0, 2]).unwrap();
            let want = whole.total.backward().unwrap();
            for path in [GradientPath::WholeGraph, GradientPath::Blocked] {
                let (values, got) = fitter.gradients_along(&[0, 2], path).unwrap();
                assert_eq!(values, whole.values().unwrap(), "{path:?} step {step}");
                let vars = fitter.refinement().varmap().data().lock().unwrap().clone();
                for (name, var) in &vars {
                    let (w, g) = (
                        want.get(var.as_tensor()).unwrap(),
                        got.get(var.as_tensor()).unwrap(),
                    );
                    let scale = max_abs(w).max(1e-12);
                    let diff = max_abs(&(w - g).unwrap());
                    assert!(
                        diff <= 1e-4 * scale,
                        "{path:?} jacobian {jacobian} {sampling:?} step {step} {name}: \
                         {diff} against {scale}"
                    );
                }
            }
            fitter.train_step().unwrap();
        }
    }
}

/// A fit interrupted after 3 steps (last checkpoint at step 2) and resumed ends with the same
/// α and the same log, bit for bit, as an uninterrupted one.
#[test]
fn an_interrupted_fit_resumes_exactly() {
    let p = problem(true, 3);
    // With the thickness term on, so its slot of the log goes through the checkpoint too.
    let o = FitOptions {
        batch: 2,
        loss: LossWeights {
            thick: 1.0,
            ..LossWeights::default()
        },
        ..options(&p, 6)
    };
    let dir = tempfile::tempdir().unwrap();
    let checkpoints = |name: &str, fresh| Checkpoints {
        dir: dir.path().join(name),
        every: 2,
        fresh,
    };
    let straight = fit(
        &p.nets,
        &p.latents,
        &p.target,
        o,
        Some(checkpoints("a", false)),
        |_| {},
    )
    .unwrap();
    let mut killed = Fitter::new(
        &p.nets,
        &p.latents,
        &p.target,
        o,
        Some(checkpoints("b", false)),
    )
    .unwrap();
    killed.run_until(3, |_| {}).unwrap();
    drop(killed);
    let mut steps = Vec::new();
    let resumed = fit(
        &p.nets,
        &p.latents,
        &p.target,
        o,
        Some(checkpoints("b", false)),
        |s| steps.push(s.step),
    )
    .unwrap();
    assert_eq!(resumed.resumed_from, 2);
    assert_eq!(steps, [3, 4, 5, 6]);
    assert_eq!(
        parameter_bits(resumed.refinement.varmap()),
        parameter_bits(straight.refinement.varmap())
    );
    assert_eq!(resumed.log, straight.log);
    // Other options are refused; `fresh` starts over.
    let other = FitOptions { lr: 2e-4, ..o };
    match Fitter::new(
        &p.nets,
        &p.latents,
        &p.target,
        other,
        Some(checkpoints("b", false)),
    ) {
        Err(RefineError::ResumeMismatch { field, .. }) => assert_eq!(field, "options"),
        r => panic!("expected a resume mismatch, got {r:?}"),
    }
    let fresh = Fitter::new(
        &p.nets,
        &p.latents,
        &p.target,
        other,
        Some(checkpoints("b", true)),
    )
    .unwrap();
    assert_eq!(fresh.step(), 0);
}

/// On the tiny problem the geometric terms fall by more than a third in 30 steps, for both
/// variants, with the regularizer off. (With the paper's λ_reg = 5e-2 the regularizer holds α
/// near the identity on this problem, whose random h responds weakly to its latent; the
/// balance on trained networks is a measurement of issue 11, not a property of the code.)
#[test]
fn the_loss_decreases() {
    for jacobian in [true, false] {
        let p = problem(jacobian, 4);
        let o = FitOptions {
            lr: 3e-3,
            batch: 4,
            loss: LossWeights {
                reg: 0.0,
                ..LossWeights::default()
            },
            ..options(&p, 30)
        };
        let fitted = fit(&p.nets, &p.latents, &p.target, o, None, |_| {}).unwrap();
        let geometric = |i: usize| {
            let t = fitted.log[i].terms;
            t.lap + t.edge
        };
        let (first, last) = (geometric(0), geometric(29));
        assert!(
            last < 0.66 * first,
            "jacobian {jacobian}: geometric loss {first:.4e} -> {last:.4e}"
        );
        assert!(fitted.log[29].terms.reg > 0.0, "α moved the latents");
    }
}

/// A stored α reloads bit for bit, applies to its own target and is refused for another one.
#[test]
fn a_stored_alpha_is_refused_for_another_target() {
    let p = problem(true, 2);
    let fitted = fit(&p.nets, &p.latents, &p.target, options(&p, 2), None, |_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("refiner.safetensors");
    fitted.refinement.save(&path).unwrap();
    let loaded = Refinement::load(&path, &Device::Cpu).unwrap();
    assert_eq!(
        parameter_bits(loaded.varmap()),
        parameter_bits(fitted.refinement.varmap())
    );
    loaded.check_target(&p.target).unwrap();
    let other = RefineTarget::jacobian(common::source()).unwrap();
    assert_ne!(other.fingerprint(), p.target.fingerprint());
    match loaded.check_target(&other) {
        Err(e @ RefineError::WrongTarget { .. }) => {
            let text = e.to_string();
            assert!(text.contains("fit one for this target"), "{text}");
        }
        r => panic!("expected WrongTarget, got {r:?}"),
    }
}
