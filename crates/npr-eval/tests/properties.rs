//! Invariants of the PMD and the vertex distances.

use npr_eval::{ErrorSummary, VertexErrors};
use npr_geom::DVec3;
use proptest::prelude::*;

fn points(n: usize) -> impl Strategy<Value = Vec<DVec3>> {
    prop::collection::vec(prop::array::uniform3(-1.0f64..1.0), n)
        .prop_map(|v| v.into_iter().map(DVec3::from_array).collect())
}

fn pair() -> impl Strategy<Value = (Vec<DVec3>, Vec<DVec3>)> {
    (1usize..40).prop_flat_map(|n| (points(n), points(n)))
}

proptest! {
    #[test]
    fn symmetric_and_translation_invariant(
        (a, b) in pair(),
        shift in prop::array::uniform3(-10.0f64..10.0),
    ) {
        let e = VertexErrors::between_points(("a", &a), ("b", &b)).unwrap();
        let back = VertexErrors::between_points(("b", &b), ("a", &a)).unwrap();
        prop_assert!((e.pmd - back.pmd).abs() <= 1e-12 * (1.0 + e.pmd));
        let shifted: Vec<DVec3> = a.iter().map(|p| *p + DVec3::from_array(shift)).collect();
        let s = VertexErrors::between_points(("a+t", &shifted), ("b", &b)).unwrap();
        prop_assert!((e.pmd - s.pmd).abs() <= 1e-10 * (1.0 + e.pmd));
        prop_assert!((e.max_distance - s.max_distance).abs() <= 1e-10);
    }

    #[test]
    fn pmd_is_a_third_of_the_mean_squared_distance_and_bounded_by_the_max((a, b) in pair()) {
        let e = VertexErrors::between_points(("a", &a), ("b", &b)).unwrap();
        prop_assert!(e.pmd >= 0.0 && e.mean_distance <= e.max_distance + 1e-15);
        // mean d² ≥ (mean d)² (Jensen) and ≤ max d².
        prop_assert!(3.0 * e.pmd + 1e-12 >= e.mean_distance * e.mean_distance);
        prop_assert!(3.0 * e.pmd <= e.max_distance * e.max_distance + 1e-12);
    }

    #[test]
    fn uniform_scaling_scales_pmd_quadratically((a, b) in pair(), s in 0.1f64..10.0) {
        let e = VertexErrors::between_points(("a", &a), ("b", &b)).unwrap();
        let sa: Vec<DVec3> = a.iter().map(|p| *p * s).collect();
        let sb: Vec<DVec3> = b.iter().map(|p| *p * s).collect();
        let es = VertexErrors::between_points(("sa", &sa), ("sb", &sb)).unwrap();
        prop_assert!((es.pmd - s * s * e.pmd).abs() <= 1e-9 * (1.0 + es.pmd));
    }

    #[test]
    fn summary_merge_equals_one_pass(errs in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0), 0..30), split in 0usize..30) {
        let errs: Vec<VertexErrors> = errs
            .into_iter()
            .map(|(p, d)| VertexErrors { pmd: p, mean_distance: d, max_distance: d * 2.0 })
            .collect();
        let split = split.min(errs.len());
        let all: ErrorSummary = errs.iter().copied().collect();
        let mut left: ErrorSummary = errs[..split].iter().copied().collect();
        let right: ErrorSummary = errs[split..].iter().copied().collect();
        left.merge(&right);
        prop_assert_eq!(left.count, all.count);
        prop_assert!((left.pmd - all.pmd).abs() <= 1e-12);
        prop_assert!((left.mean_distance - all.mean_distance).abs() <= 1e-12);
        prop_assert_eq!(left.max_distance, all.max_distance);
    }
}
