//! Joint ranges of the pose sampler, in each bone's rest frame ([`super::Joints`]).
//!
//! Angles are XYZ Euler angles in degrees about the bone frame: `x` (flexion/extension; a
//! positive angle swings the bone towards its `z` axis: backwards for bones hanging down,
//! forwards for bones pointing up), `y` (twist about the bone), `z` (a positive angle swings
//! the bone towards its `−x`: adduction of the left limbs, abduction of the right ones, a bend
//! to the subject's right for the spine). The rest pose is MakeHuman's A-pose (arms about 45°
//! below horizontal), so 0 is "as at rest".
//!
//! [`MAIN_JOINT_LIMITS`], the training distribution, were set from anatomical ranges of motion,
//! then narrowed until the checks of [`super::pose_stats`] over 300 sampled poses were
//! acceptable; [`WIDE_JOINT_LIMITS`], the out-of-distribution check, contain them and reach
//! further towards the anatomical ranges (`docs/data.md` has the figures of both).

/// Range of one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimit {
    /// Bone name.
    pub bone: &'static str,
    /// `[min, max]` about x, y, z of the bone frame, degrees; each contains 0.
    pub range: [[f64; 2]; 3],
}

const fn limit(bone: &'static str, x: [f64; 2], y: [f64; 2], z: [f64; 2]) -> JointLimit {
    JointLimit {
        bone,
        range: [x, y, z],
    }
}

/// The joints the sampler moves, with their ranges.
pub const MAIN_JOINT_LIMITS: [JointLimit; 19] = [
    limit("spine05", [-10.0, 20.0], [-10.0, 10.0], [-8.0, 8.0]),
    limit("spine03", [-8.0, 15.0], [-10.0, 10.0], [-8.0, 8.0]),
    limit("spine01", [-5.0, 10.0], [-10.0, 10.0], [-5.0, 5.0]),
    limit("neck02", [-20.0, 30.0], [-30.0, 30.0], [-15.0, 15.0]),
    limit("head", [-15.0, 20.0], [-20.0, 20.0], [-10.0, 10.0]),
    limit("clavicle.L", [-5.0, 15.0], [-5.0, 5.0], [-10.0, 10.0]),
    limit("clavicle.R", [-15.0, 5.0], [-5.0, 5.0], [-10.0, 10.0]),
    limit("upperarm01.L", [-80.0, 25.0], [-30.0, 30.0], [-70.0, 15.0]),
    limit("upperarm01.R", [-80.0, 25.0], [-30.0, 30.0], [-15.0, 70.0]),
    limit("lowerarm01.L", [-100.0, 0.0], [-20.0, 20.0], [-3.0, 3.0]),
    limit("lowerarm01.R", [-100.0, 0.0], [-20.0, 20.0], [-3.0, 3.0]),
    limit("wrist.L", [-40.0, 40.0], [-10.0, 10.0], [-15.0, 15.0]),
    limit("wrist.R", [-40.0, 40.0], [-10.0, 10.0], [-15.0, 15.0]),
    limit("upperleg01.L", [-70.0, 15.0], [-20.0, 20.0], [-25.0, 10.0]),
    limit("upperleg01.R", [-70.0, 15.0], [-20.0, 20.0], [-10.0, 25.0]),
    limit("lowerleg01.L", [0.0, 100.0], [-5.0, 5.0], [-2.0, 2.0]),
    limit("lowerleg01.R", [0.0, 100.0], [-5.0, 5.0], [-2.0, 2.0]),
    limit("foot.L", [-15.0, 35.0], [-8.0, 8.0], [-10.0, 10.0]),
    limit("foot.R", [-15.0, 35.0], [-8.0, 8.0], [-10.0, 10.0]),
];

/// Wider ranges for out-of-distribution poses: the same bones as [`MAIN_JOINT_LIMITS`], in the
/// same order, each range containing the main one. Shoulders reach further forward (flexion to
/// 130°, arms raised in front), sideways (abduction to 110°, the hand above the shoulder) and in
/// twist; elbows and knees bend to 120°; hips flex to 95° and abduct to 45°; spine, neck and
/// head bend and twist about half as far again; wrists and ankles go further. Adduction of the
/// legs stays at the main 10° (thighs already touch at rest; leg through leg is not checked).
#[rustfmt::skip] // one joint a line, as in MAIN_JOINT_LIMITS
pub const WIDE_JOINT_LIMITS: [JointLimit; 19] = [
    limit("spine05", [-15.0, 30.0], [-15.0, 15.0], [-12.0, 12.0]),
    limit("spine03", [-12.0, 22.0], [-15.0, 15.0], [-12.0, 12.0]),
    limit("spine01", [-8.0, 15.0], [-15.0, 15.0], [-8.0, 8.0]),
    limit("neck02", [-30.0, 40.0], [-45.0, 45.0], [-25.0, 25.0]),
    limit("head", [-20.0, 30.0], [-30.0, 30.0], [-15.0, 15.0]),
    limit("clavicle.L", [-10.0, 25.0], [-8.0, 8.0], [-15.0, 15.0]),
    limit("clavicle.R", [-25.0, 10.0], [-8.0, 8.0], [-15.0, 15.0]),
    limit("upperarm01.L", [-130.0, 40.0], [-60.0, 60.0], [-110.0, 25.0]),
    limit("upperarm01.R", [-130.0, 40.0], [-60.0, 60.0], [-25.0, 110.0]),
    limit("lowerarm01.L", [-120.0, 0.0], [-35.0, 35.0], [-5.0, 5.0]),
    limit("lowerarm01.R", [-120.0, 0.0], [-35.0, 35.0], [-5.0, 5.0]),
    limit("wrist.L", [-60.0, 60.0], [-15.0, 15.0], [-25.0, 25.0]),
    limit("wrist.R", [-60.0, 60.0], [-15.0, 15.0], [-25.0, 25.0]),
    limit("upperleg01.L", [-95.0, 25.0], [-35.0, 35.0], [-45.0, 10.0]),
    limit("upperleg01.R", [-95.0, 25.0], [-35.0, 35.0], [-10.0, 45.0]),
    limit("lowerleg01.L", [0.0, 120.0], [-8.0, 8.0], [-3.0, 3.0]),
    limit("lowerleg01.R", [0.0, 120.0], [-8.0, 8.0], [-3.0, 3.0]),
    limit("foot.L", [-25.0, 45.0], [-12.0, 12.0], [-15.0, 15.0]),
    limit("foot.R", [-25.0, 45.0], [-12.0, 12.0], [-15.0, 15.0]),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wide_ranges_contain_the_main_ones() {
        for (m, w) in MAIN_JOINT_LIMITS.iter().zip(&WIDE_JOINT_LIMITS) {
            assert_eq!(m.bone, w.bone);
            for ([mlo, mhi], [wlo, whi]) in m.range.iter().zip(&w.range) {
                assert!(
                    wlo <= mlo && mhi <= whi,
                    "{}: {:?} ⊄ {:?}",
                    m.bone,
                    m.range,
                    w.range
                );
            }
        }
        // Wider somewhere for every joint.
        assert!(
            MAIN_JOINT_LIMITS
                .iter()
                .zip(&WIDE_JOINT_LIMITS)
                .all(|(m, w)| m.range != w.range)
        );
    }
}
