//! Continuous algebraic Riccati equation and LQR.
//!
//! `A^T X + X A - X B R^{-1} B^T X + Q = 0`, stabilizing solution
//! (`A - B R^{-1} B^T X` Hurwitz).
//!
//! **Method.** The matrix sign function of the Hamiltonian
//! `H = [[A, -G], [-Q, -A^T]]`, `G = B R^{-1} B^T`, by the scaled Newton
//! iteration `Z <- (Z / c + c Z^{-1}) / 2`, `c = |det Z|^{1/2n}`; then `X`
//! from the least-squares system `[W12; W22 + I] X = -[W11 + I; W21]`
//! (`W = sign(H)`), followed by Newton–Kleinman refinement steps (each a
//! Lyapunov solve with the closed loop) while they lower the residual.
//!
//! Why: it needs neither an ordered Schur form (nalgebra has none, faer
//! keeps its Schur form private) nor a stabilizing initial gain (the
//! paper's example has `A` with eigenvalues at about 0); its cost is a few
//! dozen dense `2n x 2n` inversions, which faer runs at near-peak speed. The
//! Hamiltonian has eigenvalues on the imaginary axis exactly when no
//! stabilizing solution exists: the iteration then does not converge, and
//! the solver says so. The Newton–Kleinman steps restore full accuracy and,
//! because their Lyapunov solves use the sign method that only succeeds for
//! a Hurwitz matrix, certify that the closed loop is stable.

use faer::linalg::solvers::SolveLstsq;
use faer::{Mat, MatRef, Side};

use crate::dense::{lu_inverse, symmetrize};
use crate::error::{check_finite, check_shape, check_square};
use crate::{solve_lyapunov, spectral_abscissa, DesignError, LyapunovMethod};

/// Settings of [`solve_care`].
#[derive(Debug, Clone, PartialEq)]
pub struct CareSettings {
    /// Maximum sign iterations (default 100).
    pub max_iterations: usize,
    /// Stop when the relative change of the iterate is below this
    /// (default `1e-12`).
    pub tolerance: f64,
    /// Maximum Newton–Kleinman refinement steps (default 3).
    pub refinement_steps: usize,
    /// Compute the closed loop's spectral abscissa (for `n <= 300`, or when
    /// no refinement step certified stability; default `true`). The
    /// toolbox's [`care`](crate::care) turns it off: it computes every
    /// closed-loop pole itself.
    pub closed_loop_check: bool,
}

impl Default for CareSettings {
    fn default() -> Self {
        CareSettings {
            max_iterations: 100,
            tolerance: 1e-12,
            refinement_steps: 3,
            closed_loop_check: true,
        }
    }
}

/// Diagnostics of a Riccati solve.
#[derive(Debug, Clone, PartialEq)]
pub struct CareInfo {
    /// Sign iterations.
    pub iterations: usize,
    /// Newton–Kleinman steps accepted.
    pub refinement_steps: usize,
    /// `||A^T X + X A - X G X + Q||_F / (2 ||A||_F ||X||_F + ||X||_F^2 ||G||_F
    /// + ||Q||_F)`, `G = B R^{-1} B^T`: relative to the data, as the toolbox's
    /// [`care`](crate::care).
    pub residual: f64,
    /// Spectral abscissa of the closed loop `A - B K` (negative); computed
    /// for `n <= 300` or when no refinement step certified stability.
    pub closed_loop_abscissa: Option<f64>,
}

/// Solves the CARE for its stabilizing solution `X`.
///
/// # Errors
/// Shapes, non-finite input, `R` not symmetric positive definite
/// ([`DesignError::InvalidParameter`]);
/// [`DesignError::NoStabilizingSolution`] when the Hamiltonian has
/// eigenvalues on the imaginary axis (e.g. `(A, B)` not stabilizable or
/// `(Q, A)` with an unobservable mode on the axis).
///
/// # Example
/// ```
/// use observer_design::{solve_care, CareSettings};
/// // double integrator, Q = I, R = 1: X = [[sqrt(3), 1], [1, sqrt(3)]]
/// let a = faer::mat![[0.0, 1.0], [0.0, 0.0]];
/// let b = faer::mat![[0.0], [1.0]];
/// let q = faer::mat![[1.0, 0.0], [0.0, 1.0]];
/// let r = faer::mat![[1.0]];
/// let (x, info) = solve_care(a.as_ref(), b.as_ref(), q.as_ref(), r.as_ref(), &CareSettings::default()).unwrap();
/// assert!((x[(0, 0)] - 3f64.sqrt()).abs() < 1e-12 && (x[(0, 1)] - 1.0).abs() < 1e-12);
/// assert!(info.residual < 1e-13 && info.closed_loop_abscissa.unwrap() < 0.0);
/// ```
pub fn solve_care(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
    settings: &CareSettings,
) -> Result<(Mat<f64>, CareInfo), DesignError> {
    let n = check_square("A", a)?;
    let m = b.ncols();
    check_shape("B", b, n, m)?;
    check_shape("Q", q, n, n)?;
    check_shape("R", r, m, m)?;
    for (w, x) in [("A", a), ("B", b), ("Q", q), ("R", r)] {
        check_finite(w, x)?;
    }
    let rl = r
        .llt(Side::Lower)
        .map_err(|_| DesignError::NotPositiveDefinite { what: "R" })?;
    // G = B R^{-1} B^T
    let rinv_bt = faer::linalg::solvers::Solve::solve(&rl, b.transpose());
    let g = b * &rinv_bt;
    let mut h = Mat::<f64>::zeros(2 * n, 2 * n);
    for i in 0..n {
        for j in 0..n {
            h[(i, j)] = a[(i, j)];
            h[(i, n + j)] = -g[(i, j)];
            h[(n + i, j)] = -q[(i, j)];
            h[(n + i, n + j)] = -a[(j, i)];
        }
    }
    let (w, iterations) = sign(h, settings)?;
    // [W12; W22 + I] X = -[W11 + I; W21]
    let lhs = Mat::from_fn(2 * n, n, |i, j| {
        w[(i, n + j)] + if i == n + j { 1.0 } else { 0.0 }
    });
    let rhs = Mat::from_fn(2 * n, n, |i, j| {
        -(w[(i, j)] + if i == j { 1.0 } else { 0.0 })
    });
    let qr = lhs.col_piv_qr();
    let mut x = qr.solve_lstsq(&rhs);
    if !x.norm_l2().is_finite() {
        return Err(DesignError::NoStabilizingSolution {
            reason: "the stable invariant subspace of the Hamiltonian is not a graph [I; X]".into(),
        });
    }
    symmetrize(&mut x);
    let mut res = care_residual(a, g.as_ref(), q, x.as_ref());
    let mut steps = 0;
    let mut certified = false;
    for _ in 0..settings.refinement_steps {
        // K = R^{-1} B^T X, Acl = A - B K, Acl^T X1 + X1 Acl + Q + K^T R K = 0
        let k = &rinv_bt * &x;
        let acl = a - b * &k;
        let rhs = q + k.transpose() * r * &k;
        let Ok((mut x1, _)) = solve_lyapunov(acl.as_ref(), rhs.as_ref(), LyapunovMethod::Sign)
        else {
            break;
        };
        certified = true;
        symmetrize(&mut x1);
        let r1 = care_residual(a, g.as_ref(), q, x1.as_ref());
        if r1 < res {
            x = x1;
            res = r1;
            steps += 1;
        } else {
            break;
        }
        if res < 1e-15 {
            break;
        }
    }
    // A Newton–Kleinman step from a Hurwitz closed loop yields a Hurwitz
    // closed loop (Kleinman 1968), and the sign-method Lyapunov solve only
    // succeeds for a Hurwitz matrix: with a step taken, stability is
    // certified. Eigenvalues are computed only when small or uncertified.
    let abscissa = if settings.closed_loop_check && (!certified || n <= 300) {
        let k = &rinv_bt * &x;
        let acl = a - b * &k;
        let s = spectral_abscissa(acl.as_ref());
        if s >= 0.0 {
            return Err(DesignError::NoStabilizingSolution {
                reason: format!("the closed loop has spectral abscissa {s:.3e}"),
            });
        }
        Some(s)
    } else {
        None
    };
    Ok((
        x,
        CareInfo {
            iterations,
            refinement_steps: steps,
            residual: res,
            closed_loop_abscissa: abscissa,
        },
    ))
}

/// The relative CARE residual (see [`CareInfo::residual`]).
fn care_residual(
    a: MatRef<'_, f64>,
    g: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    x: MatRef<'_, f64>,
) -> f64 {
    let lin = a.transpose() * x + x * a;
    let r = &lin - x * g * x + q;
    let xn = x.norm_l2();
    let den = 2.0 * a.norm_l2() * xn + xn * xn * g.norm_l2() + q.norm_l2();
    r.norm_l2() / den.max(f64::MIN_POSITIVE)
}

/// Scaled Newton iteration for the matrix sign function.
fn sign(mut z: Mat<f64>, s: &CareSettings) -> Result<(Mat<f64>, usize), DesignError> {
    let n2 = z.nrows();
    let mut last = f64::INFINITY;
    for it in 1..=s.max_iterations {
        let (inv, udiag) = lu_inverse(z.as_ref());
        if udiag.contains(&0.0) {
            return Err(DesignError::NoStabilizingSolution {
                reason: "the Hamiltonian is singular (an eigenvalue at 0)".into(),
            });
        }
        let c = if last > 1e-2 {
            let log_det: f64 = udiag.iter().map(|d| d.abs().ln()).sum();
            (log_det / n2 as f64).exp()
        } else {
            1.0
        };
        let next = (&z * (1.0 / c) + &inv * c) * 0.5;
        let change = (&next - &z).norm_l2() / next.norm_l2();
        z = next;
        if !change.is_finite() {
            break;
        }
        // once unscaled the convergence is quadratic: a change of d leaves an
        // error of order d^2, and the Newton–Kleinman steps polish the rest
        if change < s.tolerance
            || (c.to_bits() == 1f64.to_bits() && change < 1e-8)
            || (change < 1e-9 && change > 0.5 * last)
        {
            return Ok((z, it));
        }
        last = change;
    }
    Err(DesignError::NoStabilizingSolution {
        reason: format!(
            "the sign iteration of the Hamiltonian did not converge (last change {last:.2e}): it has eigenvalues on or near the imaginary axis"
        ),
    })
}

/// The LQR gain `K = R^{-1} B^T X` of [`solve_care`], with `X` and the
/// solve's diagnostics, without the toolbox's pole computation (the
/// truncated LQR uses it on thousands of states).
pub(crate) fn lqr_engine(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
) -> Result<(Mat<f64>, Mat<f64>, CareInfo), DesignError> {
    let (x, info) = solve_care(a, b, q, r, &CareSettings::default())?;
    let rl = r
        .llt(Side::Lower)
        .map_err(|_| DesignError::NotPositiveDefinite { what: "R" })?;
    let k = faer::linalg::solvers::Solve::solve(&rl, b.transpose() * &x);
    Ok((k, x, info))
}
