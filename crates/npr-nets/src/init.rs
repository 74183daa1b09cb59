//! Seeded parameter initialization.
//!
//! candle's CPU generator cannot be seeded, so [`SeededInit`] is a `VarBuilder` backend that
//! creates every parameter itself, from a ChaCha8 stream keyed by the seed and the parameter's
//! name, and stores it in a [`VarMap`]. The same seed therefore gives the same weights, whatever
//! order layers are built in and whatever else the process has drawn from candle's generator.

use candle_core::{DType, Device, Shape, Tensor, Var};
use candle_nn::{Init, VarBuilder, VarMap, init::NormalOrUniform, var_builder::SimpleBackend};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A `VarBuilder` backend creating seeded parameters in a [`VarMap`]: every parameter is drawn
/// from a ChaCha8 stream keyed by the seed and its full name, so the same seed gives the same
/// weights whatever order the layers are built in. Public for networks built beside
/// [`crate::PoseNets`] (the refinement α of npr-refine) that want the same guarantee.
pub struct SeededInit {
    varmap: VarMap,
    seed: u64,
}

impl SeededInit {
    /// A `VarBuilder` whose parameters land in `varmap`, drawn from `seed` (f32, on `device`);
    /// a parameter already in `varmap` is returned as it is.
    pub fn var_builder(varmap: &VarMap, seed: u64, device: &Device) -> VarBuilder<'static> {
        VarBuilder::from_backend(
            Box::new(Self {
                varmap: varmap.clone(),
                seed,
            }),
            DType::F32,
            device.clone(),
        )
    }

    fn create(&self, shape: &Shape, name: &str, init: Init) -> candle_core::Result<Vec<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(stable_hash(name));
        let n = shape.elem_count();
        let uniform = |rng: &mut ChaCha8Rng, bound: f64| -> Vec<f32> {
            (0..n)
                .map(|_| rng.random_range(-bound..=bound) as f32)
                .collect()
        };
        let normal = |rng: &mut ChaCha8Rng, mean: f64, std: f64| -> candle_core::Result<Vec<f32>> {
            let d = Normal::new(mean, std)
                .map_err(|e| candle_core::Error::Msg(format!("{name}: {e}")))?;
            Ok((0..n).map(|_| d.sample(rng) as f32).collect())
        };
        Ok(match init {
            Init::Const(c) => vec![c as f32; n],
            Init::Uniform { lo, up } => (0..n).map(|_| rng.random_range(lo..=up) as f32).collect(),
            Init::Randn { mean, stdev } => normal(&mut rng, mean, stdev)?,
            Init::Kaiming {
                dist,
                fan,
                non_linearity,
            } => {
                let std = non_linearity.gain() / (fan.for_shape(shape) as f64).sqrt();
                match dist {
                    NormalOrUniform::Uniform => uniform(&mut rng, 3f64.sqrt() * std),
                    NormalOrUniform::Normal => normal(&mut rng, 0.0, std)?,
                }
            }
        })
    }
}

impl SimpleBackend for SeededInit {
    fn get(
        &self,
        shape: Shape,
        name: &str,
        init: Init,
        dtype: DType,
        device: &Device,
    ) -> candle_core::Result<Tensor> {
        let mut data = self
            .varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("parameter map lock poisoned".into()))?;
        if let Some(var) = data.get(name) {
            if var.shape() != &shape {
                candle_core::bail!(
                    "parameter {name} requested as {shape:?} but exists as {:?}",
                    var.shape()
                );
            }
            return Ok(var.as_tensor().clone());
        }
        let values = self.create(&shape, name, init)?;
        let var = Var::from_tensor(&Tensor::from_vec(values, shape, device)?.to_dtype(dtype)?)?;
        let tensor = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(tensor)
    }

    fn get_unchecked(&self, name: &str, _: DType, _: &Device) -> candle_core::Result<Tensor> {
        candle_core::bail!("parameter {name} requested without a shape; seeded parameters need one")
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.varmap
            .data()
            .lock()
            .is_ok_and(|d| d.contains_key(name))
    }
}

/// FNV-1a of the name: stable across Rust versions and platforms, unlike `DefaultHasher`.
fn stable_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}
