//! Continuous Lyapunov and Sylvester equations.
//!
//! * [`solve_lyapunov`]: `A^T X + X A + Q = 0`;
//! * [`solve_sylvester`]: `A X + X B = C`.
//!
//! Two methods:
//!
//! * **Bartels–Stewart** on the real Schur forms (nalgebra's Francis QR):
//!   works for every `A` whose operator is non-singular
//!   (`lambda_i + lambda_j != 0`), `O(n^3)`;
//! * **matrix sign function** (scaled Newton iteration on
//!   `[[A^T, Q], [0, -A]]`, whose sign is `[[-I, 2X], [0, I]]` when `A` is
//!   Hurwitz): only LU inverses and products, which faer runs at near-peak
//!   speed. It needs a Hurwitz `A`; [`LyapunovMethod::Auto`] tries it first
//!   for large problems and falls back to Bartels–Stewart if the iteration
//!   shows that `A` is not Hurwitz.
//!
//! Every solve returns the residual `||A^T X + X A + Q||_F / ||Q||_F`.

use faer::{Mat, MatRef};

use crate::dense::{fmt_complex, from_na, lu_inverse, symmetrize, to_na};
use crate::error::{check_finite, check_shape, check_square};
use crate::DesignError;

/// Which algorithm to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LyapunovMethod {
    /// Sign function for `n >= 48` when `A` is Hurwitz, else Bartels–Stewart.
    #[default]
    Auto,
    /// Bartels–Stewart on the real Schur form.
    BartelsStewart,
    /// Matrix sign function (needs a Hurwitz `A`).
    Sign,
}

/// Diagnostics of a Lyapunov or Sylvester solve.
#[derive(Debug, Clone, PartialEq)]
pub struct LyapunovInfo {
    /// The method that produced the answer.
    pub method: LyapunovMethod,
    /// `||residual||_F / ||right-hand side||_F` (absolute if it is zero).
    pub residual: f64,
    /// Sign-function iterations (0 for Bartels–Stewart).
    pub iterations: usize,
}

/// Solves `A^T X + X A + Q = 0` for `X` (symmetric when `Q` is).
///
/// # Errors
/// [`DesignError::Shape`], [`DesignError::NonFinite`] for bad input;
/// [`DesignError::SingularOperator`] when `lambda_i + lambda_j = 0` for two
/// eigenvalues of `A` (no unique solution); [`DesignError::SchurFailed`].
///
/// # Example
/// ```
/// use observer_design::{solve_lyapunov, LyapunovMethod};
/// let a = faer::mat![[-1.0, 2.0], [0.0, -3.0]];
/// let q = faer::mat![[1.0, 0.0], [0.0, 1.0]];
/// let (x, info) = solve_lyapunov(a.as_ref(), q.as_ref(), LyapunovMethod::Auto).unwrap();
/// let r = a.transpose() * &x + &x * &a + &q;
/// assert!(r.norm_l2() < 1e-12 && info.residual < 1e-12);
/// ```
pub fn solve_lyapunov(
    a: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    method: LyapunovMethod,
) -> Result<(Mat<f64>, LyapunovInfo), DesignError> {
    let n = check_square("A", a)?;
    check_shape("Q", q, n, n)?;
    check_finite("A", a)?;
    check_finite("Q", q)?;
    let symmetric = is_symmetric(q);
    let use_sign = match method {
        LyapunovMethod::Sign => true,
        LyapunovMethod::BartelsStewart => false,
        LyapunovMethod::Auto => n >= 48,
    };
    if use_sign {
        match lyapunov_sign(a, q) {
            Ok((mut x, it)) => {
                if symmetric {
                    symmetrize(&mut x);
                }
                let residual = lyapunov_residual(a, q, x.as_ref());
                return Ok((
                    x,
                    LyapunovInfo {
                        method: LyapunovMethod::Sign,
                        residual,
                        iterations: it,
                    },
                ));
            }
            Err(e) if method == LyapunovMethod::Sign => return Err(e),
            Err(_) => {}
        }
    }
    let mut x = lyapunov_bartels_stewart(a, q)?;
    if symmetric {
        symmetrize(&mut x);
    }
    let residual = lyapunov_residual(a, q, x.as_ref());
    Ok((
        x,
        LyapunovInfo {
            method: LyapunovMethod::BartelsStewart,
            residual,
            iterations: 0,
        },
    ))
}

/// `||A^T X + X A + Q||_F / ||Q||_F` (absolute when `Q = 0`).
pub fn lyapunov_residual(a: MatRef<'_, f64>, q: MatRef<'_, f64>, x: MatRef<'_, f64>) -> f64 {
    let r = a.transpose() * x + x * a + q;
    let qn = q.norm_l2();
    if qn > 0.0 {
        r.norm_l2() / qn
    } else {
        r.norm_l2()
    }
}

fn is_symmetric(q: MatRef<'_, f64>) -> bool {
    let n = q.nrows();
    (0..n).all(|j| {
        (0..j).all(|i| (q[(i, j)] - q[(j, i)]).abs() <= 1e-14 * (q[(i, j)].abs() + q[(j, i)].abs()))
    })
}

/// The diagonal blocks (start, size) of a real quasi-upper-triangular `t`.
fn blocks(t: &nalgebra::DMatrix<f64>) -> Vec<(usize, usize)> {
    let n = t.nrows();
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        if i + 1 < n && t[(i + 1, i)] != 0.0 {
            out.push((i, 2));
            i += 2;
        } else {
            out.push((i, 1));
            i += 1;
        }
    }
    out
}

fn schur(
    m: nalgebra::DMatrix<f64>,
) -> Result<(nalgebra::DMatrix<f64>, nalgebra::DMatrix<f64>), DesignError> {
    let s = nalgebra::linalg::Schur::try_new(m, f64::EPSILON, 0).ok_or(DesignError::SchurFailed)?;
    let (u, mut t) = s.unpack();
    // clean what the decomposition left below the quasi-triangle
    let n = t.nrows();
    for j in 0..n {
        for i in j + 2..n {
            t[(i, j)] = 0.0;
        }
    }
    Ok((u, t))
}

/// Eigenvalues of a 1x1 or 2x2 diagonal block, for error messages.
fn block_eigs(t: &nalgebra::DMatrix<f64>, (s, k): (usize, usize)) -> String {
    if k == 1 {
        return fmt_complex(t[(s, s)], 0.0);
    }
    let (a, b, c, d) = (t[(s, s)], t[(s, s + 1)], t[(s + 1, s)], t[(s + 1, s + 1)]);
    let tr = 0.5 * (a + d);
    let disc = 0.25 * (a - d) * (a - d) + b * c;
    if disc >= 0.0 {
        format!(
            "{} / {}",
            fmt_complex(tr + disc.sqrt(), 0.0),
            fmt_complex(tr - disc.sqrt(), 0.0)
        )
    } else {
        fmt_complex(tr, (-disc).sqrt()) + " (and conjugate)"
    }
}

/// Solves the small system `S Y + Y T = R` for `Y` (p x q, p, q <= 2) via
/// the Kronecker form with partial pivoting; `None` if (nearly) singular:
/// a pivot at most `1e3 eps scale`, `scale` the largest entry of the whole
/// quasi-triangular factors (a 1 x 1 block must not be judged against
/// itself: `lambda_i + lambda_j = 1e-16` is singular when `|lambda| ~ 1`).
fn small_sylvester(
    s: &[[f64; 2]; 2],
    p: usize,
    t: &[[f64; 2]; 2],
    q: usize,
    r: &[[f64; 2]; 2],
    scale: f64,
) -> Option<[[f64; 2]; 2]> {
    let m = p * q;
    let mut k = [[0.0f64; 5]; 4];
    // unknown index: y(i, j) -> i + p * j
    for j in 0..q {
        for i in 0..p {
            let row = i + p * j;
            for l in 0..p {
                k[row][l + p * j] += s[i][l];
            }
            for l in 0..q {
                k[row][i + p * l] += t[l][j];
            }
            k[row][4] = r[i][j];
        }
    }
    let scale = k
        .iter()
        .take(m)
        .flat_map(|r| r[..m].iter())
        .fold(scale, |a, &b| a.max(b.abs()));
    for c in 0..m {
        let piv = (c..m).max_by(|&a, &b| k[a][c].abs().total_cmp(&k[b][c].abs()))?;
        if k[piv][c].abs() <= 1e3 * f64::EPSILON * scale || k[piv][c] == 0.0 {
            return None;
        }
        k.swap(c, piv);
        for r2 in c + 1..m {
            let f = k[r2][c] / k[c][c];
            for cc in c..m {
                k[r2][cc] -= f * k[c][cc];
            }
            k[r2][4] -= f * k[c][4];
        }
    }
    let mut x = [0.0f64; 4];
    for c in (0..m).rev() {
        let mut v = k[c][4];
        for cc in c + 1..m {
            v -= k[c][cc] * x[cc];
        }
        x[c] = v / k[c][c];
    }
    let mut y = [[0.0; 2]; 2];
    for j in 0..q {
        for i in 0..p {
            y[i][j] = x[i + p * j];
        }
    }
    Some(y)
}

fn block_of(
    m: &nalgebra::DMatrix<f64>,
    (r0, p): (usize, usize),
    (c0, q): (usize, usize),
) -> [[f64; 2]; 2] {
    let mut b = [[0.0; 2]; 2];
    for i in 0..p {
        for j in 0..q {
            b[i][j] = m[(r0 + i, c0 + j)];
        }
    }
    b
}

fn transpose2(b: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    [[b[0][0], b[1][0]], [b[0][1], b[1][1]]]
}

fn lyapunov_bartels_stewart(
    a: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
) -> Result<Mat<f64>, DesignError> {
    let n = a.nrows();
    if n == 0 {
        return Ok(Mat::zeros(0, 0));
    }
    let (u, t) = schur(to_na(a))?;
    // F = -U^T Q U; solve T^T Y + Y T = F; X = U Y U^T
    let mut f = -(u.transpose() * to_na(q) * &u);
    let bl = blocks(&t);
    let scale = t.amax();
    let mut y = nalgebra::DMatrix::<f64>::zeros(n, n);
    for (bi, &(i0, p)) in bl.iter().enumerate() {
        for &(j0, qq) in &bl {
            // F_IJ - sum_{K<I} T_KI^T Y_KJ - sum_{L<J} Y_IL T_LJ
            for ii in 0..p {
                for jj in 0..qq {
                    let (r, c) = (i0 + ii, j0 + jj);
                    let mut v = f[(r, c)];
                    for k in 0..i0 {
                        v -= t[(k, r)] * y[(k, c)];
                    }
                    for l in 0..j0 {
                        v -= y[(r, l)] * t[(l, c)];
                    }
                    f[(r, c)] = v;
                }
            }
            let s = transpose2(block_of(&t, (i0, p), (i0, p)));
            let tt = block_of(&t, (j0, qq), (j0, qq));
            let r = block_of(&f, (i0, p), (j0, qq));
            let sol = small_sylvester(&s, p, &tt, qq, &r, scale).ok_or_else(|| {
                DesignError::SingularOperator {
                    lambda_a: block_eigs(&t, (i0, p)),
                    lambda_b: block_eigs(&t, (j0, qq)),
                    relation: "sum to (nearly) zero",
                }
            })?;
            for ii in 0..p {
                for jj in 0..qq {
                    y[(i0 + ii, j0 + jj)] = sol[ii][jj];
                }
            }
        }
        let _ = bi;
    }
    Ok(from_na(&(&u * y * u.transpose())))
}

/// Solves `A X + X B = C` (`A` m x m, `B` k x k, `C` m x k) by
/// Bartels–Stewart.
///
/// # Errors
/// Shapes, non-finite input, [`DesignError::SingularOperator`] when
/// `lambda_i(A) + lambda_j(B) = 0`.
///
/// # Example
/// ```
/// let a = faer::mat![[1.0, 2.0], [0.0, 3.0]];
/// let b = faer::mat![[4.0]];
/// let c = faer::mat![[1.0], [2.0]];
/// let (x, info) = observer_design::solve_sylvester(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
/// assert!((&a * &x + &x * &b - &c).norm_l2() < 1e-13 && info.residual < 1e-13);
/// ```
pub fn solve_sylvester(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
) -> Result<(Mat<f64>, LyapunovInfo), DesignError> {
    let m = check_square("A", a)?;
    let k = check_square("B", b)?;
    check_shape("C", c, m, k)?;
    check_finite("A", a)?;
    check_finite("B", b)?;
    check_finite("C", c)?;
    if m == 0 || k == 0 {
        return Ok((
            Mat::zeros(m, k),
            LyapunovInfo {
                method: LyapunovMethod::BartelsStewart,
                residual: 0.0,
                iterations: 0,
            },
        ));
    }
    let (u, s) = schur(to_na(a))?;
    let (v, t) = schur(to_na(b))?;
    let mut f = u.transpose() * to_na(c) * &v;
    let bs = blocks(&s);
    let bt = blocks(&t);
    let scale = s.amax().max(t.amax());
    let mut y = nalgebra::DMatrix::<f64>::zeros(m, k);
    for &(i0, p) in bs.iter().rev() {
        for &(j0, q) in &bt {
            for ii in 0..p {
                for jj in 0..q {
                    let (r, cc) = (i0 + ii, j0 + jj);
                    let mut val = f[(r, cc)];
                    for kk in i0 + p..m {
                        val -= s[(r, kk)] * y[(kk, cc)];
                    }
                    for l in 0..j0 {
                        val -= y[(r, l)] * t[(l, cc)];
                    }
                    f[(r, cc)] = val;
                }
            }
            let sb = block_of(&s, (i0, p), (i0, p));
            let tb = block_of(&t, (j0, q), (j0, q));
            let rb = block_of(&f, (i0, p), (j0, q));
            let sol = small_sylvester(&sb, p, &tb, q, &rb, scale).ok_or_else(|| {
                DesignError::SingularOperator {
                    lambda_a: block_eigs(&s, (i0, p)),
                    lambda_b: block_eigs(&t, (j0, q)),
                    relation: "sum to (nearly) zero",
                }
            })?;
            for ii in 0..p {
                for jj in 0..q {
                    y[(i0 + ii, j0 + jj)] = sol[ii][jj];
                }
            }
        }
    }
    let x = from_na(&(&u * y * v.transpose()));
    let r = a * &x + &x * b - c;
    let cn = c.norm_l2();
    let residual = if cn > 0.0 {
        r.norm_l2() / cn
    } else {
        r.norm_l2()
    };
    Ok((
        x,
        LyapunovInfo {
            method: LyapunovMethod::BartelsStewart,
            residual,
            iterations: 0,
        },
    ))
}

/// `inv^T * qinv`, only the lower triangle computed (and mirrored) when the
/// result is known to be symmetric.
fn sym_product(inv: MatRef<'_, f64>, qinv: MatRef<'_, f64>, symmetric: bool) -> Mat<f64> {
    if !symmetric {
        return inv.transpose() * qinv;
    }
    use faer::linalg::matmul::triangular::{matmul, BlockStructure};
    let n = inv.nrows();
    let mut out = Mat::<f64>::zeros(n, n);
    matmul(
        out.as_mut(),
        BlockStructure::TriangularLower,
        faer::Accum::Replace,
        inv.transpose(),
        BlockStructure::Rectangular,
        qinv,
        BlockStructure::Rectangular,
        1.0,
        faer::get_global_parallelism(),
    );
    for j in 0..n {
        for i in 0..j {
            out[(i, j)] = out[(j, i)];
        }
    }
    out
}

/// Scaled Newton iteration for the sign of `[[A^T, Q], [0, -A]]`.
/// Returns `X` and the iteration count, or an error if `A` is not Hurwitz
/// (the iterate does not tend to `-I`) or the iteration stalls.
fn lyapunov_sign(a: MatRef<'_, f64>, q: MatRef<'_, f64>) -> Result<(Mat<f64>, usize), DesignError> {
    let symmetric = is_symmetric(q);
    let n = a.nrows();
    let mut ak = a.to_owned();
    let mut qk = q.to_owned();
    let mut last = f64::INFINITY;
    const MAX_IT: usize = 100;
    for it in 1..=MAX_IT {
        let (inv, udiag) = lu_inverse(ak.as_ref());
        // determinant scaling while far from convergence (from the same LU)
        let c = if last > 1e-2 {
            let log_det: f64 = udiag.iter().map(|d| d.abs().ln()).sum();
            (-log_det / n as f64).exp()
        } else {
            1.0
        };
        if !inv.norm_l2().is_finite() {
            return Err(DesignError::NotConverged {
                method: "sign iteration",
                iterations: it,
                last_change: last,
            });
        }
        let next_a = (&ak * c + &inv * (1.0 / c)) * 0.5;
        // A^-T Q A^-1: symmetric when Q is, so only its lower triangle is
        // computed and mirrored
        let qinv = &qk * &inv;
        let tq = sym_product(inv.as_ref(), qinv.as_ref(), symmetric);
        let next_q = (&qk * c + tq * (1.0 / c)) * 0.5;
        let change = (&next_a - &ak).norm_l2() / next_a.norm_l2().max(1.0);
        ak = next_a;
        qk = next_q;
        // quadratic convergence: once unscaled, a change of d leaves an error
        // of order d^2, so d < 1e-8 is converged to working precision
        if change < 1e-13
            || (c.to_bits() == 1f64.to_bits() && change < 1e-8)
            || (change < 1e-8 && change > 0.5 * last)
        {
            // converged: A must have reached -I for a Hurwitz A
            let mut dev = ak.clone();
            for i in 0..n {
                dev[(i, i)] += 1.0;
            }
            if dev.norm_l2() > 1e-6 * (n as f64).sqrt() {
                return Err(DesignError::InvalidParameter("A is not Hurwitz".into()));
            }
            return Ok((qk * 0.5, it));
        }
        last = change;
    }
    Err(DesignError::NotConverged {
        method: "sign iteration",
        iterations: MAX_IT,
        last_change: last,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn singular_operator_is_an_error() {
        // eigenvalues +1 and -1 sum to zero
        let a = faer::mat![[1.0, 0.0], [0.0, -1.0]];
        let q = faer::mat![[1.0, 0.0], [0.0, 1.0]];
        let e = solve_lyapunov(a.as_ref(), q.as_ref(), LyapunovMethod::BartelsStewart).unwrap_err();
        assert!(matches!(e, DesignError::SingularOperator { .. }), "{e}");
        // a marginal A (eigenvalue 0) too
        let a = faer::mat![[0.0, 1.0], [0.0, -1.0]];
        assert!(solve_lyapunov(a.as_ref(), q.as_ref(), LyapunovMethod::Auto).is_err());
    }

    #[test]
    fn bad_input_is_an_error() {
        let a = faer::mat![[1.0, f64::NAN], [0.0, -1.0]];
        let q = faer::mat![[1.0, 0.0], [0.0, 1.0]];
        assert_eq!(
            solve_lyapunov(a.as_ref(), q.as_ref(), LyapunovMethod::Auto).unwrap_err(),
            DesignError::NonFinite { what: "A" }
        );
        let a3 = Mat::<f64>::identity(3, 3);
        assert!(matches!(
            solve_lyapunov(a3.as_ref(), q.as_ref(), LyapunovMethod::Auto).unwrap_err(),
            DesignError::Shape { what: "Q", .. }
        ));
    }

    #[test]
    fn sign_method_refuses_unstable_a() {
        let a = faer::mat![[1.0, 0.0], [0.0, -3.0]];
        let q = faer::mat![[1.0, 0.0], [0.0, 1.0]];
        assert!(solve_lyapunov(a.as_ref(), q.as_ref(), LyapunovMethod::Sign).is_err());
        // Auto and Bartels–Stewart still solve it (1 - 3 != 0)
        let (x, info) =
            solve_lyapunov(a.as_ref(), q.as_ref(), LyapunovMethod::BartelsStewart).unwrap();
        assert!(info.residual < 1e-14, "{info:?}");
        assert!((x[(0, 0)] + 0.5).abs() < 1e-14);
    }
}
