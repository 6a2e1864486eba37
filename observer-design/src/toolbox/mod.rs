//! The control toolbox, with python-control's names and conventions.
//!
//! | python-control | here | solves / returns |
//! |---|---|---|
//! | `lyap(A, Q)` | [`lyap`] | `A X + X Aᵀ + Q = 0` |
//! | `dlyap(A, Q)` | [`dlyap`] | `A X Aᵀ − X + Q = 0` |
//! | `care(A, B, Q, R)` | [`care`] | `AᵀX + XA − XBR⁻¹BᵀX + Q = 0`, `K = R⁻¹BᵀX` |
//! | `dare(A, B, Q, R)` | [`dare`] | `AᵀXA − X − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q = 0`, `K = (R + BᵀXB)⁻¹BᵀXA` |
//! | `lqr`, `dlqr` | [`lqr`], [`dlqr`] | the same gains, `u = −K x` |
//! | `place(A, B, p)` | [`place`], [`place_with`] | `K` with `eig(A − BK) = p` |
//! | `acker(A, B, p)` | [`acker`] | single input, Ackermann's formula |
//! | `ctrb`, `obsv`, `gram` | [`ctrb`], [`obsv`], [`gram`] | as python-control |
//!
//! Poles are `(re, im)` pairs; a complex pole must come with its conjugate.
//!
//! **No wrong answer is returned.** Every solver checks its answer before
//! returning it:
//!
//! * the equation's residual relative to the data (the sum of the norms of
//!   the equation's terms, each documented with its function) must be at
//!   most [`RESIDUAL_TOLERANCE`], else [`DesignError::Residual`];
//! * the Riccati solvers compute the closed-loop poles and return
//!   [`DesignError::NoStabilizingSolution`] unless all are stable;
//! * [`place`] computes the achieved poles and returns
//!   [`DesignError::PolesMissed`] (with the achieved poles and the
//!   eigenvector conditioning) when they miss by more than
//!   [`PLACE_TOLERANCE`].
//!
//! All norms are Frobenius norms.

mod lyap;
mod place;
mod riccati;

use faer::{Mat, MatRef};

pub use lyap::{dlyap, lyap};
pub use place::{acker, place, place_with, Placement, PLACE_TOLERANCE};
pub use riccati::{care, dare, dlqr, lqr, Riccati};

use crate::dense::{eigenvalues, fmt_complex};
use crate::error::{check_finite, check_shape, check_square};
use crate::DesignError;

/// The largest residual, relative to the data, that a solver returns.
///
/// `1e-8`: far above rounding for every well-posed problem (the fixtures
/// at n = 200 reach 1e-15 to 1e-13), far below any error that would
/// matter in a design. A larger residual means the answer cannot be
/// trusted to eight digits, and it is refused.
pub const RESIDUAL_TOLERANCE: f64 = 1e-8;

/// Which Gramian [`gram`] computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gramian {
    /// `A Wc + Wc Aᵀ + B Bᵀ = 0` (the second argument is `B`, n x m).
    Controllability,
    /// `Aᵀ Wo + Wo A + Cᵀ C = 0` (the second argument is `C`, p x n).
    Observability,
}

/// The controllability matrix `[B, AB, ..., A^{n-1}B]` (n x nm).
///
/// # Errors
/// Shapes, non-finite input.
///
/// # Example
/// ```
/// let a = faer::mat![[0.0, 1.0], [0.0, 0.0]];
/// let b = faer::mat![[0.0], [1.0]];
/// let c = observer_design::ctrb(a.as_ref(), b.as_ref()).unwrap();
/// assert_eq!(c, faer::mat![[0.0, 1.0], [1.0, 0.0]]);
/// ```
pub fn ctrb(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Result<Mat<f64>, DesignError> {
    let n = check_square("A", a)?;
    check_shape("B", b, n, b.ncols())?;
    check_finite("A", a)?;
    check_finite("B", b)?;
    let m = b.ncols();
    let mut out = Mat::<f64>::zeros(n, n * m);
    let mut block = b.to_owned();
    for k in 0..n {
        out.as_mut().submatrix_mut(0, k * m, n, m).copy_from(&block);
        if k + 1 < n {
            block = a * &block;
        }
    }
    Ok(out)
}

/// The observability matrix `[C; CA; ...; CA^{n-1}]` (np x n).
///
/// # Errors
/// Shapes, non-finite input.
///
/// # Example
/// ```
/// let a = faer::mat![[0.0, 1.0], [0.0, 0.0]];
/// let c = faer::mat![[1.0, 0.0]];
/// let o = observer_design::obsv(a.as_ref(), c.as_ref()).unwrap();
/// assert_eq!(o, faer::mat![[1.0, 0.0], [0.0, 1.0]]);
/// ```
pub fn obsv(a: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Result<Mat<f64>, DesignError> {
    check_square("A", a)?;
    check_shape("C", c, c.nrows(), a.nrows())?;
    Ok(ctrb(a.transpose(), c.transpose())
        .map_err(rename_b_to_c)?
        .transpose()
        .to_owned())
}

fn rename_b_to_c(e: DesignError) -> DesignError {
    match e {
        DesignError::NonFinite { what: "B" } => DesignError::NonFinite { what: "C" },
        e => e,
    }
}

/// The infinite-horizon Gramian of a Hurwitz `A` (python-control's
/// `gram(sys, 'c')` / `gram(sys, 'o')`): see [`Gramian`] for the equations.
/// For a discrete-time system use [`dlyap`] with `B Bᵀ` (or `Cᵀ C`).
///
/// # Errors
/// Shapes, non-finite input; [`DesignError::Unstable`] when `A` is not
/// Hurwitz (the integral does not converge); the errors of [`lyap`].
///
/// # Example
/// ```
/// use observer_design::{gram, Gramian};
/// // x' = -x + u: Wc = 1/2
/// let a = faer::mat![[-1.0]];
/// let b = faer::mat![[1.0]];
/// let w = gram(a.as_ref(), b.as_ref(), Gramian::Controllability).unwrap();
/// assert!((w[(0, 0)] - 0.5).abs() < 1e-15);
/// ```
pub fn gram(
    a: MatRef<'_, f64>,
    bc: MatRef<'_, f64>,
    kind: Gramian,
) -> Result<Mat<f64>, DesignError> {
    let n = check_square("A", a)?;
    check_finite("A", a)?;
    let q = match kind {
        Gramian::Controllability => {
            check_shape("B", bc, n, bc.ncols())?;
            check_finite("B", bc)?;
            bc * bc.transpose()
        }
        Gramian::Observability => {
            check_shape("C", bc, bc.nrows(), n)?;
            check_finite("C", bc)?;
            bc.transpose() * bc
        }
    };
    if let Some(mode) = unstable_mode(a, false) {
        return Err(DesignError::Unstable {
            what: "A",
            kind: "Hurwitz",
            mode,
        });
    }
    match kind {
        Gramian::Controllability => lyap(a, q.as_ref()),
        Gramian::Observability => lyap(a.transpose(), q.as_ref()),
    }
}

/// The first eigenvalue of `a` outside the open stability region (the left
/// half-plane, or the unit disc when `discrete`), as text.
pub(crate) fn unstable_mode(a: MatRef<'_, f64>, discrete: bool) -> Option<String> {
    eigenvalues(a)
        .into_iter()
        .find(|&(re, im)| {
            if discrete {
                re.hypot(im) >= 1.0
            } else {
                re >= 0.0
            }
        })
        .map(|(re, im)| fmt_complex(re, im))
}

/// `Ok(residual)` when it meets [`RESIDUAL_TOLERANCE`], else the error.
pub(crate) fn accept(what: &'static str, residual: f64) -> Result<f64, DesignError> {
    if residual <= RESIDUAL_TOLERANCE {
        Ok(residual)
    } else {
        Err(DesignError::Residual {
            what,
            residual,
            tolerance: RESIDUAL_TOLERANCE,
        })
    }
}

/// Refuses a matrix that is not symmetric to rounding.
pub(crate) fn check_symmetric(what: &'static str, m: MatRef<'_, f64>) -> Result<(), DesignError> {
    let n = m.nrows();
    let norm = m.norm_l2();
    let mut worst = 0.0f64;
    for j in 0..n {
        for i in 0..j {
            worst = worst.max((m[(i, j)] - m[(j, i)]).abs());
        }
    }
    let asymmetry = if norm > 0.0 { worst / norm } else { 0.0 };
    if asymmetry > 1e-12 {
        return Err(DesignError::NotSymmetric { what, asymmetry });
    }
    Ok(())
}
