//! # fusion — continuum theory of multicellular aggregate fusion
//!
//! Chapter 2 of the thesis (sections 2.3–2.5): contact angle, radii and neck radius of fusing
//! spheres (even, uneven, with volume loss; the approximation of Eq. 2.28) and cylinders (with volume loss and length
//! contraction), least-squares fits of τ and t0, the effective fusion times τ* and τ_c*,
//! calibration of the CPD time unit and predicted contour timelines.
//!
//! ## Units
//! Angles in radians inside the crate. Times carry whatever unit the caller uses (hours for
//! experiments, CPD units T for simulations); every time-like input (τ, t, t0, 1/λ) shares it.
//! Lengths are ratios to the initial radius unless a name ends in `_um`.
//!
//! The crate does no I/O.

pub mod approximate_spheres;
pub mod calibration;
pub mod contour;
pub mod cylinders;
pub mod effective_time;
pub mod error;
pub mod fit;
pub mod lsq;
pub mod model;
pub mod ode;
mod onset;
pub mod relaxation;
pub mod separable;
pub mod spheres;
pub mod spherical_cap;
pub mod truncated_cylinder;

pub use error::{FusionError, Result};
pub use model::{FusionModel, Geometry, ModelState};
pub use relaxation::Relaxation;
