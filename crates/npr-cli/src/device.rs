//! `--device`, shared by the commands that run the networks.

use anyhow::{Context, Result};
use candle_core::Device;
use npr_nets::DeviceChoice;

/// Where the networks run (`npr train`, `transfer`, `refine`, `train-diffusion`, `generate` and
/// xtask's trainers). The Poisson solve stays on the CPU in f64 whatever the device.
#[derive(clap::Args, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeviceArg {
    /// Where the networks run: `cpu`, or `cuda` / `cuda:N` in a build with the `cuda` feature
    /// (docs/cuda.md).
    #[arg(long, default_value = "cpu")]
    pub device: DeviceChoice,
}

impl DeviceArg {
    /// Opens the device, naming the flag in the error.
    pub fn open(&self) -> Result<Device> {
        self.device
            .open()
            .with_context(|| format!("opening --device {}", self.device))
    }
}
