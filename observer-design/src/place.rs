//! Pole placement for single-input pairs (single-output by duality) and
//! PBH controllability / observability tests: the engine under
//! [`crate::place()`], which adds multi-input placement and checks every
//! result.

use faer::{Mat, MatRef};
use nalgebra::{Complex, DMatrix};

use crate::dense::{eigenvalues, fmt_complex, from_na, to_na};
use crate::error::{check_finite, check_shape, check_square};
use crate::DesignError;

/// Diagnostics of [`place_single_input`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlaceInfo {
    /// The achieved closed-loop eigenvalues `(re, im)`, sorted.
    pub achieved: Vec<(f64, f64)>,
    /// Largest distance between a requested pole and its achieved match,
    /// relative to `max(1, |pole|)`.
    pub max_pole_error: f64,
}

/// The gain `K` (1 x n) with `eig(A - b K) = poles` for a single-input
/// pair `(A, b)`.
///
/// **Method.** An orthogonal similarity `T` brings the pair to controller
/// Hessenberg form (`T^T b = beta e_1`, `T^T A T = H` upper Hessenberg,
/// Householder reflectors); there the Krylov matrix is upper triangular and
/// Ackermann's formula reduces to `k = e_n^T p(H) / (beta prod h_{i+1,i})`,
/// evaluated with `p(s) = prod (s - lambda)` as a product of (real) linear
/// and quadratic factors applied to a row vector, rescaled at every step.
/// This avoids both the controllability matrix and the characteristic
/// polynomial's coefficients, the two ill-conditioned steps of textbook
/// Ackermann. `K = k T^T`.
///
/// `poles` must be closed under conjugation (pass each complex pair as two
/// entries).
///
/// # Errors
/// Shapes, non-finite input, poles not closed under conjugation
/// ([`DesignError::InvalidParameter`]), [`DesignError::Uncontrollable`]
/// when a subdiagonal of `H` (or `beta`) vanishes.
///
/// # Example
/// ```
/// let a = faer::mat![[0.0, 1.0], [0.0, 0.0]];
/// let b = faer::mat![[0.0], [1.0]];
/// let (k, info) = observer_design::place::place_single_input(a.as_ref(), b.as_ref(), &[(-1.0, 0.0), (-2.0, 0.0)]).unwrap();
/// assert!((k[(0, 0)] - 2.0).abs() < 1e-12 && (k[(0, 1)] - 3.0).abs() < 1e-12);
/// assert!(info.max_pole_error < 1e-12);
/// ```
pub fn place_single_input(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    poles: &[(f64, f64)],
) -> Result<(Mat<f64>, PlaceInfo), DesignError> {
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
    let factors = real_factors(poles)?;
    let bn = b.norm_l2();
    let an = a.norm_l2().max(f64::MIN_POSITIVE);
    if bn == 0.0 {
        return Err(uncontrollable_error(a, b));
    }
    // Householder reflector P0 with P0 b = beta e1
    let bv: Vec<f64> = (0..n).map(|i| b[(i, 0)]).collect();
    // beta with the sign opposite to b0 avoids cancellation in v = b - beta e1
    let beta = if bv[0] > 0.0 { -bn } else { bn };
    let mut v = bv.clone();
    v[0] -= beta;
    let vn2: f64 = v.iter().map(|x| x * x).sum();
    let p0 = DMatrix::from_fn(n, n, |i, j| {
        let id = if i == j { 1.0 } else { 0.0 };
        if vn2 > 0.0 {
            id - 2.0 * v[i] * v[j] / vn2
        } else {
            id
        }
    });
    let a1 = &p0 * to_na(a) * &p0;
    let hess = nalgebra::linalg::Hessenberg::new(a1);
    let (q1, h) = hess.unpack();
    let t = &p0 * &q1; // T^T A T = H, T^T b = beta e1 (q1 fixes e1)
                       // controllability: beta and the subdiagonal
    let tol = 1e-12 * an.max(bn);
    let mut log_den = beta.abs().ln();
    let mut sign_den = beta.signum();
    for i in 0..n.saturating_sub(1) {
        let s = h[(i + 1, i)];
        if s.abs() <= tol {
            return Err(uncontrollable_error(a, b));
        }
        log_den += s.abs().ln();
        sign_den *= s.signum();
    }
    // r = e_n^T p(H), rescaled
    let mut r = vec![0.0; n];
    r[n - 1] = 1.0;
    let mut log_scale = 0.0;
    let mul = |r: &[f64]| -> Vec<f64> {
        let mut out = vec![0.0; n];
        for (j, o) in out.iter_mut().enumerate() {
            let mut s = 0.0;
            for (i, ri) in r.iter().enumerate() {
                if *ri != 0.0 {
                    s += ri * h[(i, j)];
                }
            }
            *o = s;
        }
        out
    };
    for f in &factors {
        let rh = mul(&r);
        let next: Vec<f64> = match *f {
            Factor::Linear(l) => rh.iter().zip(&r).map(|(x, y)| x - l * y).collect(),
            Factor::Quadratic(s1, s0) => {
                let rhh = mul(&rh);
                (0..n).map(|j| rhh[j] + s1 * rh[j] + s0 * r[j]).collect()
            }
        };
        let nn = next.iter().map(|x| x * x).sum::<f64>().sqrt();
        if nn == 0.0 {
            r = next;
            break;
        }
        log_scale += nn.ln();
        r = next.iter().map(|x| x / nn).collect();
    }
    let factor = sign_den * (log_scale - log_den).exp();
    let kh = DMatrix::from_fn(1, n, |_, j| r[j] * factor);
    let k = from_na(&(kh * t.transpose()));
    let acl = a - b * &k;
    let info = pole_info(acl.as_ref(), poles);
    Ok((k, info))
}

/// The observer gain `L` (n x 1) with `eig(A - L c) = poles` for a
/// single-output pair `(c, A)`: [`place_single_input`] on the dual pair `(A^T, c^T)`.
///
/// # Errors
/// As [`place_single_input`] ([`DesignError::Uncontrollable`] reads "not observable").
pub fn place_observer(
    a: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    poles: &[(f64, f64)],
) -> Result<(Mat<f64>, PlaceInfo), DesignError> {
    check_shape("c", c, 1, a.ncols())?;
    match place_single_input(a.transpose(), c.transpose(), poles) {
        Ok((k, info)) => Ok((k.transpose().to_owned(), info)),
        Err(DesignError::Uncontrollable { mode, margin, .. }) => Err(DesignError::Uncontrollable {
            property: "observable",
            mode,
            margin,
        }),
        Err(e) => Err(e),
    }
}

enum Factor {
    Linear(f64),
    /// `s^2 + s1 s + s0`
    Quadratic(f64, f64),
}

fn real_factors(poles: &[(f64, f64)]) -> Result<Vec<Factor>, DesignError> {
    Ok(conjugate_pairs(poles)?
        .into_iter()
        .map(|(re, im)| {
            if im == 0.0 {
                Factor::Linear(re)
            } else {
                Factor::Quadratic(-2.0 * re, re * re + im * im)
            }
        })
        .collect())
}

/// The poles grouped into real ones `(re, 0)` and conjugate pairs, one
/// `(re, |im|)` per pair, in the order of first appearance.
///
/// # Errors
/// [`DesignError::InvalidParameter`] for a complex pole without its
/// conjugate (to `1e-12` relative).
pub(crate) fn conjugate_pairs(poles: &[(f64, f64)]) -> Result<Vec<(f64, f64)>, DesignError> {
    let mut used = vec![false; poles.len()];
    let mut out = Vec::new();
    for i in 0..poles.len() {
        if used[i] {
            continue;
        }
        used[i] = true;
        let (re, im) = poles[i];
        if im == 0.0 {
            out.push((re, 0.0));
            continue;
        }
        let tol = 1e-12 * (re.abs() + im.abs());
        let j = (0..poles.len())
            .find(|&j| !used[j] && (poles[j].0 - re).abs() <= tol && (poles[j].1 + im).abs() <= tol)
            .ok_or_else(|| {
                DesignError::InvalidParameter(format!(
                    "pole {} has no conjugate in the list",
                    fmt_complex(re, im)
                ))
            })?;
        used[j] = true;
        out.push((re, im.abs()));
    }
    Ok(out)
}

/// For each requested pole in order, the distance to its nearest achieved
/// eigenvalue not yet matched (infinite when none is left).
pub(crate) fn match_distances(poles: &[(f64, f64)], achieved: &[(f64, f64)]) -> Vec<f64> {
    let mut free = vec![true; achieved.len()];
    poles
        .iter()
        .map(|p| {
            let best = achieved
                .iter()
                .enumerate()
                .filter(|(k, _)| free[*k])
                .map(|(k, z)| (k, (z.0 - p.0).hypot(z.1 - p.1)))
                .min_by(|x, y| x.1.total_cmp(&y.1));
            match best {
                Some((k, d)) => {
                    free[k] = false;
                    d
                }
                None => f64::INFINITY,
            }
        })
        .collect()
}

fn pole_info(acl: MatRef<'_, f64>, poles: &[(f64, f64)]) -> PlaceInfo {
    let mut achieved = eigenvalues(acl);
    achieved.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    let worst = match_distances(poles, &achieved)
        .iter()
        .zip(poles)
        .fold(0.0f64, |w, (d, p)| w.max(d / p.0.hypot(p.1).max(1.0)));
    PlaceInfo {
        achieved,
        max_pole_error: worst,
    }
}

/// The PBH test of one pair: for each eigenvalue `lambda` of `A`, the
/// smallest singular value of `[A - lambda I, B]` relative to
/// `max(1, ||[A, B]||_F)`.
#[derive(Debug, Clone, PartialEq)]
pub struct PbhReport {
    /// `(re, im, margin)` per eigenvalue of `A`.
    pub modes: Vec<(f64, f64, f64)>,
    /// The tolerance used.
    pub tolerance: f64,
}

impl PbhReport {
    /// The modes whose margin is below the tolerance.
    pub fn failing(&self) -> Vec<(f64, f64, f64)> {
        self.modes
            .iter()
            .copied()
            .filter(|m| m.2 < self.tolerance)
            .collect()
    }
}

/// Default PBH tolerance: a mode fails when `sigma_min([A - lambda I, B])`
/// is below `1e-9 * max(1, ||[A, B]||_F)`. It is well above rounding
/// (`~ n eps ||A||`) and well below the margins of any pair one would
/// design for.
pub const PBH_TOLERANCE: f64 = 1e-9;

/// PBH controllability test of `(A, B)` (see [`PbhReport`]).
///
/// # Example
/// ```
/// // the second state is not reached by the input
/// let a = faer::mat![[-1.0, 0.0], [0.0, -2.0]];
/// let b = faer::mat![[1.0], [0.0]];
/// let rep = observer_design::pbh_controllability(a.as_ref(), b.as_ref(), observer_design::PBH_TOLERANCE);
/// let f = rep.failing();
/// assert_eq!(f.len(), 1);
/// assert!((f[0].0 + 2.0).abs() < 1e-12);
/// ```
pub fn pbh_controllability(a: MatRef<'_, f64>, b: MatRef<'_, f64>, tolerance: f64) -> PbhReport {
    let n = a.nrows();
    let m = b.ncols();
    let scale = (a.norm_l2().powi(2) + b.norm_l2().powi(2)).sqrt().max(1.0);
    let mut modes = Vec::with_capacity(n);
    for (re, im) in eigenvalues(a) {
        let lam = Complex::new(re, im);
        let mut mm = DMatrix::<Complex<f64>>::zeros(n, n + m);
        for i in 0..n {
            for j in 0..n {
                mm[(i, j)] = Complex::new(a[(i, j)], 0.0)
                    - if i == j { lam } else { Complex::new(0.0, 0.0) };
            }
            for j in 0..m {
                mm[(i, n + j)] = Complex::new(b[(i, j)], 0.0);
            }
        }
        let sv = mm.singular_values();
        let smin = sv.iter().copied().fold(f64::INFINITY, f64::min);
        modes.push((re, im, smin / scale));
    }
    PbhReport { modes, tolerance }
}

/// PBH observability test of `(C, A)`: controllability of `(A^T, C^T)`.
pub fn pbh_observability(a: MatRef<'_, f64>, c: MatRef<'_, f64>, tolerance: f64) -> PbhReport {
    pbh_controllability(a.transpose(), c.transpose(), tolerance)
}

fn uncontrollable_error(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> DesignError {
    let rep = pbh_controllability(a, b, PBH_TOLERANCE);
    let worst = rep
        .modes
        .iter()
        .copied()
        .min_by(|x, y| x.2.total_cmp(&y.2))
        .unwrap_or((0.0, 0.0, 0.0));
    DesignError::Uncontrollable {
        property: "controllable",
        mode: fmt_complex(worst.0, worst.1),
        margin: worst.2,
    }
}

/// Checks that `(A, B)` is controllable.
///
/// # Errors
/// [`DesignError::Uncontrollable`] naming the worst mode.
pub fn check_controllable(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Result<(), DesignError> {
    check_square("A", a)?;
    check_shape("B", b, a.nrows(), b.ncols())?;
    let rep = pbh_controllability(a, b, PBH_TOLERANCE);
    match rep.failing().into_iter().min_by(|x, y| x.2.total_cmp(&y.2)) {
        None => Ok(()),
        Some(w) => Err(DesignError::Uncontrollable {
            property: "controllable",
            mode: fmt_complex(w.0, w.1),
            margin: w.2,
        }),
    }
}

/// Checks that `(C, A)` is observable.
///
/// # Errors
/// [`DesignError::Uncontrollable`] (property "observable") naming the worst
/// mode.
pub fn check_observable(a: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Result<(), DesignError> {
    check_square("A", a)?;
    check_shape("C", c, c.nrows(), a.nrows())?;
    let rep = pbh_observability(a, c, PBH_TOLERANCE);
    match rep.failing().into_iter().min_by(|x, y| x.2.total_cmp(&y.2)) {
        None => Ok(()),
        Some(w) => Err(DesignError::Uncontrollable {
            property: "observable",
            mode: fmt_complex(w.0, w.1),
            margin: w.2,
        }),
    }
}
