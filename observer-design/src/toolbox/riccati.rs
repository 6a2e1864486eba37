//! python-control's `care`, `dare`, `lqr` and `dlqr`.

use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef, Side};

use super::lyap::relative;
use super::{accept, check_symmetric, dlyap};
use crate::dense::{eigenvalues, fmt_complex, symmetrize};
use crate::error::{check_finite, check_shape, check_square};
use crate::place::{pbh_controllability, pbh_observability, PBH_TOLERANCE};
use crate::riccati::{solve_care, CareSettings};
use crate::DesignError;

/// The stabilizing solution of an algebraic Riccati equation and its gain.
#[derive(Debug, Clone, PartialEq)]
pub struct Riccati {
    /// The symmetric stabilizing solution `X` (python-control's `X` / `S`).
    pub x: Mat<f64>,
    /// The gain `K` (m x n) of `u = −K x` (python-control's `G` / `K`).
    pub k: Mat<f64>,
    /// The closed-loop poles `eig(A − BK)` as `(re, im)` (python-control's
    /// `L` / `E`): all in the open left half-plane (continuous) or the open
    /// unit disc (discrete).
    pub poles: Vec<(f64, f64)>,
    /// The equation's residual relative to the data, as documented with
    /// [`care`] and [`dare`].
    pub residual: f64,
}

/// Solves the continuous-time algebraic Riccati equation
/// `AᵀX + XA − XBR⁻¹BᵀX + Q = 0` for its stabilizing solution, with
/// `K = R⁻¹BᵀX` (python-control's `X, L, G = care(A, B, Q, R)`).
///
/// **Method.** [`solve_care`]: the scaled sign iteration of the
/// Hamiltonian, then Newton–Kleinman refinement.
///
/// **Check.** `||AᵀX + XA − XGX + Q|| / (2||A|| ||X|| + ||X||² ||G|| + ||Q||)`,
/// `G = BR⁻¹Bᵀ`, at most [`RESIDUAL_TOLERANCE`](super::RESIDUAL_TOLERANCE),
/// and every pole of `A − BK` in the open left half-plane.
///
/// # Errors
/// Shapes, non-finite input, [`DesignError::NotSymmetric`] (`Q`, `R`),
/// [`DesignError::NotPositiveDefinite`] (`R`);
/// [`DesignError::Uncontrollable`] with property "stabilizable" naming
/// the mode of `A` that no input reaches; otherwise
/// [`DesignError::NoStabilizingSolution`]; [`DesignError::Residual`].
///
/// # Example
/// ```
/// // double integrator, Q = I, R = 1: X = [[sqrt(3), 1], [1, sqrt(3)]]
/// let a = faer::mat![[0.0, 1.0], [0.0, 0.0]];
/// let b = faer::mat![[0.0], [1.0]];
/// let q = faer::mat![[1.0, 0.0], [0.0, 1.0]];
/// let r = faer::mat![[1.0]];
/// let s = observer_design::care(a.as_ref(), b.as_ref(), q.as_ref(), r.as_ref()).unwrap();
/// assert!((s.x[(0, 0)] - 3f64.sqrt()).abs() < 1e-12);
/// assert!((s.k[(0, 1)] - 3f64.sqrt()).abs() < 1e-12);
/// assert!(s.poles.iter().all(|p| p.0 < 0.0));
/// ```
pub fn care(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
) -> Result<Riccati, DesignError> {
    let rl = check_riccati(a, b, q, r)?;
    // the engine's residual is the one documented here; the poles are
    // computed below, so the engine's own eigenvalue check is skipped
    let settings = CareSettings {
        closed_loop_check: false,
        ..CareSettings::default()
    };
    let (x, info) = solve_care(a, b, q, r, &settings).map_err(|e| diagnose(a, b, q, false, e))?;
    let k = rl.solve(b.transpose() * &x);
    let poles = stable_poles(a, b, k.as_ref(), false)?;
    let residual = accept("care", info.residual)?;
    Ok(Riccati {
        x,
        k,
        poles,
        residual,
    })
}

/// Linear-quadratic regulator: the gain `K` of `u = −K x` minimising
/// `∫ xᵀQx + uᵀRu` for `x' = Ax + Bu` (python-control's
/// `K, S, E = lqr(A, B, Q, R)`; no cross term `N`). The same solve and
/// checks as [`care`].
///
/// # Errors
/// As [`care`].
///
/// # Example
/// ```
/// let a = faer::mat![[0.0, 1.0], [0.0, 0.0]];
/// let b = faer::mat![[0.0], [1.0]];
/// let q = faer::mat![[1.0, 0.0], [0.0, 1.0]];
/// let r = faer::mat![[1.0]];
/// let s = observer_design::lqr(a.as_ref(), b.as_ref(), q.as_ref(), r.as_ref()).unwrap();
/// assert!((s.k[(0, 0)] - 1.0).abs() < 1e-12 && (s.k[(0, 1)] - 3f64.sqrt()).abs() < 1e-12);
/// ```
pub fn lqr(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
) -> Result<Riccati, DesignError> {
    care(a, b, q, r)
}

/// Solves the discrete-time algebraic Riccati equation
/// `AᵀXA − X − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q = 0` for its stabilizing
/// solution, with `K = (R + BᵀXB)⁻¹BᵀXA` (python-control's
/// `X, L, G = dare(A, B, Q, R)`).
///
/// **Method.** The structure-preserving doubling algorithm (Chu, Fan and
/// Lin 2005) on `X = AᵀX(I + GX)⁻¹A + Q`, `G = BR⁻¹Bᵀ`:
/// `W = I + G_k H_k`, `A_{k+1} = A_k W⁻¹ A_k`,
/// `G_{k+1} = G_k + A_k W⁻¹ G_k A_kᵀ`, `H_{k+1} = H_k + A_kᵀ H_k W⁻¹ A_k`,
/// from `A_0 = A`, `G_0 = G`, `H_0 = Q`; `H_k → X` quadratically. Only
/// LU solves and products (`W` is always invertible: `GH` has non-negative
/// eigenvalues), no ordered Schur form of the `2n + m` pencil that scipy
/// reduces. Newton (Hewer) steps, each a [`dlyap`] with the closed loop,
/// polish the result while they lower the residual.
///
/// **Check.** `||AᵀXA − X − AᵀXB K + Q|| / (||A||² ||X|| + ||X|| +
/// ||AᵀXB K|| + ||Q||)` at most
/// [`RESIDUAL_TOLERANCE`](super::RESIDUAL_TOLERANCE), and every pole of
/// `A − BK` inside the open unit disc.
///
/// # Errors
/// As [`care`], with stabilizability in the discrete sense (modes with
/// `|lambda| >= 1`).
///
/// # Example
/// ```
/// // x+ = 2x + u, Q = R = 1: X = 2 + sqrt(5)
/// let a = faer::mat![[2.0]];
/// let b = faer::mat![[1.0]];
/// let one = faer::mat![[1.0]];
/// let s = observer_design::dare(a.as_ref(), b.as_ref(), one.as_ref(), one.as_ref()).unwrap();
/// assert!((s.x[(0, 0)] - (2.0 + 5f64.sqrt())).abs() < 1e-12);
/// assert!(s.poles[0].0.abs() < 1.0);
/// ```
pub fn dare(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
) -> Result<Riccati, DesignError> {
    let rl = check_riccati(a, b, q, r)?;
    let g = b * rl.solve(b.transpose());
    let mut x = sda(a, g.as_ref(), q).map_err(|e| diagnose(a, b, q, true, e))?;
    let mut eval = dare_eval(a, b, q, r, x.as_ref())?;
    for _ in 0..3 {
        if eval.residual <= 1e-14 {
            break;
        }
        // Hewer: Acl^T X1 Acl - X1 + Q + K^T R K = 0
        let acl = a - b * &eval.k;
        let rhs = q + eval.k.transpose() * r * &eval.k;
        let Ok(mut x1) = dlyap(acl.transpose(), rhs.as_ref()) else {
            break;
        };
        symmetrize(&mut x1);
        let e1 = dare_eval(a, b, q, r, x1.as_ref())?;
        if e1.residual >= eval.residual {
            break;
        }
        x = x1;
        eval = e1;
    }
    let residual = accept("dare", eval.residual)?;
    let poles = stable_poles(a, b, eval.k.as_ref(), true)?;
    Ok(Riccati {
        x,
        k: eval.k,
        poles,
        residual,
    })
}

/// Discrete-time linear-quadratic regulator: the gain `K` of `u[k] = −K x[k]`
/// minimising `Σ xᵀQx + uᵀRu` for `x[k+1] = Ax[k] + Bu[k]` (python-control's
/// `K, S, E = dlqr(A, B, Q, R)`). The same solve and checks as [`dare`].
///
/// # Errors
/// As [`dare`].
///
/// # Example
/// ```
/// let a = faer::mat![[2.0]];
/// let b = faer::mat![[1.0]];
/// let one = faer::mat![[1.0]];
/// let s = observer_design::dlqr(a.as_ref(), b.as_ref(), one.as_ref(), one.as_ref()).unwrap();
/// let x = 2.0 + 5f64.sqrt();
/// assert!((s.k[(0, 0)] - 2.0 * x / (1.0 + x)).abs() < 1e-12);
/// ```
pub fn dlqr(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
) -> Result<Riccati, DesignError> {
    dare(a, b, q, r)
}

/// Shapes, finiteness, symmetry of `Q` and `R`, and `R > 0`; the Cholesky
/// factor of `R`.
fn check_riccati(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
) -> Result<faer::linalg::solvers::Llt<f64>, DesignError> {
    let n = check_square("A", a)?;
    let m = b.ncols();
    check_shape("B", b, n, m)?;
    check_shape("Q", q, n, n)?;
    check_shape("R", r, m, m)?;
    for (w, x) in [("A", a), ("B", b), ("Q", q), ("R", r)] {
        check_finite(w, x)?;
    }
    check_symmetric("Q", q)?;
    check_symmetric("R", r)?;
    r.llt(Side::Lower)
        .map_err(|_| DesignError::NotPositiveDefinite { what: "R" })
}

/// The structure-preserving doubling iteration for `H_k → X` (see [`dare`]).
fn sda(
    a: MatRef<'_, f64>,
    g: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
) -> Result<Mat<f64>, DesignError> {
    const MAX_IT: usize = 100;
    let n = a.nrows();
    let (mut ak, mut gk, mut hk) = (a.to_owned(), g.to_owned(), q.to_owned());
    let mut last = f64::INFINITY;
    for it in 1..=MAX_IT {
        let mut w = &gk * &hk;
        for i in 0..n {
            w[(i, i)] += 1.0;
        }
        let lu = w.partial_piv_lu();
        let v1 = lu.solve(&ak); // W^-1 A_k
        let v2 = lu.solve(&gk); // W^-1 G_k
        let a_next = &ak * &v1;
        let mut g_next = &gk + &ak * &v2 * ak.transpose();
        let mut h_next = &hk + ak.transpose() * &hk * &v1;
        symmetrize(&mut g_next);
        symmetrize(&mut h_next);
        let hn = h_next.norm_l2();
        let change = (&h_next - &hk).norm_l2() / hn.max(f64::MIN_POSITIVE);
        if !hn.is_finite() || !change.is_finite() {
            return Err(DesignError::NoStabilizingSolution {
                reason: format!("the doubling iteration diverged at step {it}"),
            });
        }
        ak = a_next;
        gk = g_next;
        hk = h_next;
        // quadratic convergence: a change of d leaves an error of order d^2;
        // the Hewer steps polish what is left
        if change < 1e-15 || (change < 1e-9 && change > 0.5 * last) || change == 0.0 {
            return Ok(hk);
        }
        last = change;
    }
    Err(DesignError::NoStabilizingSolution {
        reason: format!(
            "the doubling iteration did not converge in {MAX_IT} steps (last change {last:.2e}): the symplectic pencil has eigenvalues on or near the unit circle"
        ),
    })
}

struct DareEval {
    k: Mat<f64>,
    residual: f64,
}

/// `K = (R + BᵀXB)⁻¹BᵀXA` and the relative residual of [`dare`].
fn dare_eval(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
    x: MatRef<'_, f64>,
) -> Result<DareEval, DesignError> {
    let xb = x * b;
    let s = r + b.transpose() * &xb;
    let sl = s
        .llt(Side::Lower)
        .map_err(|_| DesignError::NoStabilizingSolution {
            reason: "R + BᵀXB is not positive definite".into(),
        })?;
    let k = sl.solve(xb.transpose() * a);
    let ax = a.transpose() * x;
    let corr = (a.transpose() * &xb) * &k;
    let res = &ax * a - x - &corr + q;
    let an = a.norm_l2();
    let xn = x.norm_l2();
    let den = an * an * xn + xn + corr.norm_l2() + q.norm_l2();
    Ok(DareEval {
        k,
        residual: relative(res.norm_l2(), den),
    })
}

/// `eig(A − BK)`, all of which must be stable.
fn stable_poles(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    k: MatRef<'_, f64>,
    discrete: bool,
) -> Result<Vec<(f64, f64)>, DesignError> {
    let acl = a - b * k;
    let poles = eigenvalues(acl.as_ref());
    let bad = poles.iter().find(|&&(re, im)| {
        if discrete {
            re.hypot(im) >= 1.0
        } else {
            re >= 0.0
        }
    });
    if let Some(&(re, im)) = bad {
        return Err(DesignError::NoStabilizingSolution {
            reason: format!(
                "the closed loop A − BK has the pole {} outside the stability region",
                fmt_complex(re, im)
            ),
        });
    }
    Ok(poles)
}

/// Turns a failed solve into the reason a user can act on: an unstable mode
/// no input reaches (not stabilizable), or a mode on the stability boundary
/// that `Q` does not see.
fn diagnose(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    discrete: bool,
    e: DesignError,
) -> DesignError {
    let unstable = |re: f64, im: f64| {
        if discrete {
            re.hypot(im) >= 1.0 - 1e-9
        } else {
            re >= -1e-9 * a.norm_l2().max(1.0)
        }
    };
    let ctrl = pbh_controllability(a, b, PBH_TOLERANCE);
    if let Some(m) = ctrl.failing().into_iter().find(|m| unstable(m.0, m.1)) {
        return DesignError::Uncontrollable {
            property: "stabilizable",
            mode: fmt_complex(m.0, m.1),
            margin: m.2,
        };
    }
    let on_boundary = |re: f64, im: f64| {
        if discrete {
            (re.hypot(im) - 1.0).abs() <= 1e-9
        } else {
            re.abs() <= 1e-9 * a.norm_l2().max(1.0)
        }
    };
    let obs = pbh_observability(a, q, PBH_TOLERANCE);
    if let Some(m) = obs.failing().into_iter().find(|m| on_boundary(m.0, m.1)) {
        return DesignError::NoStabilizingSolution {
            reason: format!(
                "Q does not see the mode {} on the stability boundary ((Q, A) is not detectable)",
                fmt_complex(m.0, m.1)
            ),
        };
    }
    e
}
