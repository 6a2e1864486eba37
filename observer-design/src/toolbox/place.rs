//! python-control's `place` and `acker`.

use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{c64, Mat, MatRef};

use super::ctrb;
use crate::dense::{eigenvalues, fmt_complex};
use crate::error::{check_finite, check_shape, check_square};
use crate::place::{check_controllable, conjugate_pairs, match_distances, place_single_input};
use crate::DesignError;

/// The default tolerance of [`place`] and [`acker`]: the largest accepted
/// distance between a requested pole and the achieved one, relative to the
/// largest requested pole's modulus (1 when all requested poles are 0).
pub const PLACE_TOLERANCE: f64 = 1e-6;

/// A successful placement and its diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// The gain `K` (m x n) with `eig(A − BK)` = the requested poles.
    pub k: Mat<f64>,
    /// `eig(A − BK)`, as computed from `K`.
    pub achieved: Vec<(f64, f64)>,
    /// The largest distance between a requested pole and its achieved
    /// match, relative as for [`PLACE_TOLERANCE`].
    pub max_error: f64,
    /// The 2-norm condition number of the closed-loop eigenvector matrix
    /// the method chose (multi-input); NaN for a single input, where `K` is
    /// unique and there is no choice.
    pub condition: f64,
}

/// The gain `K` with `eig(A − BK) = poles` (python-control's
/// `place(A, B, p)`), with [`PLACE_TOLERANCE`]; see [`place_with`].
///
/// # Errors
/// As [`place_with`].
///
/// # Example
/// ```
/// // two inputs, one complex pair
/// let a = faer::mat![[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, -2.0, 3.0]];
/// let b = faer::mat![[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]];
/// let poles = [(-1.0, 2.0), (-1.0, -2.0), (-3.0, 0.0)];
/// let k = observer_design::place(a.as_ref(), b.as_ref(), &poles).unwrap();
/// let mut eig = observer_design::eigenvalues((&a - &b * &k).as_ref());
/// eig.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
/// assert!((eig[0].0 + 3.0).abs() < 1e-10 && (eig[1].1 + 2.0).abs() < 1e-10);
/// ```
pub fn place(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    poles: &[(f64, f64)],
) -> Result<Mat<f64>, DesignError> {
    place_with(a, b, poles, PLACE_TOLERANCE).map(|p| p.k)
}

/// The gain `K` with `eig(A − BK) = poles`, checked to `tolerance`.
///
/// **Method.** A single input has one gain: the orthogonal
/// controller-Hessenberg form and a scaled Ackermann product
/// ([`place_single_input`]). Several inputs leave freedom in the
/// closed-loop eigenvectors, used to make them as well conditioned as
/// possible: the method of Kautsky, Nichols and Van Dooren (1985, their
/// method 0, in complex arithmetic). With `B = [U0 U1] [Z; 0]`, the
/// eigenvector of pole `lambda_j` must lie in `S_j = null(U1ᵀ(A −
/// lambda_j I))`; sweeps replace each vector by the projection onto `S_j`
/// of the direction orthogonal to all the others (row `j` of `X⁻¹`, kept
/// by rank-one updates), the vector of a conjugate pole being the
/// conjugate. Then `A − BK = X Λ X⁻¹` and `K = Z⁻¹U0ᵀ(A − XΛX⁻¹)`.
///
/// **Check.** The eigenvalues of `A − BK` are computed and matched to the
/// requested poles (nearest first); when one misses by more than
/// `tolerance` (relative to the largest requested modulus) the gain is not
/// returned.
///
/// # Errors
/// Shapes, non-finite input; [`DesignError::InvalidParameter`] for a pole
/// list of the wrong length, a complex pole without its conjugate, a pole
/// repeated more often than `B` has independent columns, or dependent
/// columns of `B`; [`DesignError::Uncontrollable`] for an uncontrollable
/// pair; [`DesignError::PolesMissed`] (with the achieved poles and the
/// conditioning) when the result misses.
pub fn place_with(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    poles: &[(f64, f64)],
    tolerance: f64,
) -> Result<Placement, DesignError> {
    let n = check_square("A", a)?;
    let m = b.ncols();
    check_shape("B", b, n, m)?;
    check_finite("A", a)?;
    check_finite("B", b)?;
    if poles.iter().any(|p| !p.0.is_finite() || !p.1.is_finite()) {
        return Err(DesignError::NonFinite { what: "poles" });
    }
    if poles.len() != n {
        return Err(DesignError::InvalidParameter(format!(
            "{} poles given for a system of order {n}",
            poles.len()
        )));
    }
    if tolerance.is_nan() || tolerance <= 0.0 {
        return Err(DesignError::InvalidParameter(format!(
            "the tolerance must be positive, got {tolerance}"
        )));
    }
    if n == 0 {
        return Ok(Placement {
            k: Mat::zeros(m, 0),
            achieved: Vec::new(),
            max_error: 0.0,
            condition: 1.0,
        });
    }
    if m == 0 {
        return Err(DesignError::InvalidParameter("B has no columns".into()));
    }
    let slots = slots(poles)?;
    let (k, condition) = if m == 1 {
        (place_single_input(a, b, poles)?.0, f64::NAN)
    } else {
        check_multiplicity(&slots, m)?;
        check_controllable(a, b)?;
        knv(a, b, &slots)?
    };
    let achieved = eigenvalues((a - b * &k).as_ref());
    let max_error = miss(poles, &achieved);
    if max_error.is_nan() || max_error > tolerance {
        return Err(DesignError::PolesMissed {
            achieved,
            max_error,
            tolerance,
            condition,
        });
    }
    Ok(Placement {
        k,
        achieved,
        max_error,
        condition,
    })
}

/// The gain `K` (1 x n) with `eig(A − bK) = poles` by Ackermann's formula
/// `K = e_nᵀ Wc⁻¹ p(A)` (python-control's `acker`), `Wc` the
/// controllability matrix and `p` the characteristic polynomial of the
/// poles. Textbook and ill-conditioned beyond a dozen states; [`place`]
/// is the robust choice. Checked as [`place_with`] with
/// [`PLACE_TOLERANCE`].
///
/// # Errors
/// As [`place_with`], `b` must have one column.
///
/// # Example
/// ```
/// let a = faer::mat![[0.0, 1.0], [0.0, 0.0]];
/// let b = faer::mat![[0.0], [1.0]];
/// let k = observer_design::acker(a.as_ref(), b.as_ref(), &[(-1.0, 0.0), (-2.0, 0.0)]).unwrap();
/// assert!((k[(0, 0)] - 2.0).abs() < 1e-12 && (k[(0, 1)] - 3.0).abs() < 1e-12);
/// ```
pub fn acker(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    poles: &[(f64, f64)],
) -> Result<Mat<f64>, DesignError> {
    let n = check_square("A", a)?;
    check_shape("b", b, n, 1)?;
    check_finite("A", a)?;
    check_finite("b", b)?;
    if poles.len() != n {
        return Err(DesignError::InvalidParameter(format!(
            "{} poles given for a system of order {n}",
            poles.len()
        )));
    }
    if poles.iter().any(|p| !p.0.is_finite() || !p.1.is_finite()) {
        return Err(DesignError::NonFinite { what: "poles" });
    }
    let slots = slots(poles)?;
    check_controllable(a, b)?;
    // p(A) = A^n + c_1 A^{n-1} + ... + c_n I by Horner
    let coeffs = polynomial(&slots);
    let mut p = Mat::<f64>::identity(n, n);
    for &c in &coeffs[1..] {
        p = a * &p;
        for i in 0..n {
            p[(i, i)] += c;
        }
    }
    // K = z^T p(A) with Wc^T z = e_n
    let wc = ctrb(a, b)?;
    let mut en = Mat::<f64>::zeros(n, 1);
    en[(n - 1, 0)] = 1.0;
    let z = wc.transpose().partial_piv_lu().solve(&en);
    let k = z.transpose() * &p;
    let achieved = eigenvalues((a - b * &k).as_ref());
    let max_error = miss(poles, &achieved);
    if max_error.is_nan() || max_error > PLACE_TOLERANCE {
        return Err(DesignError::PolesMissed {
            achieved,
            max_error,
            tolerance: PLACE_TOLERANCE,
            condition: f64::NAN,
        });
    }
    Ok(k)
}

/// A requested pole: real, or a complex pair `(re, im > 0)` and its
/// conjugate, which take two eigenvector columns.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Slot {
    Real(f64),
    Pair(f64, f64),
}

impl Slot {
    fn lambda(self) -> c64 {
        match self {
            Slot::Real(re) => c64::new(re, 0.0),
            Slot::Pair(re, im) => c64::new(re, im),
        }
    }

    fn width(self) -> usize {
        match self {
            Slot::Real(_) => 1,
            Slot::Pair(..) => 2,
        }
    }
}

/// Groups the poles into real ones and conjugate pairs.
fn slots(poles: &[(f64, f64)]) -> Result<Vec<Slot>, DesignError> {
    Ok(conjugate_pairs(poles)?
        .into_iter()
        .map(|(re, im)| {
            if im == 0.0 {
                Slot::Real(re)
            } else {
                Slot::Pair(re, im)
            }
        })
        .collect())
}

/// A pole can be placed at most `m` times with a diagonalizable closed loop.
fn check_multiplicity(slots: &[Slot], m: usize) -> Result<(), DesignError> {
    for s in slots {
        let count = slots.iter().filter(|t| *t == s).count();
        if count > m {
            let l = s.lambda();
            return Err(DesignError::InvalidParameter(format!(
                "pole {} is asked {count} times; with {m} inputs a pole can be placed at most {m} times",
                fmt_complex(l.re, l.im)
            )));
        }
    }
    Ok(())
}

/// The coefficients `[1, c_1, ..., c_n]` of `prod (s − lambda)`.
fn polynomial(slots: &[Slot]) -> Vec<f64> {
    let mut c = vec![1.0];
    let mul = |c: &[f64], f: &[f64]| -> Vec<f64> {
        let mut out = vec![0.0; c.len() + f.len() - 1];
        for (i, x) in c.iter().enumerate() {
            for (j, y) in f.iter().enumerate() {
                out[i + j] += x * y;
            }
        }
        out
    };
    for s in slots {
        c = match *s {
            Slot::Real(re) => mul(&c, &[1.0, -re]),
            Slot::Pair(re, im) => mul(&c, &[1.0, -2.0 * re, re * re + im * im]),
        };
    }
    c
}

/// The largest distance between a requested pole and its (greedy, nearest
/// first) achieved match, relative to the largest requested modulus.
fn miss(poles: &[(f64, f64)], achieved: &[(f64, f64)]) -> f64 {
    let scale = poles.iter().map(|p| p.0.hypot(p.1)).fold(0.0, f64::max);
    let scale = if scale > 0.0 { scale } else { 1.0 };
    match_distances(poles, achieved)
        .into_iter()
        .fold(0.0, |w: f64, d| w.max(d / scale))
}

/// Sweeps of the KNV iteration (each `O(n^3)`); it stops earlier when no
/// eigenvector turns by more than 1e-10.
const KNV_SWEEPS: usize = 40;

/// The multi-input placement of [`place_with`]: `(K, cond(X))`.
fn knv(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    slots: &[Slot],
) -> Result<(Mat<f64>, f64), DesignError> {
    let n = a.nrows();
    let m = b.ncols();
    let qr = b.qr();
    let u = qr.compute_Q();
    let z = qr.thin_R().to_owned();
    let bn = b.norm_l2();
    for i in 0..m {
        if z[(i, i)].abs() <= 1e-12 * bn {
            return Err(DesignError::InvalidParameter(
                "B has dependent columns: remove the redundant inputs".into(),
            ));
        }
    }
    let u1t_a = u.subcols(m, n - m).transpose() * a;
    let bases: Vec<Mat<c64>> = slots
        .iter()
        .map(|s| null_basis(u1t_a.as_ref(), u.subcols(m, n - m), s.lambda(), m))
        .collect();
    // columns: slot s starts at cols[s]
    let mut cols = Vec::with_capacity(slots.len());
    let mut j = 0;
    for s in slots {
        cols.push(j);
        j += s.width();
    }
    let mut x = initial_vectors(slots, &bases, &cols, n);
    let mut xinv = inverse(x.as_ref()).ok_or_else(|| {
        DesignError::InvalidParameter("no independent set of closed-loop eigenvectors".into())
    })?;
    for _ in 0..KNV_SWEEPS {
        let mut worst: f64 = 0.0;
        for (s, slot) in slots.iter().enumerate() {
            let turn = knv_update(&mut x, &mut xinv, &bases[s], cols[s], *slot);
            worst = worst.max(turn);
        }
        // a fresh inverse each sweep keeps the rank-one updates from drifting
        xinv = inverse(x.as_ref()).ok_or_else(|| {
            DesignError::InvalidParameter("the eigenvector iteration lost independence".into())
        })?;
        if worst < 1e-10 {
            break;
        }
    }
    let sv = x.singular_values().unwrap_or_default();
    let condition = match (sv.first(), sv.last()) {
        (Some(&hi), Some(&lo)) if lo > 0.0 => hi / lo,
        _ => f64::INFINITY,
    };
    // A - BK = X L X^-1; K = Z^-1 U0^T (A - X L X^-1)
    let mut xl = x.clone();
    for (s, slot) in slots.iter().enumerate() {
        let l = slot.lambda();
        for i in 0..n {
            xl[(i, cols[s])] *= l;
            if slot.width() == 2 {
                xl[(i, cols[s] + 1)] *= l.conj();
            }
        }
    }
    let acl_c = &xl * &xinv;
    let diff = Mat::from_fn(n, n, |i, j| a[(i, j)] - acl_c[(i, j)].re);
    let rhs = u.subcols(0, m).transpose() * &diff;
    let k = z.partial_piv_lu().solve(&rhs);
    Ok((k, condition))
}

/// An orthonormal basis (n x m) of `null(U1ᵀ(A − lambda I))`.
fn null_basis(u1t_a: MatRef<'_, f64>, u1: MatRef<'_, f64>, lambda: c64, m: usize) -> Mat<c64> {
    let n = u1.nrows();
    let r = n - m;
    if r == 0 {
        return Mat::from_fn(n, n, |i, j| c64::new(if i == j { 1.0 } else { 0.0 }, 0.0));
    }
    // M^H (n x r), M = U1^T A - lambda U1^T
    let mh = Mat::from_fn(n, r, |i, k| {
        (c64::new(u1t_a[(k, i)], 0.0) - lambda * u1[(i, k)]).conj()
    });
    let q = mh.qr().compute_Q();
    q.subcols(r, m).to_owned()
}

/// Starting vectors: column `c mod m` of the basis for the `c`-th
/// repetition of a pole, a conjugate pair's second column the conjugate.
fn initial_vectors(slots: &[Slot], bases: &[Mat<c64>], cols: &[usize], n: usize) -> Mat<c64> {
    let mut x = Mat::<c64>::zeros(n, n);
    for (s, slot) in slots.iter().enumerate() {
        let rep = slots[..s].iter().filter(|t| *t == slot).count();
        let m = bases[s].ncols();
        let mut v: Vec<c64> = (0..n).map(|i| bases[s][(i, rep % m)]).collect();
        // a little of the other columns, so that generic choices are independent
        for l in 0..m {
            let w = 0.1 / (1.0 + (l + s) as f64);
            for (i, vi) in v.iter_mut().enumerate() {
                *vi += bases[s][(i, l)] * w;
            }
        }
        if matches!(slot, Slot::Real(_)) {
            v.iter_mut().for_each(|z| *z = c64::new(z.re, 0.0));
        }
        normalize(&mut v);
        set_slot(&mut x, cols[s], *slot, &v);
    }
    x
}

fn set_slot(x: &mut Mat<c64>, col: usize, slot: Slot, v: &[c64]) {
    for (i, &z) in v.iter().enumerate() {
        x[(i, col)] = z;
        if slot.width() == 2 {
            x[(i, col + 1)] = z.conj();
        }
    }
}

fn normalize(v: &mut [c64]) -> f64 {
    let nrm = v.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
    if nrm > 0.0 {
        v.iter_mut().for_each(|z| *z /= nrm);
    }
    nrm
}

/// One KNV step for one slot: the new vector `S Sᴴ y`, `y` the direction
/// orthogonal to every other column; returns how far it turned
/// (`1 − |<old, new>|`).
fn knv_update(
    x: &mut Mat<c64>,
    xinv: &mut Mat<c64>,
    basis: &Mat<c64>,
    col: usize,
    slot: Slot,
) -> f64 {
    let n = x.nrows();
    let y: Vec<c64> = (0..n).map(|i| xinv[(col, i)].conj()).collect();
    let coef: Vec<c64> = (0..basis.ncols())
        .map(|l| (0..n).map(|i| basis[(i, l)].conj() * y[i]).sum())
        .collect();
    let mut v: Vec<c64> = (0..n)
        .map(|i| (0..basis.ncols()).map(|l| basis[(i, l)] * coef[l]).sum())
        .collect();
    if matches!(slot, Slot::Real(_)) {
        v.iter_mut().for_each(|z| *z = c64::new(z.re, 0.0));
    }
    if normalize(&mut v) == 0.0 {
        return 0.0;
    }
    let old: Vec<c64> = (0..n).map(|i| x[(i, col)]).collect();
    let overlap: c64 = old.iter().zip(&v).map(|(o, w)| o.conj() * w).sum();
    let turn = 1.0 - overlap.norm();
    if !rank_one(x, xinv, col, &v) {
        return 0.0;
    }
    if slot.width() == 2 {
        let vc: Vec<c64> = v.iter().map(|z| z.conj()).collect();
        if !rank_one(x, xinv, col + 1, &vc) {
            // undo the first column so that the pair stays conjugate
            rank_one(x, xinv, col, &old);
            return 0.0;
        }
    }
    turn
}

/// Replaces column `col` of `x` by `v`, updating `xinv` by
/// Sherman–Morrison; `false` (nothing changed) when the new matrix would be
/// (nearly) singular.
fn rank_one(x: &mut Mat<c64>, xinv: &mut Mat<c64>, col: usize, v: &[c64]) -> bool {
    let n = x.nrows();
    let u: Vec<c64> = (0..n).map(|i| v[i] - x[(i, col)]).collect();
    let w: Vec<c64> = (0..n)
        .map(|i| (0..n).map(|k| xinv[(i, k)] * u[k]).sum())
        .collect();
    let denom = c64::new(1.0, 0.0) + w[col];
    if denom.norm() < 1e-10 {
        return false;
    }
    let row: Vec<c64> = (0..n).map(|k| xinv[(col, k)]).collect();
    for k in 0..n {
        let rk = row[k] / denom;
        for i in 0..n {
            xinv[(i, k)] -= w[i] * rk;
        }
    }
    for (i, &z) in v.iter().enumerate() {
        x[(i, col)] = z;
    }
    true
}

/// The inverse, `None` when it is not finite.
fn inverse(x: MatRef<'_, c64>) -> Option<Mat<c64>> {
    let inv = x.partial_piv_lu().inverse();
    let finite = (0..inv.ncols()).all(|j| {
        (0..inv.nrows()).all(|i| inv[(i, j)].re.is_finite() && inv[(i, j)].im.is_finite())
    });
    finite.then_some(inv)
}
