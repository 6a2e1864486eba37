//! Per-node high-gain observer design (MODEL.md §4).
//!
//! For gain `theta >= 1` and a single-output node whose `(A_ii, C_i)` is in
//! observability canonical form (`C_i = e_1^T`, `A_ii - A_c` non-zero only
//! in its last row, `A_c` the shift matrix):
//!
//! * `Gamma = diag(theta^{n-1}, ..., theta, 1)`;
//! * `Hbar` places the poles of the nominal chain `A_c - Hbar C_c` (default
//!   `-1, ..., -n`), independent of `theta` and `A_ii`;
//! * `L_i = diag(theta, ..., theta^n) Hbar`;
//! * `Lam_i = theta^{-1} Gamma (A_ii - L_i C_i) Gamma^{-1}`, required
//!   Hurwitz;
//! * `P_i` solves `P_i Lam_i + Lam_i^T P_i = -2 gamma I`;
//!   `Pt_i = Gamma^{-1} P_i Gamma`;
//! * `g = gamma theta^{n-1}`, `gamma = 100 theta^2` by default.
//!
//! A single-output node in other coordinates is designed in `z = T x`, `T`
//! the observability matrix (`L = T^{-1} L_z`, `Pt^{-1} = T^{-1} Pt_z^{-1} T`).
//!
//! Nodes with several outputs (MODEL.md asks for an LMI with decay rate
//! `alpha theta`) are designed here, without an SDP solver, by the dual
//! Riccati equation of the shifted pair `(A_ii + alpha theta I, C_i)`:
//! `L_i = X C_i^T` gives `A_ii - L_i C_i` a decay rate of at least
//! `alpha theta`; `Gamma = I`, `Lam_i = (A_ii - L_i C_i) / theta` and
//! `P_i`, `Pt_i = P_i` as above.

use faer::Mat;
use rayon::prelude::*;

use crate::{
    check_observable, solve_care, solve_lyapunov, spectral_abscissa, BlockSystem, CareSettings,
    DesignError, LyapunovMethod,
};

/// Settings of the high-gain design.
#[derive(Debug, Clone, PartialEq)]
pub struct HighGainSettings {
    /// The gain `theta >= 1`.
    pub theta: f64,
    /// The consensus weight `gamma`; `None` = the paper's `100 theta^2`.
    pub gamma: Option<f64>,
    /// Poles of the nominal chain `A_c - Hbar C_c` (real, negative);
    /// `None` = `-1, -2, ..., -n`.
    pub chain_poles: Option<Vec<f64>>,
    /// Decay rate factor `alpha` for multi-output nodes (rate `alpha theta`);
    /// positive (checked for every node).
    pub alpha: f64,
}

impl Default for HighGainSettings {
    fn default() -> Self {
        HighGainSettings {
            theta: 15.0,
            gamma: None,
            chain_poles: None,
            alpha: 1.0,
        }
    }
}

impl HighGainSettings {
    /// `gamma` in force.
    pub fn gamma(&self) -> f64 {
        self.gamma.unwrap_or(100.0 * self.theta * self.theta)
    }
    /// The nominal chain's poles for state dimension `n` (default
    /// `-1, ..., -n`).
    pub fn poles(&self, n: usize) -> Vec<f64> {
        self.chain_poles
            .clone()
            .unwrap_or_else(|| (1..=n).map(|k| -(k as f64)).collect())
    }
    /// The coupling gain `g = gamma theta^{n-1}`.
    pub fn coupling(&self, n: usize) -> f64 {
        self.gamma() * self.theta.powi(n as i32 - 1)
    }
}

/// The design of one node.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeDesign {
    /// `L_i` (n x p).
    pub l: Mat<f64>,
    /// `Pt_i^{-1}` (n x n).
    pub pt_inv: Mat<f64>,
    /// `P_i` (n x n), in the design coordinates.
    pub p: Mat<f64>,
    /// Spectral abscissa of `Lam_i(theta)` (negative).
    pub lam_abscissa: f64,
    /// Spectral abscissa of `A_ii - L_i C_i` (for single-output nodes
    /// `theta` times that of `Lam_i`, exact by similarity).
    pub error_abscissa: f64,
}

/// The nominal-chain gain `Hbar`: the coefficients of `prod_k (s - p_k)`
/// after the leading one (for poles `-1, -2`: `[3, 2]`).
pub fn chain_gain(poles: &[f64]) -> Vec<f64> {
    let mut c = vec![1.0];
    for &p in poles {
        let mut next = vec![0.0; c.len() + 1];
        for (k, &ck) in c.iter().enumerate() {
            next[k] += ck;
            next[k + 1] -= p * ck;
        }
        c = next;
    }
    c[1..].to_vec()
}

/// Designs node `node` with `(A_ii, C_i)`.
///
/// # Errors
/// [`DesignError::Unobservable`], [`DesignError::NotHurwitz`] (naming the
/// node and `theta`), [`DesignError::InvalidParameter`] for `theta < 1`,
/// a `gamma` or `alpha` that is not positive and finite, or bad poles.
///
/// # Example
/// ```
/// use observer_design::{design_node, HighGainSettings};
/// let a = faer::mat![[0.0, 1.0], [-1e-8, -66.0]];
/// let c = faer::mat![[1.0, 0.0]];
/// let d = design_node(0, &a, &c, &HighGainSettings { theta: 15.0, ..Default::default() }).unwrap();
/// // L = diag(theta, theta^2) [3, 2]
/// assert!((d.l[(0, 0)] - 45.0).abs() < 1e-12 && (d.l[(1, 0)] - 450.0).abs() < 1e-12);
/// assert!(d.lam_abscissa < 0.0);
/// ```
pub fn design_node(
    node: usize,
    a: &Mat<f64>,
    c: &Mat<f64>,
    s: &HighGainSettings,
) -> Result<NodeDesign, DesignError> {
    let theta = s.theta;
    if theta.is_nan() || theta < 1.0 || theta.is_infinite() {
        return Err(DesignError::InvalidParameter(format!(
            "theta must be >= 1, got {theta}"
        )));
    }
    let gamma = positive("gamma", s.gamma())?;
    positive("alpha", s.alpha)?;
    if check_observable(a.as_ref(), c.as_ref()).is_err() {
        return Err(DesignError::Unobservable { node });
    }
    if c.nrows() == 1 {
        single_output(node, a, c, s, gamma)
    } else {
        multi_output(node, a, c, s, gamma)
    }
}

/// `Lam_i(theta)` of a single-output node in the coordinates `z = T x`
/// (MODEL.md §4), with what the design maps back by.
pub(crate) struct ChainLam {
    /// `Lam = theta^-1 Gamma (A_z - L_z C_z) Gamma^-1`.
    pub lam: Mat<f64>,
    /// The diagonal of `Gamma`.
    pub gam: Vec<f64>,
    /// `L_z = diag(theta, ..., theta^n) Hbar`.
    pub lz: Mat<f64>,
    /// The observability matrix `T`.
    pub t: Mat<f64>,
    /// `T^-1`, `None` when `T = I`.
    pub tinv: Option<Mat<f64>>,
}

/// `Lam_i(theta)` of a single-output node, `poles` the nominal chain's.
pub(crate) fn chain_lam(a: &Mat<f64>, c: &Mat<f64>, theta: f64, poles: &[f64]) -> ChainLam {
    let n = a.nrows();
    let hbar = chain_gain(poles);
    // observability matrix T: z = T x puts (A, C) in observability canonical form
    let mut t = Mat::<f64>::zeros(n, n);
    let mut row = c.clone();
    for k in 0..n {
        for j in 0..n {
            t[(k, j)] = row[(0, j)];
        }
        row = &row * a;
    }
    let identity =
        (0..n).all(|i| (0..n).all(|j| (t[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs() <= 1e-15));
    let (az, tinv) = if identity {
        (a.clone(), None)
    } else {
        let lu = t.partial_piv_lu();
        let tinv = faer::linalg::solvers::DenseSolveCore::inverse(&lu);
        (&t * a * &tinv, Some(tinv))
    };
    let gam: Vec<f64> = (0..n).map(|k| theta.powi((n - 1 - k) as i32)).collect();
    let lz = Mat::from_fn(n, 1, |k, _| theta.powi(k as i32 + 1) * hbar[k]);
    // Lam = theta^-1 Gamma (Az - Lz Cz) Gamma^-1, Cz = e1^T
    let mut ez = az.clone();
    for k in 0..n {
        ez[(k, 0)] -= lz[(k, 0)];
    }
    let lam = Mat::from_fn(n, n, |i, j| gam[i] * ez[(i, j)] / gam[j] / theta);
    ChainLam {
        lam,
        gam,
        lz,
        t,
        tinv,
    }
}

/// `v` if it is positive and finite, else an `InvalidParameter` naming it.
fn positive(what: &str, v: f64) -> Result<f64, DesignError> {
    if v > 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(DesignError::InvalidParameter(format!(
            "{what} must be positive, got {v}"
        )))
    }
}

fn single_output(
    node: usize,
    a: &Mat<f64>,
    c: &Mat<f64>,
    s: &HighGainSettings,
    gamma: f64,
) -> Result<NodeDesign, DesignError> {
    let n = a.nrows();
    let theta = s.theta;
    let poles = s.poles(n);
    if poles.len() != n || poles.iter().any(|&p| p.is_nan() || p >= 0.0) {
        return Err(DesignError::InvalidParameter(format!(
            "need {n} negative chain poles, got {poles:?}"
        )));
    }
    let ChainLam {
        lam,
        gam,
        lz,
        t,
        tinv,
    } = chain_lam(a, c, theta, &poles);
    let lam_abscissa = spectral_abscissa(lam.as_ref());
    if lam_abscissa.is_nan() || lam_abscissa >= 0.0 {
        return Err(DesignError::NotHurwitz {
            node,
            theta,
            abscissa: lam_abscissa,
        });
    }
    let q = Mat::<f64>::identity(n, n) * (2.0 * gamma);
    let (p, _) = solve_lyapunov(lam.as_ref(), q.as_ref(), LyapunovMethod::BartelsStewart)?;
    // Pt^-1 = Gamma^-1 P^-1 Gamma
    let pinv = faer::linalg::solvers::DenseSolveCore::inverse(&p.partial_piv_lu());
    let pt_inv_z = Mat::from_fn(n, n, |i, j| pinv[(i, j)] * gam[j] / gam[i]);
    let (l, pt_inv) = match &tinv {
        None => (lz, pt_inv_z),
        Some(ti) => (ti * &lz, ti * &pt_inv_z * &t),
    };
    // A - L C = theta T^-1 Gamma^-1 Lam Gamma T: its abscissa is exactly
    // theta times Lam's (computing it from A - L C directly is ill-conditioned
    // at high gain)
    let error_abscissa = theta * lam_abscissa;
    Ok(NodeDesign {
        l,
        pt_inv,
        p,
        lam_abscissa,
        error_abscissa,
    })
}

fn multi_output(
    node: usize,
    a: &Mat<f64>,
    c: &Mat<f64>,
    s: &HighGainSettings,
    gamma: f64,
) -> Result<NodeDesign, DesignError> {
    let n = a.nrows();
    let theta = s.theta;
    let shift = s.alpha * theta;
    let ash = Mat::from_fn(n, n, |i, j| a[(j, i)] + if i == j { shift } else { 0.0 });
    let ct = c.transpose().to_owned();
    let q = Mat::<f64>::identity(n, n);
    let r = Mat::<f64>::identity(c.nrows(), c.nrows());
    let (x, _) = solve_care(
        ash.as_ref(),
        ct.as_ref(),
        q.as_ref(),
        r.as_ref(),
        &CareSettings::default(),
    )?;
    let l = &x * &ct;
    let e = a - &l * c;
    let lam = &e * (1.0 / theta);
    let lam_abscissa = spectral_abscissa(lam.as_ref());
    if lam_abscissa.is_nan() || lam_abscissa >= 0.0 {
        return Err(DesignError::NotHurwitz {
            node,
            theta,
            abscissa: lam_abscissa,
        });
    }
    let qq = Mat::<f64>::identity(n, n) * (2.0 * gamma);
    let (p, _) = solve_lyapunov(lam.as_ref(), qq.as_ref(), LyapunovMethod::BartelsStewart)?;
    let pt_inv = faer::linalg::solvers::DenseSolveCore::inverse(&p.partial_piv_lu());
    let error_abscissa = spectral_abscissa(e.as_ref());
    Ok(NodeDesign {
        l,
        pt_inv,
        p,
        lam_abscissa,
        error_abscissa,
    })
}

/// Designs every node of a system, in parallel (rayon). `N` small
/// independent problems: nothing of size `nN` is formed.
///
/// # Errors
/// The first node's error (lowest index) if any node fails.
pub fn design_nodes(
    sys: &BlockSystem,
    s: &HighGainSettings,
) -> Result<Vec<NodeDesign>, DesignError> {
    // small systems: not worth waking a thread pool
    if sys.nodes() < 2048 {
        return (0..sys.nodes())
            .map(|i| design_node(i, sys.a_ii(i), sys.c(i), s))
            .collect();
    }
    (0..sys.nodes())
        .into_par_iter()
        .with_min_len(256)
        .map(|i| design_node(i, sys.a_ii(i), sys.c(i), s))
        .collect()
}

/// `lambda_Op`: the minimum over the cover sets `O_p` and their members
/// `i` of the smallest eigenvalue of `L_Op + S_i`, `L_Op` the Laplacian of
/// the communication subgraph induced by `O_p` and `S_i` the diagonal with
/// a 1 at `i`'s position (MODEL.md §4, Theorem 1). Positive for every
/// valid cover (each set is connected).
pub fn lambda_op(comm: &cover_graph::CommNetwork, sets: &[Vec<u32>]) -> f64 {
    let one = |set: &Vec<u32>| {
        let k = set.len();
        let mut lap = Mat::<f64>::zeros(k, k);
        for (a, &u) in set.iter().enumerate() {
            for &v in comm.neighbors(u as usize) {
                if let Ok(b) = set.binary_search(&v) {
                    lap[(a, b)] -= 1.0;
                    lap[(a, a)] += 1.0;
                }
            }
        }
        (0..k)
            .map(|i| {
                let mut m = lap.clone();
                m[(i, i)] += 1.0;
                m.self_adjoint_eigenvalues(faer::Side::Lower)
                    .map(|e| e.into_iter().fold(f64::INFINITY, f64::min))
                    .unwrap_or(f64::NAN)
            })
            .fold(f64::INFINITY, f64::min)
    };
    if sets.len() < 2048 {
        return sets.iter().map(one).fold(f64::INFINITY, f64::min);
    }
    sets.par_iter().map(one).reduce(|| f64::INFINITY, f64::min)
}
