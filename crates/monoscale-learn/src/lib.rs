//! monoscale-learn: the learning pipeline on burn tensors. Networks ([`nets`]), the
//! differentiable geometry that warps one frame into another ([`geometry`]), the loss terms
//! of the paper ([`losses`]), the ground-plane fit and scale recovery ([`scale`]),
//! checkpoints ([`checkpoint`]) and the device choice ([`device`]). The CPU kernels the nets
//! run on are `monoscale_ops`'. docs/architecture.md, "Crates", has the whole picture.
#![deny(missing_docs)]

pub mod checkpoint;
pub mod device;
pub mod geometry;
pub mod losses;
pub mod nets;
pub mod scale;
