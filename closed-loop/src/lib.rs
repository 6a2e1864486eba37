//! Closed-loop assembly and simulation of the cover-based distributed
//! observer (the command-line program is the crate `cbdo`).
//!
//! * [`adaptive`]: the adaptive coupling of MODEL.md §4a (gains as extra
//!   states);
//! * [`assembly`]: the closed loop of MODEL.md §4–6 (plant plus every
//!   estimate `x^_li^(p)`) as `z' = M z + G sat_M(F z)` with sparse `M`,
//!   `F`, `G`; the state layout is documented there;
//! * [`integrate`]: the [`Integrator`](integrate::Integrator) seam, a
//!   variable-order BDF with error control and a sparse LU, and RK4 for
//!   validation;
//! * [`simulate`]: runs, sampled outputs, the performance index `I_x` and
//!   divergence detection;
//! * [`memory`]: transparent huge pages for a program's heap;
//! * [`wide`]: the hot loops also compiled with AVX2, chosen at run time
//!   (the same bits);
//! * `plot` and `netplot` (feature `plot`): figures of runs, and drawings
//!   of the networks with the cover sets.

pub mod adaptive;
pub mod assembly;
mod block_lu;
pub mod design_file;
pub mod expo;
pub mod integrate;
pub mod memory;
#[cfg(feature = "plot")]
pub mod netplot;
pub mod output;
#[cfg(feature = "plot")]
pub mod plot;
#[cfg(feature = "plot")]
pub mod report;
pub mod scenario;
pub mod simulate;
pub mod team;
pub mod wide;

#[cfg(doctest)]
#[doc = include_str!("../../README.md")]
struct ReadmeDoctests;

#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct CrateReadmeDoctests;
