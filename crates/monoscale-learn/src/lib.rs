//! monoscale-learn: the learning pipeline on burn tensors. Networks ([`nets`]), the
//! differentiable geometry that warps one frame into another ([`geometry`]), the loss terms
//! of the paper ([`losses`]), the ground-plane fit and scale recovery ([`scale`]),
//! checkpoints ([`checkpoint`]), the device choice ([`device`]), the three training stages
//! ([`train`]), inference from a run folder ([`infer`]) and the ONNX export of its nets
//! ([`export`]). The CPU kernels the nets run on are `monoscale_ops`'. docs/architecture.md,
//! "Crates", has the whole picture.
#![deny(missing_docs)]

pub mod checkpoint;
pub mod device;
pub mod export;
pub mod geometry;
pub mod infer;
pub mod losses;
pub mod nets;
pub mod scale;
pub mod train;
