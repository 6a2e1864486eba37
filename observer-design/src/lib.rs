//! Gain synthesis for the cover-based distributed observer.
//!
//! Everything that turns a system and a cover into numbers, usable on its
//! own as a control toolbox:
//!
//! * [`toolbox`], with python-control's names and conventions: [`lyap`],
//!   [`dlyap`], [`care`], [`dare`], [`lqr`], [`dlqr`], [`place()`] (multi-input,
//!   Kautsky–Nichols–Van Dooren), [`acker`], [`ctrb`], [`obsv`], [`gram`];
//!   every answer checked (residual, closed-loop poles) before it is
//!   returned;
//! * the engines beneath, for those who choose the method or want the
//!   diagnostics: [`solve_lyapunov`] (`A^T X + X A + Q = 0`, Bartels–Stewart
//!   or the sign iteration) and [`solve_sylvester`] (`A X + X B = C`),
//!   [`solve_care`] (Hamiltonian sign function + Newton–Kleinman),
//!   [`place::place_single_input`] / [`place_observer`] (controller-Hessenberg
//!   form); [`pbh_controllability`], [`pbh_observability`]: the PBH test per
//!   mode;
//! * [`BlockSystem`]: `x_i' = sum_j A_ij x_j + B_i u_i`, `y_i = C_i x_i`, and
//!   the paper's microgrid example ([`microgrid_system`]);
//! * [`design_node`] / [`design_nodes`]: the per-node high-gain design of
//!   MODEL.md §4 (`L_i`, `Pt_i^{-1}`, `g = gamma theta^{n-1}`), and
//!   [`lambda_op`] and [`theorem1_bound`] (Theorem 1's `theta_min`,
//!   `gamma_min` and the margin, MODEL.md §4);
//! * controller gains: [`decoupling_gains`] (the example's), [`truncated_lqr`]
//!   (centralized LQR truncated to the physical neighbourhoods, with its
//!   cost), [`localized_lqr`] (small Riccati problems on `k`-hop
//!   neighbourhoods).
//!
//! Every solver returns its residual and refuses with a typed
//! [`DesignError`] (never a panic or NaN) when there is no solution.
//!
//! Matrices are faer's (`MatRef` in, `Mat` out). Real Schur forms come from
//! nalgebra (faer keeps its own private).

mod control;
mod dense;
mod error;
mod highgain;
pub mod lmi;
pub mod lyapunov;
pub mod place;
pub mod riccati;
mod system;
mod theorem1;
pub mod toolbox;

// faer is the matrix type of this crate's API: re-exported so that a user
// matches its version without naming it
pub use faer;

pub use control::{decoupling_gains, dense_gain, localized_lqr, truncated_lqr, TruncationReport};
pub use dense::{eigenvalues, fro, spectral_abscissa};
pub use error::DesignError;
pub use highgain::{
    chain_gain, design_node, design_nodes, lambda_op, HighGainSettings, NodeDesign,
};
pub use lyapunov::{
    lyapunov_residual, solve_lyapunov, solve_sylvester, LyapunovInfo, LyapunovMethod,
};
pub use place::{
    check_controllable, check_observable, pbh_controllability, pbh_observability, place_observer,
    PbhReport, PlaceInfo, PBH_TOLERANCE,
};
pub use riccati::{solve_care, CareInfo, CareSettings};
pub use system::{microgrid_system, Block, BlockSystem, MicrogridParameters};
pub use theorem1::{
    lam_p1, theorem1_bound, theorem1_constants, theorem1_d, theta_min, Theorem1Bound,
    Theorem1Constants, THETA_SEARCH_MAX,
};
pub use toolbox::{
    acker, care, ctrb, dare, dlqr, dlyap, gram, lqr, lyap, obsv, place, place_with, Gramian,
    Placement, Riccati, PLACE_TOLERANCE, RESIDUAL_TOLERANCE,
};

#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;

#[cfg(doctest)]
#[doc = include_str!("../../docs/toolbox.md")]
struct ToolboxDoctests;
