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
    ///
    /// A `cuda` build loads the CUDA libraries (the driver's `libcuda`, cuBLAS, cuRAND, NVRTC)
    /// when a GPU is first opened, not when the program starts, so the same binary runs on a
    /// machine without them as long as it stays on the CPU. cudarc panics when a library is
    /// missing; that panic is turned into [`NetsError::CudaUnavailable`] here.
    pub fn open(self) -> Result<Device> {
        match self {
            Self::Cpu => Ok(Device::Cpu),
            Self::Cuda(ordinal) if Self::CUDA_BUILT => open_cuda(ordinal),
            Self::Cuda(ordinal) => Err(NetsError::NoCuda { ordinal }),
        }
    }
}

/// `Device::new_cuda`, with cudarc's panic on a missing CUDA library caught and reported.
fn open_cuda(ordinal: usize) -> Result<Device> {
    // The default hook would print the panic before it is caught; silence it for this call only.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let opened = std::panic::catch_unwind(|| Device::new_cuda(ordinal));
    std::panic::set_hook(hook);
    match opened {
        Ok(device) => Ok(device?),
        Err(payload) => {
            let reason = payload
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "the CUDA runtime panicked".to_string());
            Err(NetsError::CudaUnavailable { ordinal, reason })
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
    fn a_missing_cuda_library_is_an_error_not_a_panic() {
        // On a machine with a working GPU this opens it; everywhere else (no driver, or a build
        // without the feature) it must come back as an error naming the fix.
        match DeviceChoice::Cuda(0).open() {
            Ok(device) => assert!(device.is_cuda()),
            Err(err) => {
                let text = err.to_string();
                assert!(text.contains("cuda:0"), "{text}");
                assert!(text.contains("--device cpu"), "{text}");
            }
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
