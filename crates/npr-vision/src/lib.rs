//! # npr-vision
//!
//! The image networks behind npr's image metrics (paper Tables 1–2), on candle:
//!
//! - the FID Inception-v3 (the TensorFlow 2015-12-05 graph as ported to PyTorch), which maps an
//!   RGB render to its 2048-d pool3 feature vector for FID and KID (`npr-eval`): [`inception`];
//! - the ResNet-18 identity classifier, trained from scratch on renders of each identity's
//!   ground-truth variations, whose accuracy on transferred shapes is the paper's third metric.
//!
//! Images come in as npr-render's [`npr_render::Image`] (`H by W` RGBA8); networks are f32.
//!
//! ```
//! use candle_core::{DType, Device, ModuleT, Tensor};
//! use candle_nn::VarMap;
//! use npr_nets::SeededInit;
//! use npr_vision::{ResNet18, ResNet18Config};
//!
//! // The identity classifier's network for 9 identities, narrowed to width 8 to keep this fast.
//! let config = ResNet18Config {
//!     base_width: 8,
//!     ..ResNet18Config::new(9)
//! };
//! let varmap = VarMap::new();
//! let net = ResNet18::new(config, SeededInit::var_builder(&varmap, 0, &Device::Cpu))?;
//! // A batch of two 64 × 64 RGB images → one logit per identity, in train (batch statistics)
//! // and in evaluation mode (running statistics).
//! let images = Tensor::rand(0f32, 1f32, (2, 3, 64, 64), &Device::Cpu)?;
//! for train in [true, false] {
//!     assert_eq!(net.forward_t(&images, train)?.dims(), &[2, 9]);
//! }
//! // A configuration without classes is refused before anything is built.
//! let err = ResNet18Config::new(0).validate().unwrap_err().to_string();
//! assert!(err.contains("at least 1 class"), "{err}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod error;

pub mod classifier;
pub mod inception;
pub mod resnet;

pub use classifier::{Classifier, train_classifier};
pub use error::{Result, VisionError};
pub use inception::InceptionV3;
pub use resnet::{ResNet18, ResNet18Config, Stem};
