//! Gain synthesis for the cover-based distributed observer.
#![doc = include_str!("../README.md")]

mod dense;
mod error;
pub mod lyapunov;

pub use dense::{eigenvalues, fro, spectral_abscissa};
pub use error::DesignError;
pub use lyapunov::{
    lyapunov_residual, solve_lyapunov, solve_sylvester, LyapunovInfo, LyapunovMethod,
};
