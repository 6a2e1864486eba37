//! Gain synthesis for the cover-based distributed observer.
#![doc = include_str!("../README.md")]

mod dense;
mod error;
pub mod lyapunov;
pub mod place;
pub mod riccati;

pub use dense::{eigenvalues, fro, spectral_abscissa};
pub use error::DesignError;
pub use lyapunov::{
    lyapunov_residual, solve_lyapunov, solve_sylvester, LyapunovInfo, LyapunovMethod,
};
pub use place::{
    check_controllable, check_observable, pbh_controllability, pbh_observability, place,
    place_observer, PbhReport, PlaceInfo, PBH_TOLERANCE,
};
pub use riccati::{lqr, solve_care, CareInfo, CareSettings};
