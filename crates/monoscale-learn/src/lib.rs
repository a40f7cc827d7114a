//! monoscale-learn: see shared/DESIGN.md, "Workspace".
#![deny(missing_docs)]

#[macro_use]
mod simd;

pub mod checkpoint;
pub mod conv;
pub mod device;
pub mod geometry;
pub mod infer;
pub mod losses;
pub mod nets;
pub mod norm;
pub mod optim;
pub mod pool;
pub mod scale;
pub mod train;
pub mod upsample;

mod flex_values;
mod scratch;
#[cfg(test)]
mod test_support;
mod window;
mod zeros;
