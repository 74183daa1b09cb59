//! What the denoisers are trained to predict, and how the samplers read it.

use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use crate::{NoiseSchedule, Result};

/// The target of both denoisers at `x_t = a x_0 + b ε` (`a = √ᾱ_t`, `b = √(1 − ᾱ_t)`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Prediction {
    /// The noise `ε` (DDPM, Eq. 7–8 of the paper). The clean estimate is
    /// `x̂_0 = (x_t − b ε̂) / a`: with the paper's schedule `a` falls to about 3e-6 at `T`,
    /// so at high noise the network's error reaches `x̂_0` multiplied by up to 3e5 and only the
    /// samplers' clamp ([`crate::CLEAN_CLIP`]) bounds it. The default of models stored before
    /// [`Prediction::Velocity`] existed.
    #[default]
    Noise,
    /// The velocity `v = a ε − b x_0` (Salimans & Ho, "Progressive distillation", ICLR 2022):
    /// `x̂_0 = a x_t − b v̂` and `ε̂ = b x_t + a v̂`, so an error in `v̂` reaches `x̂_0` and `ε̂`
    /// at most once at every noise level; at `a → 0` the network predicts `−x_0` directly and
    /// at `b → 0` the noise, where each is the informative quantity.
    Velocity,
}

impl Prediction {
    /// Every prediction, in the order of their names.
    pub const ALL: [Self; 2] = [Self::Noise, Self::Velocity];

    /// The name used on the command line and in `config.json`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Noise => "noise",
            Self::Velocity => "velocity",
        }
    }

    /// The prediction named `name` ([`Prediction::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The training target for clean data `x0` and noise `noise` (both `B by K by C`) at
    /// forward coefficients `a`, `b` (`B by 1 by 1`, broadcast over tokens and channels).
    pub fn target(self, x0: &Tensor, noise: &Tensor, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        Ok(match self {
            Self::Noise => noise.clone(),
            Self::Velocity => (noise.broadcast_mul(a)? - x0.broadcast_mul(b)?)?,
        })
    }

    /// `(x̂_0, ε̂)` from the network's output `out` at `x_t` (both `B by K by C`, every set at
    /// step `i` of `schedule`, as in a sampling batch).
    pub fn estimates(
        self,
        schedule: &NoiseSchedule,
        i: usize,
        x_t: &Tensor,
        out: &Tensor,
    ) -> Result<(Tensor, Tensor)> {
        Ok(match self {
            Self::Noise => {
                let (cx, ce) = schedule.clean_estimate(i);
                (((x_t * cx)? + (out * ce)?)?, out.clone())
            }
            Self::Velocity => {
                let (a, b) = schedule.forward_coefficients(i);
                (((x_t * a)? - (out * b)?)?, ((x_t * b)? + (out * a)?)?)
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    /// Both parameterizations recover `x_0` and `ε` from their own true target, at low, middle
    /// and high noise of the paper's schedule.
    #[test]
    fn true_targets_give_back_the_clean_sample_and_the_noise() {
        let dev = Device::Cpu;
        let schedule = NoiseSchedule::new(crate::ScheduleConfig::default()).unwrap();
        let x0 = Tensor::new(&[[[0.7f32, -1.2, 2.0]]], &dev).unwrap();
        let eps = Tensor::new(&[[[-1.3f32, 0.4, 0.9]]], &dev).unwrap();
        for i in [0, 40, 200, 400] {
            let (a, b) = schedule.forward_coefficients(i);
            let col = |v: f64| Tensor::new(&[[[v as f32]]], &dev).unwrap();
            let x_t = ((&x0 * a).unwrap() + (&eps * b).unwrap()).unwrap();
            for p in Prediction::ALL {
                let out = p.target(&x0, &eps, &col(a), &col(b)).unwrap();
                let (c, e) = p.estimates(&schedule, i, &x_t, &out).unwrap();
                for (got, want) in [(c, &x0), (e, &eps)] {
                    let gap: f32 = (got - want)
                        .unwrap()
                        .abs()
                        .unwrap()
                        .max_all()
                        .unwrap()
                        .to_scalar()
                        .unwrap();
                    // x̂_0 from ε̂ divides by a (1.3e-2 at step 400): f32 rounding grows with 1/a.
                    assert!(gap < 1e-5 / a as f32, "{} at step {i}: {gap}", p.name());
                }
            }
        }
        assert_eq!(
            Prediction::from_name("velocity"),
            Some(Prediction::Velocity)
        );
        assert_eq!(
            Prediction::from_name(Prediction::Noise.name()),
            Some(Prediction::Noise)
        );
        assert_eq!(Prediction::from_name("x0"), None);
    }
}
