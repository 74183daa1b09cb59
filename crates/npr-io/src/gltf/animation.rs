//! Animation clips: keyframe samplers and their evaluation on node translation/rotation/scale.

use glam::{DQuat, DVec3, DVec4};
use gltf::accessor::Dimensions;
use gltf::animation::{Interpolation, Property};

use super::accessor::read_f64;
use super::{Ctx, Local};
use npr_geom::Result;

/// One animation: its channels on node TRS and the time range they cover.
#[derive(Debug)]
pub(super) struct Clip {
    pub(super) name: String,
    /// Latest keyframe time of any channel; the clip runs over `[0, duration]`.
    pub(super) duration: f64,
    channels: Vec<Channel>,
}

#[derive(Debug)]
struct Channel {
    node: usize,
    property: Property,
    sampler: Sampler,
}

/// Keyframes of one channel. Values are stored as `DVec4` (vectors with `w = 0`, quaternions as
/// `xyzw`); a CUBICSPLINE sampler stores in-tangent, value, out-tangent per keyframe.
#[derive(Debug)]
pub(super) struct Sampler {
    times: Vec<f64>,
    values: Vec<DVec4>,
    interpolation: Interpolation,
    rotation: bool,
}

impl Clip {
    /// Overrides the animated TRS components of `pose` (the nodes' rest transforms) at time `t`,
    /// clamped to the clip.
    pub(super) fn apply(&self, pose: &mut [Local], t: f64) {
        let t = t.clamp(0.0, self.duration);
        for channel in &self.channels {
            // Loading rejected channels on matrix nodes, so the target is always TRS.
            let Some(Local::Trs {
                translation,
                rotation,
                scale,
            }) = pose.get_mut(channel.node)
            else {
                continue;
            };
            let value = channel.sampler.sample(t);
            match channel.property {
                Property::Translation => *translation = value.truncate(),
                Property::Rotation => *rotation = DQuat::from_vec4(value),
                Property::Scale => *scale = value.truncate(),
                Property::MorphTargetWeights => {}
            }
        }
    }
}

impl Sampler {
    /// Value at time `t`; before the first or after the last keyframe the end value holds.
    pub(super) fn sample(&self, t: f64) -> DVec4 {
        let n = self.times.len();
        let cubic = self.interpolation == Interpolation::CubicSpline;
        let value = |k: usize| {
            if cubic {
                self.values[3 * k + 1]
            } else {
                self.values[k]
            }
        };
        if t <= self.times[0] {
            return value(0);
        }
        if t >= self.times[n - 1] {
            return value(n - 1);
        }
        // times[k] <= t < times[k + 1], so the interval has a positive length even with
        // repeated keyframe times.
        let k = self.times.partition_point(|&x| x <= t) - 1;
        let dt = self.times[k + 1] - self.times[k];
        let s = (t - self.times[k]) / dt;
        match self.interpolation {
            Interpolation::Step => value(k),
            Interpolation::Linear if self.rotation => {
                DVec4::from(DQuat::from_vec4(value(k)).slerp(DQuat::from_vec4(value(k + 1)), s))
            }
            Interpolation::Linear => value(k).lerp(value(k + 1), s),
            Interpolation::CubicSpline => {
                let (v0, b0) = (self.values[3 * k + 1], self.values[3 * k + 2]);
                let (a1, v1) = (self.values[3 * k + 3], self.values[3 * k + 4]);
                let (s2, s3) = (s * s, s * s * s);
                let p = (2.0 * s3 - 3.0 * s2 + 1.0) * v0
                    + (s3 - 2.0 * s2 + s) * dt * b0
                    + (-2.0 * s3 + 3.0 * s2) * v1
                    + (s3 - s2) * dt * a1;
                if self.rotation {
                    p.try_normalize().unwrap_or(DVec4::W)
                } else {
                    p
                }
            }
        }
    }
}

/// Reads every animation; channels on morph target weights are skipped (npr has no morph
/// targets), so a clip animating only weights has duration 0 and leaves the mesh at rest.
pub(super) fn load_clips(
    ctx: Ctx<'_>,
    document: &gltf::Document,
    buffers: &[Vec<u8>],
    nodes: &[Local],
) -> Result<Vec<Clip>> {
    document
        .animations()
        .map(|animation| {
            let label = match animation.name() {
                Some(name) => format!("animation '{name}'"),
                None => format!("animation {}", animation.index()),
            };
            let mut channels = Vec::new();
            let mut duration = 0.0f64;
            for channel in animation.channels() {
                let element = format!("{label} channel {}", channel.index());
                let property = channel.target().property();
                if property == Property::MorphTargetWeights {
                    continue;
                }
                let node = channel.target().node().index();
                if matches!(nodes.get(node), Some(Local::Matrix(_))) {
                    return Err(ctx.err(
                        format!("{element} target"),
                        format!(
                            "node {node} is animated but its transform is a matrix; glTF requires animated nodes to use translation/rotation/scale, export the file again"
                        ),
                    ));
                }
                let sampler = load_sampler(
                    ctx,
                    buffers,
                    &channel.sampler(),
                    &format!("{element} sampler"),
                    property == Property::Rotation,
                )?;
                duration = duration.max(sampler.times[sampler.times.len() - 1]);
                channels.push(Channel { node, property, sampler });
            }
            let name = animation
                .name()
                .map_or_else(|| format!("clip {}", animation.index()), str::to_owned);
            Ok(Clip { name, duration, channels })
        })
        .collect()
}

fn load_sampler(
    ctx: Ctx<'_>,
    buffers: &[Vec<u8>],
    sampler: &gltf::animation::Sampler<'_>,
    element: &str,
    rotation: bool,
) -> Result<Sampler> {
    let input_element = format!("{element} input");
    let times = read_f64(
        ctx,
        buffers,
        &sampler.input(),
        &input_element,
        Dimensions::Scalar,
    )?;
    if times.is_empty() {
        return Err(ctx.err(
            input_element,
            "the sampler has no keyframes; remove the channel or add keyframes",
        ));
    }
    if let Some(k) = times.windows(2).position(|w| w[1] < w[0]) {
        return Err(ctx.err(
            input_element,
            format!(
                "keyframe time {} at index {} comes before {} at index {k}; keyframe times must increase",
                times[k + 1],
                k + 1,
                times[k]
            ),
        ));
    }

    let output_element = format!("{element} output");
    let (dimensions, width) = if rotation {
        (Dimensions::Vec4, 4)
    } else {
        (Dimensions::Vec3, 3)
    };
    let raw = read_f64(ctx, buffers, &sampler.output(), &output_element, dimensions)?;
    let mut values: Vec<DVec4> = match width {
        4 => raw.chunks_exact(4).map(DVec4::from_slice).collect(),
        _ => raw
            .chunks_exact(3)
            .map(|c| DVec3::from_slice(c).extend(0.0))
            .collect(),
    };
    let interpolation = sampler.interpolation();
    let per_key = if interpolation == Interpolation::CubicSpline {
        3
    } else {
        1
    };
    if values.len() != per_key * times.len() {
        return Err(ctx.err(
            output_element,
            format!(
                "{} output values for {} keyframe times; {interpolation:?} needs {per_key} per keyframe",
                values.len(),
                times.len()
            ),
        ));
    }
    if rotation {
        // Quantized or sloppy exporters store non-unit quaternions; tangents are not rotations.
        for (i, q) in values.iter_mut().enumerate() {
            if per_key == 3 && i % 3 != 1 {
                continue;
            }
            *q = q.try_normalize().ok_or_else(|| {
                ctx.err(
                    output_element.as_str(),
                    format!(
                        "keyframe {} is the zero quaternion, which is not a rotation",
                        i / per_key
                    ),
                )
            })?;
        }
    }
    Ok(Sampler {
        times,
        values,
        interpolation,
        rotation,
    })
}

#[cfg(test)]
mod tests {
    use std::f64::consts::FRAC_PI_2;

    use super::*;

    fn sampler(
        times: &[f64],
        values: &[DVec4],
        interpolation: Interpolation,
        rotation: bool,
    ) -> Sampler {
        Sampler {
            times: times.to_vec(),
            values: values.to_vec(),
            interpolation,
            rotation,
        }
    }

    #[test]
    fn linear_and_step_clamp_at_the_ends() {
        let values = [DVec4::ZERO, DVec4::new(2.0, 4.0, 0.0, 0.0)];
        let linear = sampler(&[1.0, 2.0], &values, Interpolation::Linear, false);
        assert_eq!(linear.sample(0.0), values[0]);
        assert_eq!(linear.sample(1.25), DVec4::new(0.5, 1.0, 0.0, 0.0));
        assert_eq!(linear.sample(9.0), values[1]);
        let step = sampler(&[1.0, 2.0], &values, Interpolation::Step, false);
        assert_eq!(step.sample(1.99), values[0]);
        assert_eq!(step.sample(2.0), values[1]);
    }

    #[test]
    fn repeated_times_do_not_divide_by_zero() {
        let values = [DVec4::ZERO, DVec4::ONE, DVec4::splat(2.0)];
        let s = sampler(&[0.0, 1.0, 1.0], &values, Interpolation::Linear, false);
        assert_eq!(s.sample(1.0), values[2]);
        assert_eq!(s.sample(0.5), DVec4::splat(0.5));
    }

    #[test]
    fn rotation_uses_slerp() {
        let a = DQuat::IDENTITY;
        let b = DQuat::from_rotation_z(FRAC_PI_2);
        let s = sampler(
            &[0.0, 1.0],
            &[a.into(), b.into()],
            Interpolation::Linear,
            true,
        );
        let half = DQuat::from_vec4(s.sample(0.5));
        assert!(half.angle_between(DQuat::from_rotation_z(FRAC_PI_2 / 2.0)) < 1e-12);
        // A quarter of the way: slerp gives exactly pi/8, nlerp would not.
        let quarter = DQuat::from_vec4(s.sample(0.25));
        assert!(quarter.angle_between(DQuat::from_rotation_z(FRAC_PI_2 / 4.0)) < 1e-12);
    }

    #[test]
    fn cubic_spline_is_hermite_with_scaled_tangents() {
        // in-tangent, value, out-tangent per keyframe; interval length 2 scales the tangents.
        let v0 = DVec4::new(1.0, 0.0, 0.0, 0.0);
        let b0 = DVec4::new(0.0, 1.0, 0.0, 0.0);
        let a1 = DVec4::new(0.0, 0.0, 1.0, 0.0);
        let v1 = DVec4::new(3.0, 0.0, 0.0, 0.0);
        let values = [DVec4::ZERO, v0, b0, a1, v1, DVec4::ZERO];
        let s = sampler(&[0.0, 2.0], &values, Interpolation::CubicSpline, false);
        let expected = 0.5 * v0 + 0.125 * 2.0 * b0 + 0.5 * v1 - 0.125 * 2.0 * a1;
        assert!((s.sample(1.0) - expected).length() < 1e-15);
        assert_eq!(s.sample(-1.0), v0);
        assert_eq!(s.sample(5.0), v1);
    }

    #[test]
    fn cubic_spline_rotation_is_normalized() {
        let q = DVec4::from(DQuat::from_rotation_x(1.0));
        let values = [
            DVec4::ZERO,
            DVec4::W,
            DVec4::ZERO,
            DVec4::ZERO,
            q,
            DVec4::ZERO,
        ];
        let s = sampler(&[0.0, 1.0], &values, Interpolation::CubicSpline, true);
        assert!((s.sample(0.3).length() - 1.0).abs() < 1e-14);
    }
}
