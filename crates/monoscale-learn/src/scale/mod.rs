//! Scale recovery (docs/architecture.md "Scale recovery"): a weighted least-squares ground-plane
//! fit on predicted depth, the camera height it implies and the scale factor `s = h_known / ĥ` that
//! the depth- and translation-scaling losses pull the networks toward.

mod plane_fit;

pub use plane_fit::{GroundPlane, PLANE_DOWNSAMPLE, fit_ground_plane, fit_plane_to_points};
