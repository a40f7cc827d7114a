//! monoscale-ops: the fused CPU tensor ops behind monoscale's networks.
//!
//! On burn's Flex CPU backend each op runs hand-written kernels (banded im2col + gemm,
//! Winograd and direct convolutions, batch and group norm, max pooling, nearest upsampling,
//! SSIM's 3x3 box mean, a one-pass Adam step), with their own backward steps where training
//! needs them; on every other device, and for what the kernels do not cover, the same op is
//! burn's. Values agree either way (tested against burn), so weights do not care which path
//! ran. The crate knows nothing of nets or losses: its entries take tensors and small specs.
//!
//! The public face is tensor-level ([`conv`], [`activation`], [`norm`], [`pool`],
//! [`upsample`], [`box_mean`], [`stack`], [`optim`]); the slice kernels stay private.
#![deny(missing_docs)]

#[macro_use]
mod simd;
pub use simd::instruction_set;

pub mod activation;
pub mod box_mean;
pub mod conv;
pub mod norm;
pub mod optim;
pub mod pool;
pub mod stack;
pub mod upsample;

mod flex_values;
mod scratch;
#[cfg(test)]
mod test_support;
mod window;
mod zeros;
