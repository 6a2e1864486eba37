//! Theorem 1's sufficient condition, with every constant computed
//! (MODEL.md §4, the paper's (1-C3)).
//!
//! ```text
//! gamma > (lam_A + 2 lam_P lam_bar (||A|| + rho ||B||)) / (2 theta^{n-1} lam_O)
//! ```
//!
//! `P_i` is linear in `gamma` (`P_i = gamma P_i1(theta)`, `P_i1` the
//! solution for `gamma = 1`), so with `lam_P = gamma lam_P1` the condition
//! holds iff
//!
//! ```text
//! D(theta) = 2 theta^{n-1} lam_O - 2 lam_P1(theta) lam_bar (||A|| + rho ||B||) > 0
//! and gamma > gamma_min(theta) = max(lam_A, 0) / D(theta).
//! ```
//!
//! The condition is sufficient, not necessary: a loop can converge at a
//! `theta` far below `theta_min` (the example does).

use faer::Mat;
use rayon::prelude::*;

use crate::chain_gain;
use crate::highgain::chain_lam;
use crate::{design_node, lambda_op, Block, BlockSystem, DesignError, HighGainSettings};

/// The `theta`-independent constants of the condition (MODEL.md §4).
#[derive(Debug, Clone, PartialEq)]
pub struct Theorem1Constants {
    /// `lam_O`: the least eigenvalue of `L_Op + S_i` over every set and
    /// member ([`lambda_op`]).
    pub lam_o: f64,
    /// `lam_A = max_i sigma_max(A_ii + A_ii^T)`.
    pub lam_a: f64,
    /// `lam_bar = max_i |P_i| * max_{O_p in P_i} |O_p|`.
    pub lam_bar: f64,
    /// `||A||`, the spectral norm of the whole `A`.
    pub norm_a: f64,
    /// `||B||`, the spectral norm of `blockdiag(B_i)`.
    pub norm_b: f64,
    /// `rho = sqrt(2) max_i ||K_i||`, `K_i = [K_ij]_j` node `i`'s block row.
    pub rho: f64,
}

/// The condition evaluated at one `theta` and `gamma`.
#[derive(Debug, Clone, PartialEq)]
pub struct Theorem1Bound {
    /// The constants.
    pub constants: Theorem1Constants,
    /// `lam_P1 = max_i sigma_max(P_i1(theta))` at the `theta` used.
    pub lam_p1: f64,
    /// `D(theta)` at the `theta` used.
    pub d: f64,
    /// The least `theta >= 1` with `D(theta) > 0`; `None` if there is none
    /// up to [`THETA_SEARCH_MAX`].
    pub theta_min: Option<f64>,
    /// `gamma_min(theta)` at the `theta` used; `None` where `D(theta) <= 0`
    /// (no `gamma` satisfies the condition there).
    pub gamma_min: Option<f64>,
    /// `gamma / gamma_min`; `None` where `gamma_min` is.
    pub gamma_margin: Option<f64>,
}

/// The largest `theta` [`theorem1_bound`] searches for `theta_min`.
pub const THETA_SEARCH_MAX: f64 = 1e8;

/// Grid points per decade of the `theta_min` scan (then bisection).
const SCAN_PER_DECADE: usize = 8;

/// The largest singular value of a small dense matrix.
fn sigma_max(m: &Mat<f64>) -> f64 {
    if m.nrows() == 0 || m.ncols() == 0 {
        return 0.0;
    }
    m.singular_values()
        .map(|s| s.into_iter().fold(0.0, f64::max))
        .unwrap_or(f64::NAN)
}

/// `||A||` of the block-sparse `A`: a dense SVD up to 1,500 states, above
/// that [`weak_coupling_norm`] where it applies, else Lanczos on `A^T A` (to a relative change of 1e-12 of the largest
/// Ritz value; at most 300 steps and 256 MB of basis, short of which it
/// reports the last Ritz value, a lower bound).
fn block_norm(sys: &BlockSystem) -> f64 {
    if sys.n() * sys.nodes() > 1500 {
        if let Some(v) = weak_coupling_norm(sys) {
            return v;
        }
    }
    block_norm_above(sys, 1500)
}

/// `||A||` to 1e-9 when the couplings are weak: with `A = D + E`, `D` the
/// diagonal blocks, `||D|| - ||E|| <= ||A|| <= ||D|| + ||E||` and `||E|| <=
/// sqrt(||E||_1 ||E||_inf)`; when that bound on `||E||` is below 1e-9
/// `||D||` (the paper's example: couplings of 1e-8 against blocks of 80),
/// returns the upper end `||D|| + sqrt(||E||_1 ||E||_inf)`. `None` otherwise.
/// (Lanczos on a 10,000-node example took 2 s of a 3.5 s `cbdo design`.)
fn weak_coupling_norm(sys: &BlockSystem) -> Option<f64> {
    let n = sys.n();
    let dim = n * sys.nodes();
    let d = (0..sys.nodes())
        .map(|i| sigma_max(sys.a_ii(i)))
        .fold(0.0, f64::max);
    let (mut rows, mut cols) = (vec![0.0; dim], vec![0.0; dim]);
    for b in sys.a_blocks().iter().filter(|b| b.i != b.j) {
        for r in 0..n {
            for c in 0..n {
                let v = b.value[(r, c)].abs();
                rows[b.i * n + r] += v;
                cols[b.j * n + c] += v;
            }
        }
    }
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let e = (max(&rows) * max(&cols)).sqrt();
    (e <= 1e-9 * d).then_some(d + e)
}

/// [`block_norm`] with the dense SVD up to `dense` states.
fn block_norm_above(sys: &BlockSystem, dense: usize) -> f64 {
    let dim = sys.n() * sys.nodes();
    if dim <= dense {
        return sigma_max(&sys.dense_a());
    }
    let n = sys.n();
    // the non-zero entries once, as (row, column, value)
    let entries: Vec<(usize, usize, f64)> = sys
        .a_blocks()
        .iter()
        .flat_map(|b| {
            (0..n * n).filter_map(move |k| {
                let (r, c) = (k / n, k % n);
                let v = b.value[(r, c)];
                (v != 0.0).then_some((b.i * n + r, b.j * n + c, v))
            })
        })
        .collect();
    let apply = |v: &[f64], transpose: bool| {
        let mut out = vec![0.0; dim];
        for &(r, c, a) in &entries {
            if transpose {
                out[c] += a * v[r];
            } else {
                out[r] += a * v[c];
            }
        }
        out
    };
    // Lanczos on A^T A with full reorthogonalization: its largest Ritz value
    // converges from below, and fast even where the top singular values
    // cluster (the power iteration had not converged to 1e-12 after 2,000
    // steps on a 10,000-node example; Lanczos gets there in about 140)
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut q: Vec<f64> = (0..dim)
        .map(|k| 1.0 + 0.5 * ((k as f64) * 0.618_033_988_75).fract())
        .collect();
    let norm = dot(&q, &q).sqrt();
    q.iter_mut().for_each(|x| *x /= norm);
    let mut basis: Vec<Vec<f64>> = Vec::new();
    let (mut alpha, mut beta) = (Vec::<f64>::new(), Vec::<f64>::new());
    let mut last = 0.0;
    // at most 300 steps and 256 MB of basis
    let steps = dim.min(300).min((1usize << 25) / dim.max(1)).max(2);
    for _ in 0..steps {
        let mut w = apply(&apply(&q, false), true);
        let a = dot(&w, &q);
        basis.push(q);
        alpha.push(a);
        // two passes: one lets the loss of orthogonality grow by the
        // ratio |A^T A q| / |w| every step (measured: 0.38 after 24 steps,
        // and a Ritz value 4 % above the norm); twice is enough
        for _ in 0..2 {
            for b in &basis {
                let c = dot(&w, b);
                w.iter_mut().zip(b).for_each(|(x, y)| *x -= c * y);
            }
        }
        let t = Mat::from_fn(alpha.len(), alpha.len(), |i, j| {
            if i == j {
                alpha[i]
            } else if i == j + 1 {
                beta[j]
            } else if j == i + 1 {
                beta[i]
            } else {
                0.0
            }
        });
        let top = t
            .self_adjoint_eigenvalues(faer::Side::Lower)
            .map(|e| e.into_iter().fold(0.0, f64::max))
            .unwrap_or(f64::NAN);
        let b = dot(&w, &w).sqrt();
        if (top - last).abs() <= 1e-12 * top || b <= 1e-14 * top {
            return top.sqrt();
        }
        last = top;
        beta.push(b);
        q = w.into_iter().map(|x| x / b).collect();
    }
    last.sqrt()
}

/// The `theta`-independent constants (MODEL.md §4): `sets` the cover,
/// `k` the controller's blocks (`u = K x`).
pub fn theorem1_constants(
    sys: &BlockSystem,
    k: &[Block],
    comm: &cover_graph::CommNetwork,
    sets: &[Vec<u32>],
) -> Theorem1Constants {
    let nodes = sys.nodes();
    let lam_a = (0..nodes)
        .map(|i| {
            let a = sys.a_ii(i);
            sigma_max(&(a + a.transpose()))
        })
        .fold(0.0, f64::max);
    // |P_i| and max |O_p| over O_p in P_i
    let mut count = vec![0usize; nodes];
    let mut largest = vec![0usize; nodes];
    for set in sets {
        for &i in set {
            count[i as usize] += 1;
            largest[i as usize] = largest[i as usize].max(set.len());
        }
    }
    let lam_bar = (0..nodes)
        .map(|i| (count[i] * largest[i]) as f64)
        .fold(0.0, f64::max);
    let norm_b = sys.b_all().iter().map(sigma_max).fold(0.0, f64::max);
    let rho = std::f64::consts::SQRT_2 * gain_row_norm(sys, k);
    Theorem1Constants {
        lam_o: lambda_op(comm, sets),
        lam_a,
        lam_bar,
        norm_a: block_norm(sys),
        norm_b,
        rho,
    }
}

/// `max_i ||K_i||`, `K_i = [K_ij]_j` (the non-zero blocks side by side).
fn gain_row_norm(sys: &BlockSystem, k: &[Block]) -> f64 {
    let (m, n) = (sys.m(), sys.n());
    let mut rows: Vec<Vec<&Block>> = vec![Vec::new(); sys.nodes()];
    for b in k {
        if b.i < rows.len() {
            rows[b.i].push(b);
        }
    }
    rows.iter()
        .map(|row| {
            let wide = Mat::from_fn(m, n * row.len(), |r, c| row[c / n].value[(r, c % n)]);
            sigma_max(&wide)
        })
        .fold(0.0, f64::max)
}

/// `lam_P1(theta) = max_i sigma_max(P_i1(theta))` (`P_i` at `gamma = 1`,
/// in the design coordinates); `None` where some `Lam_i(theta)` is not
/// Hurwitz (the condition cannot hold there).
///
/// # Errors
/// Design errors other than [`DesignError::NotHurwitz`].
pub fn lam_p1(
    sys: &BlockSystem,
    settings: &HighGainSettings,
    theta: f64,
) -> Result<Option<f64>, DesignError> {
    P1Eval::new(sys, settings).eval(theta)
}

/// The largest state dimension of the allocation-free road of [`P1Eval`].
const SMALL: usize = 4;

/// `lam_P1(theta)` for many `theta` (the scan of [`theta_min`] evaluates
/// it about a hundred times).
///
/// Single-output nodes with `n <= 4` take a short road: their canonical
/// form `A_z = T A_ii T^{-1}` and `Hbar` once, then per `theta`
/// `Lam_i(theta)` as the design forms it, `P_i1` from the Kronecker form of
/// `P Lam + Lam^T P = -2 I` (`n^2` unknowns, Gaussian elimination on the
/// stack), and Hurwitz iff that `P_i1` is positive definite (Lyapunov's
/// theorem). The full design per node and `theta` (its observability test,
/// Schur form and a dozen small allocations) made `cbdo design` eight times
/// slower at 10,000 nodes. Other nodes run the full design at `gamma = 1`.
struct P1Eval<'a> {
    sys: &'a BlockSystem,
    settings: HighGainSettings,
    /// Per node: `(A_z row-major, Hbar)` on the short road.
    forms: Vec<Option<(Vec<f64>, Vec<f64>)>>,
}

impl<'a> P1Eval<'a> {
    fn new(sys: &'a BlockSystem, settings: &HighGainSettings) -> Self {
        let n = sys.n();
        let poles = settings.poles(n);
        let poles_ok = poles.len() == n && poles.iter().all(|&p| p < 0.0);
        let forms = (0..sys.nodes())
            .map(|i| {
                let (a, c) = (sys.a_ii(i), sys.c(i));
                (c.nrows() == 1 && n <= SMALL && poles_ok).then(|| {
                    // Lam at theta = 1 is A_z - Hbar e_1^T: recover A_z from it
                    let f = chain_lam(a, c, 1.0, &poles);
                    let hbar = chain_gain(&poles);
                    let az = (0..n * n)
                        .map(|k| {
                            let (r, col) = (k / n, k % n);
                            f.lam[(r, col)] + if col == 0 { hbar[r] } else { 0.0 }
                        })
                        .collect();
                    (az, hbar)
                })
            })
            .collect();
        P1Eval {
            sys,
            settings: settings.clone(),
            forms,
        }
    }

    fn node(&self, i: usize, theta: f64) -> Result<Option<f64>, DesignError> {
        if let Some((az, hbar)) = &self.forms[i] {
            return Ok(small_weight(az, hbar, theta));
        }
        let s = HighGainSettings {
            theta,
            gamma: Some(1.0),
            ..self.settings.clone()
        };
        match design_node(i, self.sys.a_ii(i), self.sys.c(i), &s) {
            Ok(d) => Ok(lyapunov_weight_of(&d.p)),
            Err(DesignError::NotHurwitz { .. }) => Ok(None),
            Err(e) => Err(e),
        }
    }

    fn eval(&self, theta: f64) -> Result<Option<f64>, DesignError> {
        let fold = |acc: Option<f64>, v: Option<f64>| Some(acc?.max(v?));
        let nodes = self.sys.nodes();
        if nodes < 2048 {
            let mut worst = Some(0.0);
            for i in 0..nodes {
                worst = fold(worst, self.node(i, theta)?);
            }
            return Ok(worst);
        }
        (0..nodes)
            .into_par_iter()
            .with_min_len(256)
            .map(|i| self.node(i, theta))
            .try_reduce(|| Some(0.0), |a, b| Ok(fold(a, b)))
    }
}

/// `sigma_max(P)`, `P Lam + Lam^T P = -2 I`, `Lam = theta^-1 Gamma (A_z -
/// L_z e_1^T) Gamma^-1` (MODEL.md §4), on the stack; `None` unless `P` is
/// positive definite.
fn small_weight(az: &[f64], hbar: &[f64], theta: f64) -> Option<f64> {
    let n = hbar.len();
    let mut lam = [0.0; SMALL * SMALL];
    for r in 0..n {
        for c in 0..n {
            let lz = if c == 0 {
                theta.powi(r as i32 + 1) * hbar[r]
            } else {
                0.0
            };
            // Gamma_r / Gamma_c = theta^(c - r)
            lam[r * n + c] = theta.powi(c as i32 - r as i32) * (az[r * n + c] - lz) / theta;
        }
    }
    // (Lam^T (x) I + I (x) Lam^T) vec(P) = vec(-2 I), vec column-major
    let m = n * n;
    let mut k = [0.0; SMALL * SMALL * SMALL * SMALL];
    let mut x = [0.0; SMALL * SMALL];
    for r in 0..m {
        let (ri, rj) = (r % n, r / n);
        for c in 0..m {
            let (ci, cj) = (c % n, c / n);
            let mut v = 0.0;
            if ri == ci {
                v += lam[cj * n + rj];
            }
            if rj == cj {
                v += lam[ci * n + ri];
            }
            k[r * m + c] = v;
        }
        x[r] = if ri == rj { -2.0 } else { 0.0 };
    }
    gauss_solve(&mut k[..m * m], &mut x[..m], m)?;
    let mut p = [0.0; SMALL * SMALL];
    for i in 0..n {
        for j in 0..n {
            p[i * n + j] = 0.5 * (x[i + j * n] + x[j + i * n]);
        }
    }
    small_spd_max_eig(&mut p[..n * n], n)
}

/// Solves `K x = b` in place (partial pivoting); `None` if singular.
fn gauss_solve(k: &mut [f64], b: &mut [f64], m: usize) -> Option<()> {
    for col in 0..m {
        let piv =
            (col..m).max_by(|&a, &c| k[a * m + col].abs().total_cmp(&k[c * m + col].abs()))?;
        if k[piv * m + col] == 0.0 || k[piv * m + col].is_nan() {
            return None;
        }
        if piv != col {
            for c in 0..m {
                k.swap(piv * m + c, col * m + c);
            }
            b.swap(piv, col);
        }
        for r in col + 1..m {
            let f = k[r * m + col] / k[col * m + col];
            for c in col..m {
                k[r * m + c] -= f * k[col * m + c];
            }
            b[r] -= f * b[col];
        }
    }
    for r in (0..m).rev() {
        let mut v = b[r];
        for c in r + 1..m {
            v -= k[r * m + c] * b[c];
        }
        b[r] = v / k[r * m + r];
    }
    b.iter().all(|v| v.is_finite()).then_some(())
}

/// The largest eigenvalue of a small symmetric `P` (cyclic Jacobi), `None`
/// unless `P` is positive definite (Cholesky).
fn small_spd_max_eig(p: &mut [f64], n: usize) -> Option<f64> {
    // Cholesky on a copy: positive definite or not
    let mut l = [0.0; SMALL * SMALL];
    for j in 0..n {
        let mut d = p[j * n + j];
        for k in 0..j {
            d -= l[j * n + k] * l[j * n + k];
        }
        if d <= 0.0 || d.is_nan() {
            return None;
        }
        l[j * n + j] = d.sqrt();
        for i in j + 1..n {
            let mut v = p[i * n + j];
            for k in 0..j {
                v -= l[i * n + k] * l[j * n + k];
            }
            l[i * n + j] = v / l[j * n + j];
        }
    }
    let scale: f64 = p.iter().map(|v| v * v).sum::<f64>().sqrt();
    for _sweep in 0..50 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| p[i * n + j] * p[i * n + j])
            .sum::<f64>()
            .sqrt();
        if off <= 1e-15 * scale {
            break;
        }
        for a in 0..n {
            for b in a + 1..n {
                let apq = p[a * n + b];
                if apq == 0.0 {
                    continue;
                }
                let tau = (p[b * n + b] - p[a * n + a]) / (2.0 * apq);
                let t = tau.signum() / (tau.abs() + (1.0 + tau * tau).sqrt());
                let t = if tau == 0.0 { 1.0 } else { t };
                let (c, s) = (1.0 / (1.0 + t * t).sqrt(), t / (1.0 + t * t).sqrt());
                for k in 0..n {
                    let (pka, pkb) = (p[k * n + a], p[k * n + b]);
                    p[k * n + a] = c * pka - s * pkb;
                    p[k * n + b] = s * pka + c * pkb;
                }
                for k in 0..n {
                    let (pak, pbk) = (p[a * n + k], p[b * n + k]);
                    p[a * n + k] = c * pak - s * pbk;
                    p[b * n + k] = s * pak + c * pbk;
                }
            }
        }
    }
    let top = (0..n).map(|i| p[i * n + i]).fold(0.0, f64::max);
    top.is_finite().then_some(top)
}

/// `sigma_max(P)` of a symmetric `P`, `None` unless it is positive definite.
fn lyapunov_weight_of(p: &Mat<f64>) -> Option<f64> {
    let e = p.self_adjoint_eigenvalues(faer::Side::Lower).ok()?;
    let lo = e.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = e.iter().copied().fold(0.0, f64::max);
    (lo > 0.0 && hi.is_finite()).then_some(hi)
}

/// `D(theta) = 2 theta^{n-1} lam_O - 2 lam_P1(theta) lam_bar (||A|| + rho ||B||)`,
/// with `lam_P1`; `-inf` where some `Lam_i(theta)` is not Hurwitz.
///
/// # Errors
/// As [`lam_p1`].
pub fn theorem1_d(
    sys: &BlockSystem,
    settings: &HighGainSettings,
    c: &Theorem1Constants,
    theta: f64,
) -> Result<(f64, f64), DesignError> {
    d_with(&P1Eval::new(sys, settings), c, theta)
}

fn d_with(eval: &P1Eval<'_>, c: &Theorem1Constants, theta: f64) -> Result<(f64, f64), DesignError> {
    let exponent = eval.sys.n() as i32 - 1;
    Ok(match eval.eval(theta)? {
        Some(p1) => {
            let d = 2.0 * theta.powi(exponent) * c.lam_o
                - 2.0 * p1 * c.lam_bar * (c.norm_a + c.rho * c.norm_b);
            (d, p1)
        }
        None => (f64::NEG_INFINITY, f64::NAN),
    })
}

/// The least `theta >= 1` with `D(theta) > 0`: a scan of
/// 8 points per decade up to [`THETA_SEARCH_MAX`] (no
/// monotonicity assumed), then bisection of the first bracket to a relative
/// width of 1e-9. `None` if `D <= 0` at every scanned point.
///
/// # Errors
/// As [`lam_p1`].
pub fn theta_min(
    sys: &BlockSystem,
    settings: &HighGainSettings,
    c: &Theorem1Constants,
) -> Result<Option<f64>, DesignError> {
    let eval = P1Eval::new(sys, settings);
    let d = |t: f64| d_with(&eval, c, t).map(|r| r.0);
    if d(1.0)? > 0.0 {
        return Ok(Some(1.0));
    }
    let decades = THETA_SEARCH_MAX.log10().round() as usize;
    let mut lo = 1.0;
    for k in 1..=decades * SCAN_PER_DECADE {
        let hi = 10f64.powf(k as f64 / SCAN_PER_DECADE as f64);
        if d(hi)? > 0.0 {
            let mut hi = hi;
            while hi / lo - 1.0 > 1e-9 {
                let mid = (lo * hi).sqrt();
                if d(mid)? > 0.0 {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return Ok(Some(hi));
        }
        lo = hi;
    }
    Ok(None)
}

/// Theorem 1's condition at the design's `theta` and `gamma`
/// (`settings.gamma()`), with `theta_min`.
///
/// # Errors
/// As [`lam_p1`].
///
/// # Example
/// ```
/// use observer_design::{decoupling_gains, microgrid_system, theorem1_bound, HighGainSettings, MicrogridParameters};
/// use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
/// let edges = EdgeList { edges: vec![(0, 1), (1, 2)] };
/// let phys = PhysicalNetwork::from_edges(3, &edges, false).unwrap();
/// let comm = CommNetwork::from_edges(3, &edges).unwrap();
/// let par = MicrogridParameters::random(3, 1);
/// let sys = microgrid_system(&phys, &par).unwrap();
/// let k = decoupling_gains(&sys, &par, None).unwrap();
/// let s = HighGainSettings { theta: 15.0, ..Default::default() };
/// let b = theorem1_bound(&sys, &k, &comm, &[vec![0, 1, 2]], &s).unwrap();
/// // sufficient, not necessary: theta = 15 is far below theta_min here
/// assert!(b.d < 0.0 && b.gamma_min.is_none() && b.theta_min.unwrap() > 15.0);
/// ```
pub fn theorem1_bound(
    sys: &BlockSystem,
    k: &[Block],
    comm: &cover_graph::CommNetwork,
    sets: &[Vec<u32>],
    settings: &HighGainSettings,
) -> Result<Theorem1Bound, DesignError> {
    let constants = theorem1_constants(sys, k, comm, sets);
    let (d, lam_p1) = theorem1_d(sys, settings, &constants, settings.theta)?;
    let theta_min = theta_min(sys, settings, &constants)?;
    let gamma_min = (d > 0.0).then(|| constants.lam_a.max(0.0) / d);
    let gamma_margin = gamma_min.map(|g| settings.gamma() / g);
    Ok(Theorem1Bound {
        constants,
        lam_p1,
        d,
        theta_min,
        gamma_min,
        gamma_margin,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{microgrid_system, MicrogridParameters};
    use cover_graph::{random_grid, PhysicalNetwork};

    /// The weak-coupling shortcut against the dense SVD, on the example.
    #[test]
    fn weak_coupling_norm_matches_the_dense_svd() {
        let edges = random_grid(600, 2.5, 7);
        let phys = PhysicalNetwork::from_edges(600, &edges, false).unwrap();
        let sys = microgrid_system(&phys, &MicrogridParameters::random(600, 3)).unwrap();
        let dense = block_norm_above(&sys, usize::MAX);
        let weak = weak_coupling_norm(&sys).expect("the example is weakly coupled");
        assert!(
            weak >= dense && weak - dense <= 1e-9 * dense,
            "{dense} {weak}"
        );
    }

    /// Lanczos against the dense SVD on an 800-node example (1,600
    /// states), where the top singular values cluster, and on a strongly
    /// coupled random system.
    #[test]
    fn lanczos_norm_matches_the_dense_svd() {
        let edges = random_grid(800, 2.5, 7);
        let phys = PhysicalNetwork::from_edges(800, &edges, false).unwrap();
        let par = MicrogridParameters::random(800, 3);
        let sys = microgrid_system(&phys, &par).unwrap();
        let dense = block_norm_above(&sys, usize::MAX);
        let lanczos = block_norm_above(&sys, 0);
        // from below, to 1e-10 (the stop is a relative change of 1e-12)
        assert!(lanczos <= dense * (1.0 + 1e-14), "{dense} {lanczos}");
        assert!(dense - lanczos <= 1e-10 * dense, "{dense} {lanczos}");
        // strong couplings: every block random in [-1, 1]
        let mut blocks = Vec::new();
        let mut x = 0.3f64;
        let mut next = || {
            x = (x * 3.7 + 0.1).fract();
            2.0 * x - 1.0
        };
        for &(u, v) in &edges.edges {
            for (i, j) in [(u, v), (v, u)] {
                blocks.push(Block {
                    i: i as usize,
                    j: j as usize,
                    value: Mat::from_fn(2, 2, |_, _| next()),
                });
            }
        }
        for i in 0..800 {
            blocks.push(Block {
                i,
                j: i,
                value: Mat::from_fn(2, 2, |_, _| next()),
            });
        }
        blocks.sort_by_key(|b| (b.i, b.j));
        blocks.dedup_by_key(|b| (b.i, b.j));
        let b = vec![faer::mat![[0.0], [1.0]]; 800];
        let c = vec![faer::mat![[1.0, 0.0]]; 800];
        let sys = BlockSystem::new(2, 1, 1, blocks, b, c).unwrap();
        let dense = block_norm_above(&sys, usize::MAX);
        let lanczos = block_norm_above(&sys, 0);
        // from below, to 1e-10 (the stop is a relative change of 1e-12)
        assert!(lanczos <= dense * (1.0 + 1e-14), "{dense} {lanczos}");
        assert!(dense - lanczos <= 1e-10 * dense, "{dense} {lanczos}");
    }

    /// The stack road of `lam_P1` against the full design (Bartels–Stewart
    /// and faer's eigenvalues) on every node, at several `theta`, with the
    /// non-Hurwitz case agreeing too.
    #[test]
    fn short_road_matches_the_full_design() {
        let edges = random_grid(200, 2.5, 2);
        let phys = PhysicalNetwork::from_edges(200, &edges, false).unwrap();
        let par = MicrogridParameters::random(200, 5);
        let sys = microgrid_system(&phys, &par).unwrap();
        let s = HighGainSettings::default();
        let eval = P1Eval::new(&sys, &s);
        assert!(eval.forms.iter().all(Option::is_some));
        for theta in [1.0, 1.7, 15.0, 3e3, 1e7] {
            for i in 0..sys.nodes() {
                let short = eval.node(i, theta).unwrap();
                let g = HighGainSettings {
                    theta,
                    gamma: Some(1.0),
                    ..s.clone()
                };
                let full = match design_node(i, sys.a_ii(i), sys.c(i), &g) {
                    Ok(d) => lyapunov_weight_of(&d.p),
                    Err(DesignError::NotHurwitz { .. }) => None,
                    Err(e) => panic!("{e}"),
                };
                match (short, full) {
                    (Some(a), Some(b)) => {
                        assert!((a - b).abs() <= 1e-10 * b, "{theta} {i}: {a} {b}")
                    }
                    (a, b) => assert_eq!(a.is_some(), b.is_some(), "{theta} {i}"),
                }
            }
        }
        // a node whose Lam is not Hurwitz: chain poles of the wrong sign
        // are refused earlier, so use an unstable A_z directly
        assert!(small_weight(&[0.0, 1.0, 5.0, 5.0], &[-3.0, 2.0], 1.0).is_none());
    }
}
