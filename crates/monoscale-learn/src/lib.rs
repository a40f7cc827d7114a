//! monoscale-learn: see shared/DESIGN.md, "Workspace".
#![deny(missing_docs)]

pub mod checkpoint;
pub mod conv;
pub mod device;
pub mod geometry;
pub mod losses;
pub mod nets;
pub mod scale;
