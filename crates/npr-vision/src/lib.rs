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

mod error;

pub mod classifier;
pub mod inception;
pub mod resnet;

pub use classifier::{Classifier, train_classifier};
pub use error::{Result, VisionError};
pub use inception::InceptionV3;
pub use resnet::{ResNet18, ResNet18Config, Stem};
