//! `e^x` over a slice, for the softmax of [`super::neighbour_attention`], written so the
//! compiler can vectorize it (branch-free f32 arithmetic, no calls).
//!
//! Why not `f32::exp`: it is a call into libm per element, which no loop vectorizes, and it
//! took 28 % of h's forward pass on 14k faces (perf, docs/benchmarks.md). Why not a SIMD
//! crate's `exp` (e.g. `wide`): those are documented as non-deterministic (the result may change
//! with the platform or between calls), and this project's training is bit-reproducible across
//! runs and thread counts. This is Cephes' `expf` (S. Moshier): `x = n ln 2 + r` with
//! `|r| ≤ ln 2 / 2`, a degree-7 polynomial for `e^r` and `2^n` built from the exponent bits, in
//! plain f32 operations (no fused multiply-add, so the same bits on every x86-64 CPU). The
//! rounding to the nearest integer uses the 1.5·2²³ trick instead of `round`, which baseline
//! x86-64 (SSE2) cannot vectorize. Relative error ≤ 2.5e-7 (test below: about 2 ulp).

/// Below this `e^x` underflows f32's normal range; the result is flushed to 0, as
/// `f32::exp` gives 0 (or a subnormal) there. Also keeps `n + 127 ≥ 1` in the exponent bits.
const LOWEST: f32 = -87.0;
const LOG2_E: f32 = std::f32::consts::LOG2_E;
/// ln 2 split in two so that `n · LN2_HI` is exact for the `n` that occur (Cephes' C1 =
/// 0.693359375, exactly this f32, and C2).
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// Adding and subtracting 1.5·2²³ rounds an f32 of magnitude below 2²² to the nearest integer.
const ROUND: f32 = 12_582_912.0;

/// Replaces every `x` of `xs` by `e^x`. Contract: every `x ≤ 0` (a softmax's logits minus their
/// maximum), or NaN, which stays NaN; `x < -87` gives 0.
///
/// The same loop is compiled three times, for baseline x86-64 (4 lanes), AVX2 (8) and AVX-512
/// (16), and picked at run time: the same IEEE operations in the same order on every path (no
/// fused multiply-add is enabled by either feature, since Rust never contracts `a * b + c`),
/// so the bits do not depend on the CPU (test `every_path_gives_the_same_bits`). On the
/// AVX-512 machine the baseline loop left g's small forward pass a third in this function.
// The one unsafe use: calling a `#[target_feature]` function after detecting the feature.
#[allow(unsafe_code)]
pub(super) fn exp_nonpositive_in_place(xs: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just above.
            return unsafe { exp_avx512(xs) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { exp_avx2(xs) };
        }
    }
    exp_baseline(xs);
}

/// The loop itself; inlined into each feature's function, which compiles it for that feature.
#[inline(always)]
fn exp_baseline(xs: &mut [f32]) {
    xs.iter_mut().for_each(|x| *x = exp_nonpositive(*x));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn exp_avx2(xs: &mut [f32]) {
    exp_baseline(xs);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn exp_avx512(xs: &mut [f32]) {
    exp_baseline(xs);
}

#[inline(always)]
fn exp_nonpositive(x: f32) -> f32 {
    debug_assert!(x.is_nan() || x <= 0.0, "exp_nonpositive({x})");
    let clamped = if x < LOWEST { LOWEST } else { x };
    let shifted = clamped * LOG2_E + ROUND;
    let n = shifted - ROUND;
    // The integer n sits in the low mantissa bits of `shifted`.
    let n_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    let r = clamped - n * LN2_HI - n * LN2_LO;
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let e_r = p * r * r + r + 1.0;
    let two_n = f32::from_bits(n_bits.wrapping_add(127) << 23);
    if x < LOWEST { 0.0 } else { e_r * two_n }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_f64_exp_to_a_few_ulp_over_the_softmax_range() {
        let mut worst = 0f64;
        let xs: Vec<f32> = (0..=870_000).map(|i| -(i as f32) * 1e-4).collect();
        let mut ys = xs.clone();
        exp_nonpositive_in_place(&mut ys);
        for (&x, &y) in xs.iter().zip(&ys) {
            let exact = (x as f64).exp();
            worst = worst.max(((y as f64) - exact).abs() / exact);
        }
        assert!(worst < 2.5e-7, "worst relative error {worst:e}");
    }

    #[test]
    #[allow(unsafe_code)]
    fn every_path_gives_the_same_bits() {
        let xs: Vec<f32> = (0..=200_000)
            .map(|i| -(i as f32) * 4.4e-4)
            .chain([0.0, -0.0, -87.5, f32::NEG_INFINITY])
            .collect();
        let mut baseline = xs.clone();
        exp_baseline(&mut baseline);
        let mut dispatched = xs.clone();
        exp_nonpositive_in_place(&mut dispatched);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&baseline), bits(&dispatched));
        #[cfg(target_arch = "x86_64")]
        for (feature, path) in [
            (
                std::arch::is_x86_feature_detected!("avx2"),
                exp_avx2 as unsafe fn(&mut [f32]),
            ),
            (std::arch::is_x86_feature_detected!("avx512f"), exp_avx512),
        ] {
            if feature {
                let mut out = xs.clone();
                // SAFETY: the feature was detected.
                unsafe { path(&mut out) };
                assert_eq!(bits(&baseline), bits(&out));
            }
        }
    }

    #[test]
    fn edge_values() {
        let mut xs = [0.0, -0.0, -86.9, -87.5, -1e30, f32::NEG_INFINITY, f32::NAN];
        exp_nonpositive_in_place(&mut xs);
        assert_eq!(xs[0], 1.0);
        assert_eq!(xs[1], 1.0);
        let exact = (-86.9f32 as f64).exp();
        assert!((xs[2] as f64 - exact).abs() / exact < 2.5e-7, "{}", xs[2]);
        assert_eq!(&xs[3..6], &[0.0, 0.0, 0.0]);
        assert!(xs[6].is_nan());
    }
}
