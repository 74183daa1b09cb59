//! Where the networks run, as the command lines name it: `cpu`, `cuda` or `cuda:N`.

use candle_core::Device;

use crate::{NetsError, Result};

/// A compute device named on a command line (`--device`): the CPU (the default) or a CUDA GPU by
/// ordinal. Parsing never touches a GPU; [`DeviceChoice::open`] does, and a binary built without
/// the `cuda` feature refuses a GPU with [`NetsError::NoCuda`] instead of candle's generic error.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DeviceChoice {
    /// The CPU, threaded by rayon.
    #[default]
    Cpu,
    /// The CUDA GPU of this ordinal (`cuda` is `cuda:0`).
    Cuda(usize),
}

impl std::str::FromStr for DeviceChoice {
    type Err = NetsError;

    /// `cpu`, `cuda` or `cuda:N`.
    fn from_str(name: &str) -> Result<Self> {
        let bad = || NetsError::UnknownDevice(name.to_string());
        match name {
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda(0)),
            other => other
                .strip_prefix("cuda:")
                .and_then(|n| n.parse().ok())
                .map(Self::Cuda)
                .ok_or_else(bad),
        }
    }
}

impl std::fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Cpu => write!(f, "cpu"),
            Self::Cuda(n) => write!(f, "cuda:{n}"),
        }
    }
}

impl DeviceChoice {
    /// Whether this build can open CUDA devices (the `cuda` feature).
    pub const CUDA_BUILT: bool = cfg!(feature = "cuda");

    /// Opens the device: the CPU always; a GPU only in a build with the `cuda` feature and on a
    /// machine whose driver sees that ordinal (candle's error otherwise).
    pub fn open(self) -> Result<Device> {
        match self {
            Self::Cpu => Ok(Device::Cpu),
            Self::Cuda(ordinal) if Self::CUDA_BUILT => Ok(Device::new_cuda(ordinal)?),
            Self::Cuda(ordinal) => Err(NetsError::NoCuda { ordinal }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_prints_the_three_forms() {
        for (text, choice, printed) in [
            ("cpu", DeviceChoice::Cpu, "cpu"),
            ("cuda", DeviceChoice::Cuda(0), "cuda:0"),
            ("cuda:3", DeviceChoice::Cuda(3), "cuda:3"),
        ] {
            let parsed: DeviceChoice = text.parse().unwrap();
            assert_eq!(parsed, choice);
            assert_eq!(parsed.to_string(), printed);
            assert_eq!(printed.parse::<DeviceChoice>().unwrap(), choice);
        }
        assert_eq!(DeviceChoice::default(), DeviceChoice::Cpu);
    }

    #[test]
    fn bad_names_say_what_is_accepted() {
        for text in ["gpu", "cuda:", "cuda:x", "cuda:-1", "CPU", ""] {
            let err = text.parse::<DeviceChoice>().unwrap_err().to_string();
            assert!(err.contains("`cpu`, `cuda` or `cuda:N`"), "{text}: {err}");
        }
    }

    #[test]
    fn the_cpu_opens_and_a_build_without_cuda_refuses_a_gpu() {
        assert!(DeviceChoice::Cpu.open().unwrap().is_cpu());
        if !DeviceChoice::CUDA_BUILT {
            let err = DeviceChoice::Cuda(1).open().unwrap_err();
            assert!(matches!(err, NetsError::NoCuda { ordinal: 1 }), "{err}");
            assert!(err.to_string().contains("--features cuda"), "{err}");
        }
    }
}
