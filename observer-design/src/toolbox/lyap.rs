//! python-control's `lyap` and `dlyap`.

use faer::{Mat, MatRef};

use super::{accept, check_symmetric};
use crate::dense::{eigenvalues, fmt_complex, lu_inverse, symmetrize};
use crate::error::{check_finite, check_shape, check_square};
use crate::lyapunov::{solve_lyapunov, LyapunovMethod};
use crate::DesignError;

/// Solves `A X + X Aᵀ + Q = 0` (python-control's `lyap(A, Q)`).
///
/// **Method.** [`solve_lyapunov`] on `Aᵀ`: the scaled sign iteration for a
/// Hurwitz `A` of order 48 and more (inverses and products only), else
/// Bartels–Stewart on the real Schur form.
///
/// **Check.** `||A X + X Aᵀ + Q|| / (2 ||A|| ||X|| + ||Q||)` must be at
/// most [`RESIDUAL_TOLERANCE`](super::RESIDUAL_TOLERANCE).
///
/// # Errors
/// [`DesignError::Shape`], [`DesignError::NonFinite`];
/// [`DesignError::SingularOperator`] when two eigenvalues of `A` sum to
/// zero (no unique solution); [`DesignError::Residual`].
///
/// # Example
/// ```
/// let a = faer::mat![[-1.0, 2.0], [0.0, -3.0]];
/// let q = faer::mat![[1.0, 0.0], [0.0, 1.0]];
/// let x = observer_design::lyap(a.as_ref(), q.as_ref()).unwrap();
/// assert!((&a * &x + &x * a.transpose() + &q).norm_l2() < 1e-14);
/// ```
pub fn lyap(a: MatRef<'_, f64>, q: MatRef<'_, f64>) -> Result<Mat<f64>, DesignError> {
    let n = check_square("A", a)?;
    check_shape("Q", q, n, n)?;
    check_finite("A", a)?;
    check_finite("Q", q)?;
    let (x, info) = solve_lyapunov(a.transpose(), q, LyapunovMethod::Auto)?;
    // the engine reports ||R|| / ||Q|| (||R|| when Q = 0) for the same R
    let qn = q.norm_l2();
    let r = if qn > 0.0 {
        info.residual * qn
    } else {
        info.residual
    };
    accept("lyap", relative(r, 2.0 * a.norm_l2() * x.norm_l2() + qn))?;
    Ok(x)
}

/// Solves `A X Aᵀ − X + Q = 0` (python-control's `dlyap(A, Q)`).
///
/// **Method.** For a Schur-stable `A`, the squared Smith iteration (three
/// matrix products per step, a dozen steps), accepted when its residual
/// is below 1e-14; otherwise, and for every other `A`, the bilinear
/// transformation (scipy's method for n > 10):
/// with `M = (A + I)⁻¹`, `X` solves the continuous equation
/// `Ac X + X Acᵀ + 2 M Q Mᵀ = 0`, `Ac = M (A − I) = I − 2M`, for which
/// [`lyap`]'s engine is used (the sign iteration when `A` is Schur
/// stable, since then `Ac` is Hurwitz). `A + I` is singular only when −1 is
/// an eigenvalue of `A`, and then `(−1)(−1) = 1` makes the equation
/// singular anyway. One step of iterative refinement (the same solve with
/// the residual as right-hand side) follows when the residual is above
/// 1e-14.
///
/// **Check.** `||A X Aᵀ − X + Q|| / (||A||² ||X|| + ||X|| + ||Q||)` must be
/// at most [`RESIDUAL_TOLERANCE`](super::RESIDUAL_TOLERANCE).
///
/// # Errors
/// [`DesignError::Shape`], [`DesignError::NonFinite`];
/// [`DesignError::SingularOperator`] when two eigenvalues of `A` have
/// product 1; [`DesignError::Residual`].
///
/// # Example
/// ```
/// let a = faer::mat![[0.5, 0.2], [0.0, -0.3]];
/// let q = faer::mat![[1.0, 0.0], [0.0, 2.0]];
/// let x = observer_design::dlyap(a.as_ref(), q.as_ref()).unwrap();
/// assert!((&a * &x * a.transpose() - &x + &q).norm_l2() < 1e-14);
/// ```
pub fn dlyap(a: MatRef<'_, f64>, q: MatRef<'_, f64>) -> Result<Mat<f64>, DesignError> {
    let n = check_square("A", a)?;
    check_shape("Q", q, n, n)?;
    check_finite("A", a)?;
    check_finite("Q", q)?;
    let symmetric = check_symmetric("Q", q).is_ok();
    if let Some(mut x) = smith(a, q) {
        if symmetric {
            symmetrize(&mut x);
        }
        let res = dlyap_residual(a, q, x.as_ref());
        if res.0 <= 1e-14 {
            return Ok(x);
        }
    }
    bilinear(a, q)
}

/// Squared Smith iteration `X <- X + A_k X A_kᵀ`, `A_{k+1} = A_k²` from
/// `X = Q`, `A_0 = A`: after `k` steps `X = sum_{j < 2^k} A^j Q Aʲᵀ`. Three
/// products per step and no factorization; it converges exactly when `A`
/// is Schur stable, in `log2(log eps / log rho)` steps (9 at `rho = 0.9`,
/// 15 at 0.999). `None` when it does not (then the bilinear method,
/// which handles every `A`, takes over).
fn smith(a: MatRef<'_, f64>, q: MatRef<'_, f64>) -> Option<Mat<f64>> {
    const MAX_STEPS: usize = 50;
    let mut ak = a.to_owned();
    let mut x = q.to_owned();
    for _ in 0..MAX_STEPS {
        let d = &ak * (&x * ak.transpose());
        x += &d;
        let (dn, xn) = (d.norm_l2(), x.norm_l2());
        if !xn.is_finite() {
            return None;
        }
        if dn <= 1e-17 * xn || xn == 0.0 {
            return Some(x);
        }
        ak = &ak * &ak;
        let an = ak.norm_l2();
        if an.is_nan() || an >= 1e100 {
            return None;
        }
    }
    None
}

/// `dlyap` by the bilinear transformation (see [`dlyap`]).
fn bilinear(a: MatRef<'_, f64>, q: MatRef<'_, f64>) -> Result<Mat<f64>, DesignError> {
    let n = a.nrows();
    let mut ap = a.to_owned();
    for i in 0..n {
        ap[(i, i)] += 1.0;
    }
    let (m, udiag) = lu_inverse(ap.as_ref());
    if udiag.contains(&0.0) || !m.norm_l2().is_finite() {
        return Err(product_one_error(a));
    }
    // Ac = I - 2M; the engine solves Acᵀᵀ X + X Acᵀ + Qc = 0 given Acᵀ
    let mut act = m.transpose() * -2.0;
    for i in 0..n {
        act[(i, i)] += 1.0;
    }
    let solve = |rhs: MatRef<'_, f64>| -> Result<Mat<f64>, DesignError> {
        let qc = (&m * rhs * m.transpose()) * 2.0;
        match solve_lyapunov(act.as_ref(), qc.as_ref(), LyapunovMethod::Auto) {
            Ok((x, _)) => Ok(x),
            Err(DesignError::SingularOperator { .. }) => Err(product_one_error(a)),
            Err(e) => Err(e),
        }
    };
    let mut x = solve(q)?;
    let mut res = dlyap_residual(a, q, x.as_ref());
    if res.0 > 1e-14 {
        if let Ok(dx) = solve(res.1.as_ref()) {
            let x1 = &x + dx;
            let r1 = dlyap_residual(a, q, x1.as_ref());
            if r1.0 < res.0 {
                x = x1;
                res = r1;
            }
        }
    }
    accept("dlyap", res.0)?;
    Ok(x)
}

/// The relative residual of `dlyap` and the residual matrix itself.
fn dlyap_residual(a: MatRef<'_, f64>, q: MatRef<'_, f64>, x: MatRef<'_, f64>) -> (f64, Mat<f64>) {
    let r = a * x * a.transpose() - x + q;
    let an = a.norm_l2();
    let xn = x.norm_l2();
    (relative(r.norm_l2(), an * an * xn + xn + q.norm_l2()), r)
}

/// `num / den`, `num` itself when `den` is zero (the all-zero problem).
pub(crate) fn relative(num: f64, den: f64) -> f64 {
    if den > 0.0 {
        num / den
    } else {
        num
    }
}

/// The singular-operator error of `dlyap`, naming two eigenvalues of `A`
/// whose product is (nearest to) 1.
fn product_one_error(a: MatRef<'_, f64>) -> DesignError {
    let ev = eigenvalues(a);
    let mut best = (f64::INFINITY, (0.0, 0.0), (0.0, 0.0));
    for &(ar, ai) in &ev {
        for &(br, bi) in &ev {
            // |lambda_i lambda_j - 1|
            let d = (ar * br - ai * bi - 1.0).hypot(ar * bi + ai * br);
            if d < best.0 {
                best = (d, (ar, ai), (br, bi));
            }
        }
    }
    DesignError::SingularOperator {
        lambda_a: fmt_complex(best.1 .0, best.1 .1),
        lambda_b: fmt_complex(best.2 .0, best.2 .1),
        relation: "have product (nearly) 1",
    }
}
