//! Linear matrix inequalities as conic programs.
//!
//! A small typed builder: scalar, symmetric-matrix and full-matrix
//! variables; affine matrix expressions ([`Affine`]) built from them with
//! constant left/right products, sums, transposes and `sym(E) = E + E^T`;
//! constraints `E ⪯ 0`, `E ⪰ eps I` and `E ⪯ -eps I`; a linear objective.
//! [`Lmi::lower`] turns it into the standard conic form
//! `min c^T x  s.t.  A x + s = b, s ∈ K` with `K` a product of PSD cones in
//! the scaled upper-triangle vectorisation ([`svec`]) — pure Rust, always
//! available. With the `lmi` cargo feature, `Lmi::solve` hands it to
//! clarabel (its PSD cones need BLAS/LAPACK: Debian's `libopenblas-dev`
//! and `libgfortran-12-dev`).
//!
//! Solver outcomes are kept apart from errors: an infeasible LMI is an
//! answer ([`LmiOutcome::Infeasible`]), a solver breakdown is an error.

use faer::Mat;

use crate::DesignError;

/// `svec(S)`: the upper triangle of the symmetric `S` in column-major
/// order, off-diagonal entries scaled by `sqrt(2)` (clarabel's PSD-triangle
/// layout). It is an isometry: `svec(A) · svec(B) = <A, B>_F`.
///
/// # Example
/// ```
/// let s = faer::mat![[1.0, 2.0], [2.0, 3.0]];
/// let v = observer_design::lmi::svec(s.as_ref());
/// assert!((v[0] - 1.0).abs() < 1e-15 && (v[1] - 2.0 * 2f64.sqrt()).abs() < 1e-15 && (v[2] - 3.0).abs() < 1e-15);
/// ```
pub fn svec(s: faer::MatRef<'_, f64>) -> Vec<f64> {
    let n = s.nrows();
    let mut v = Vec::with_capacity(n * (n + 1) / 2);
    for j in 0..n {
        for i in 0..=j {
            let x = 0.5 * (s[(i, j)] + s[(j, i)]);
            v.push(if i == j {
                x
            } else {
                std::f64::consts::SQRT_2 * x
            });
        }
    }
    v
}

/// The inverse of [`svec`].
///
/// # Panics
/// If `v.len()` is not a triangular number `n (n + 1) / 2`.
pub fn smat(v: &[f64]) -> Mat<f64> {
    let n = (((8 * v.len() + 1) as f64).sqrt() as usize - 1) / 2;
    assert_eq!(
        n * (n + 1) / 2,
        v.len(),
        "not a triangular number of entries"
    );
    let mut m = Mat::zeros(n, n);
    let mut k = 0;
    for j in 0..n {
        for i in 0..=j {
            let x = if i == j {
                v[k]
            } else {
                v[k] / std::f64::consts::SQRT_2
            };
            m[(i, j)] = x;
            m[(j, i)] = x;
            k += 1;
        }
    }
    m
}

/// Position in the svec layout of entry `(i, j)`, `i <= j`.
fn svec_index(i: usize, j: usize) -> usize {
    j * (j + 1) / 2 + i
}

/// A symmetric matrix variable (its scalar variables).
#[derive(Debug, Clone, PartialEq)]
pub struct SymVar {
    n: usize,
    /// scalar index of entry (i, j), i <= j, in svec order
    first: usize,
}

/// A full matrix variable.
#[derive(Debug, Clone, PartialEq)]
pub struct MatVar {
    rows: usize,
    cols: usize,
    first: usize,
    /// which entries are free (the others are fixed at 0)
    mask: Option<Vec<bool>>,
    index: Vec<usize>,
}

/// An affine matrix expression `C + sum_k x_k M_k`, stored sparsely as
/// `(variable, row, column, coefficient)` terms.
#[derive(Debug, Clone, PartialEq)]
pub struct Affine {
    rows: usize,
    cols: usize,
    constant: Mat<f64>,
    terms: Vec<(usize, usize, usize, f64)>,
}

impl Affine {
    /// A constant expression.
    pub fn constant(c: Mat<f64>) -> Self {
        Affine {
            rows: c.nrows(),
            cols: c.ncols(),
            constant: c,
            terms: Vec::new(),
        }
    }

    /// `A * self` for a constant `A`.
    pub fn left_mul(&self, a: &Mat<f64>) -> Self {
        assert_eq!(a.ncols(), self.rows, "A * E: inner sizes differ");
        let mut terms = Vec::with_capacity(self.terms.len() * a.nrows());
        for &(v, r, c, coef) in &self.terms {
            for i in 0..a.nrows() {
                let x = a[(i, r)] * coef;
                if x != 0.0 {
                    terms.push((v, i, c, x));
                }
            }
        }
        Affine {
            rows: a.nrows(),
            cols: self.cols,
            constant: a * &self.constant,
            terms,
        }
    }

    /// `self * B` for a constant `B`.
    pub fn right_mul(&self, b: &Mat<f64>) -> Self {
        assert_eq!(self.cols, b.nrows(), "E * B: inner sizes differ");
        let mut terms = Vec::with_capacity(self.terms.len() * b.ncols());
        for &(v, r, c, coef) in &self.terms {
            for j in 0..b.ncols() {
                let x = coef * b[(c, j)];
                if x != 0.0 {
                    terms.push((v, r, j, x));
                }
            }
        }
        Affine {
            rows: self.rows,
            cols: b.ncols(),
            constant: &self.constant * b,
            terms,
        }
    }

    /// `E^T`.
    pub fn transpose(&self) -> Self {
        Affine {
            rows: self.cols,
            cols: self.rows,
            constant: self.constant.transpose().to_owned(),
            terms: self
                .terms
                .iter()
                .map(|&(v, r, c, x)| (v, c, r, x))
                .collect(),
        }
    }

    /// `E + F`.
    pub fn add(&self, other: &Affine) -> Self {
        assert!(
            self.rows == other.rows && self.cols == other.cols,
            "E + F: sizes differ"
        );
        let mut terms = self.terms.clone();
        terms.extend_from_slice(&other.terms);
        Affine {
            rows: self.rows,
            cols: self.cols,
            constant: &self.constant + &other.constant,
            terms,
        }
    }

    /// `s E`.
    pub fn scale(&self, s: f64) -> Self {
        Affine {
            rows: self.rows,
            cols: self.cols,
            constant: &self.constant * s,
            terms: self
                .terms
                .iter()
                .map(|&(v, r, c, x)| (v, r, c, s * x))
                .collect(),
        }
    }

    /// `sym(E) = E + E^T`.
    pub fn sym(&self) -> Self {
        self.add(&self.transpose())
    }

    /// `E + s I`.
    pub fn add_identity(&self, s: f64) -> Self {
        let mut out = self.clone();
        for i in 0..self.rows.min(self.cols) {
            out.constant[(i, i)] += s;
        }
        out
    }

    /// The value at a solution `x`.
    pub fn value(&self, x: &[f64]) -> Mat<f64> {
        let mut m = self.constant.clone();
        for &(v, r, c, coef) in &self.terms {
            m[(r, c)] += coef * x[v];
        }
        m
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.rows
    }
}

/// One PSD constraint `sign * E ⪰ 0` (kept as the expression `sign E`).
#[derive(Debug, Clone)]
struct Psd(Affine);

/// The standard conic form `min c^T x s.t. A x + s = b, s ∈ PSD(n_1) x ...`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConicProblem {
    /// Number of scalar variables.
    pub variables: usize,
    /// Objective `c`.
    pub c: Vec<f64>,
    /// `A` as `(row, column, value)` triplets.
    pub a: Vec<(usize, usize, f64)>,
    /// `b`.
    pub b: Vec<f64>,
    /// Sizes `n_k` of the PSD cones, in order.
    pub cones: Vec<usize>,
}

/// What a solve found.
#[derive(Debug, Clone, PartialEq)]
pub enum LmiOutcome {
    /// Feasible (and optimal for the objective); `almost` when the solver
    /// reached only reduced accuracy.
    Solved {
        /// The scalar variables.
        x: Vec<f64>,
        /// Reduced accuracy.
        almost: bool,
    },
    /// The LMI has no solution (a certificate was found; `almost`: reduced accuracy).
    Infeasible {
        /// Reduced accuracy.
        almost: bool,
    },
    /// The objective is unbounded below.
    Unbounded,
}

/// Diagnostics of an LMI solve.
#[derive(Debug, Clone, PartialEq)]
pub struct LmiInfo {
    /// Scalar variables.
    pub variables: usize,
    /// Rows of the conic constraint (sum of `n_k (n_k + 1) / 2`).
    pub constraint_rows: usize,
    /// Solver iterations.
    pub iterations: u32,
    /// Solve time in seconds.
    pub seconds: f64,
}

/// An LMI problem under construction.
#[derive(Debug, Clone, Default)]
pub struct Lmi {
    variables: usize,
    objective: Vec<(usize, f64)>,
    constraints: Vec<Psd>,
}

impl Lmi {
    /// An empty problem.
    pub fn new() -> Self {
        Self::default()
    }

    /// A scalar variable (its index).
    pub fn scalar(&mut self) -> usize {
        self.variables += 1;
        self.variables - 1
    }

    /// A symmetric `n x n` matrix variable.
    pub fn sym_var(&mut self, n: usize) -> SymVar {
        let first = self.variables;
        self.variables += n * (n + 1) / 2;
        SymVar { n, first }
    }

    /// A full `rows x cols` matrix variable; with `mask`, only the entries
    /// marked true are free (the others are zero), e.g. a sparsity pattern.
    pub fn mat_var(&mut self, rows: usize, cols: usize, mask: Option<Vec<bool>>) -> MatVar {
        let first = self.variables;
        let mut index = vec![usize::MAX; rows * cols];
        let mut k = first;
        for (e, idx) in index.iter_mut().enumerate() {
            if mask.as_ref().is_none_or(|m| m[e]) {
                *idx = k;
                k += 1;
            }
        }
        self.variables = k;
        MatVar {
            rows,
            cols,
            first,
            mask,
            index,
        }
    }

    /// The expression of a symmetric variable.
    pub fn sym(&self, v: &SymVar) -> Affine {
        let mut terms = Vec::with_capacity(v.n * v.n);
        for j in 0..v.n {
            for i in 0..v.n {
                let k = v.first
                    + if i <= j {
                        svec_index(i, j)
                    } else {
                        svec_index(j, i)
                    };
                terms.push((k, i, j, 1.0));
            }
        }
        Affine {
            rows: v.n,
            cols: v.n,
            constant: Mat::zeros(v.n, v.n),
            terms,
        }
    }

    /// The expression of a full variable.
    pub fn mat(&self, v: &MatVar) -> Affine {
        let mut terms = Vec::new();
        for i in 0..v.rows {
            for j in 0..v.cols {
                let k = v.index[i * v.cols + j];
                if k != usize::MAX {
                    terms.push((k, i, j, 1.0));
                }
            }
        }
        let _ = (&v.mask, v.first);
        Affine {
            rows: v.rows,
            cols: v.cols,
            constant: Mat::zeros(v.rows, v.cols),
            terms,
        }
    }

    /// Value of a symmetric variable at a solution.
    pub fn sym_value(&self, v: &SymVar, x: &[f64]) -> Mat<f64> {
        self.sym(v).value(x)
    }

    /// Value of a full variable at a solution.
    pub fn mat_value(&self, v: &MatVar, x: &[f64]) -> Mat<f64> {
        self.mat(v).value(x)
    }

    fn check_square(e: &Affine) -> Result<(), DesignError> {
        if e.rows != e.cols {
            return Err(DesignError::InvalidParameter(format!(
                "an LMI needs a square expression, got {}x{}",
                e.rows, e.cols
            )));
        }
        Ok(())
    }

    /// `E ⪯ 0`.
    ///
    /// # Errors
    /// A non-square expression.
    pub fn nsd(&mut self, e: &Affine) -> Result<(), DesignError> {
        Self::check_square(e)?;
        self.constraints.push(Psd(e.scale(-1.0)));
        Ok(())
    }

    /// `E ⪯ -eps I` (strict `E ≺ 0` with margin `eps`).
    ///
    /// # Errors
    /// A non-square expression.
    pub fn negative_definite(&mut self, e: &Affine, eps: f64) -> Result<(), DesignError> {
        self.nsd(&e.add_identity(eps))
    }

    /// `E ⪰ eps I`.
    ///
    /// # Errors
    /// A non-square expression.
    pub fn psd_at_least(&mut self, e: &Affine, eps: f64) -> Result<(), DesignError> {
        Self::check_square(e)?;
        self.constraints.push(Psd(e.add_identity(-eps)));
        Ok(())
    }

    /// Adds `w * trace(E)` of a square expression to the (minimised)
    /// objective.
    pub fn minimize_trace(&mut self, e: &Affine, w: f64) {
        for &(v, r, c, x) in &e.terms {
            if r == c {
                self.objective.push((v, w * x));
            }
        }
    }

    /// The conic form: every constraint `S(x) = C + sum x_k M_k ⪰ 0`
    /// becomes `s = svec(S(x))`, i.e. `A x + s = b` with `b = svec(C)` and
    /// the columns of `A` the `-svec(M_k)`.
    pub fn lower(&self) -> ConicProblem {
        let mut c = vec![0.0; self.variables];
        for &(v, w) in &self.objective {
            c[v] += w;
        }
        let mut a = Vec::new();
        let mut b = Vec::new();
        let mut cones = Vec::new();
        let mut row0 = 0;
        for Psd(e) in &self.constraints {
            let n = e.rows;
            b.extend(svec(e.constant.as_ref()));
            // sum entries (i, j) and (j, i) into the svec slot of (min, max)
            let mut acc: std::collections::BTreeMap<(usize, usize), f64> =
                std::collections::BTreeMap::new();
            for &(v, r, cc, x) in &e.terms {
                let (i, j) = if r <= cc { (r, cc) } else { (cc, r) };
                let w = if i == j {
                    x
                } else {
                    0.5 * x * std::f64::consts::SQRT_2
                };
                *acc.entry((row0 + svec_index(i, j), v)).or_insert(0.0) -= w;
            }
            a.extend(
                acc.into_iter()
                    .filter(|(_, x)| *x != 0.0)
                    .map(|((r, v), x)| (r, v, x)),
            );
            cones.push(n);
            row0 += n * (n + 1) / 2;
        }
        ConicProblem {
            variables: self.variables,
            c,
            a,
            b,
            cones,
        }
    }

    /// Solves with clarabel (feature `lmi`). For problems with PSD blocks
    /// beyond about 20 x 20 clarabel's faer direct solver is used (about 8x
    /// faster than its default here).
    ///
    /// # Errors
    /// [`DesignError::InvalidParameter`] when clarabel rejects the data or
    /// stops without an answer (iteration/time limit, numerical error,
    /// insufficient progress), naming its status.
    #[cfg(feature = "lmi")]
    pub fn solve(&self) -> Result<(LmiOutcome, LmiInfo), DesignError> {
        use clarabel::algebra::CscMatrix;
        use clarabel::solver::{
            DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
        };
        let p = self.lower();
        let m = p.b.len();
        let nv = p.variables;
        // CSC of A
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nv];
        for &(r, c, x) in &p.a {
            cols[c].push((r, x));
        }
        let mut colptr = vec![0usize];
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        for col in &mut cols {
            col.sort_by_key(|e| e.0);
            for &(r, x) in col.iter() {
                rowval.push(r);
                nzval.push(x);
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(m, nv, colptr, rowval, nzval);
        let pm = CscMatrix::zeros((nv, nv));
        let cones: Vec<SupportedConeT<f64>> = p
            .cones
            .iter()
            .map(|&n| SupportedConeT::PSDTriangleConeT(n))
            .collect();
        let big = p.cones.iter().any(|&n| n > 20);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .direct_solve_method(if big {
                "faer".to_string()
            } else {
                "qdldl".to_string()
            })
            .build()
            .map_err(|e| DesignError::InvalidParameter(format!("clarabel settings: {e:?}")))?;
        let t0 = std::time::Instant::now();
        let mut solver =
            DefaultSolver::new(&pm, &p.c, &a, &p.b, &cones, settings).map_err(|e| {
                DesignError::InvalidParameter(format!("clarabel rejected the problem: {e:?}"))
            })?;
        solver.solve();
        let info = LmiInfo {
            variables: nv,
            constraint_rows: m,
            iterations: solver.info.iterations,
            seconds: t0.elapsed().as_secs_f64(),
        };
        let x = solver.solution.x.clone();
        let outcome = match solver.solution.status {
            SolverStatus::Solved => LmiOutcome::Solved { x, almost: false },
            SolverStatus::AlmostSolved => LmiOutcome::Solved { x, almost: true },
            SolverStatus::PrimalInfeasible => LmiOutcome::Infeasible { almost: false },
            SolverStatus::AlmostPrimalInfeasible => LmiOutcome::Infeasible { almost: true },
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                LmiOutcome::Unbounded
            }
            s @ (SolverStatus::Unsolved
            | SolverStatus::MaxIterations
            | SolverStatus::MaxTime
            | SolverStatus::NumericalError
            | SolverStatus::InsufficientProgress
            | SolverStatus::CallbackTerminated) => {
                return Err(DesignError::InvalidParameter(format!(
                    "clarabel stopped without an answer: {s:?}"
                )));
            }
        };
        Ok((outcome, info))
    }
}

/// A Lyapunov certificate by LMI: `min trace(P)` s.t. `P ⪰ eps I`,
/// `Lam^T P + P Lam ⪯ -2 gamma I`. For a Hurwitz `Lam` the optimum is the
/// solution of `Lam^T P + P Lam = -2 gamma I` (every feasible `P` is above
/// it), which cross-checks the LMI layer against the direct solver.
///
/// # Errors
/// As [`Lmi::solve`].
#[cfg(feature = "lmi")]
pub fn lyapunov_certificate(
    lam: &Mat<f64>,
    gamma: f64,
) -> Result<(Option<Mat<f64>>, LmiInfo), DesignError> {
    let n = lam.nrows();
    let mut l = Lmi::new();
    let p = l.sym_var(n);
    let pe = l.sym(&p);
    l.psd_at_least(&pe, 1e-9)?;
    let lhs = pe.right_mul(lam).sym();
    l.nsd(&lhs.add_identity(2.0 * gamma))?;
    l.minimize_trace(&pe, 1.0);
    let (out, info) = l.solve()?;
    Ok((
        match out {
            LmiOutcome::Solved { x, .. } => Some(l.sym_value(&p, &x)),
            _ => None,
        },
        info,
    ))
}

/// An observer gain with guaranteed decay rate `alpha`: `P ⪰ I`,
/// `sym(P A - W C) + 2 alpha P ⪯ 0`; `L = P^{-1} W` makes `A - L C` decay at
/// least as `e^{-alpha t}` (works for several outputs). `None` if the LMI
/// is infeasible (no such gain).
///
/// # Errors
/// As [`Lmi::solve`].
#[cfg(feature = "lmi")]
pub fn observer_gain_lmi(
    a: &Mat<f64>,
    c: &Mat<f64>,
    alpha: f64,
) -> Result<(Option<Mat<f64>>, LmiInfo), DesignError> {
    let (n, p_out) = (a.nrows(), c.nrows());
    let mut l = Lmi::new();
    let p = l.sym_var(n);
    let w = l.mat_var(n, p_out, None);
    let pe = l.sym(&p);
    let we = l.mat(&w);
    // the LMI is homogeneous in (P, W): normalise with P ⪰ I
    l.psd_at_least(&pe, 1.0)?;
    l.minimize_trace(&pe, 1.0);
    let core = pe
        .right_mul(a)
        .add(&we.right_mul(c).scale(-1.0))
        .sym()
        .add(&pe.scale(2.0 * alpha));
    l.nsd(&core)?;
    let (out, info) = l.solve()?;
    let LmiOutcome::Solved { x, .. } = out else {
        return Ok((None, info));
    };
    let pv = l.sym_value(&p, &x);
    let wv = l.mat_value(&w, &x);
    let lu = pv.partial_piv_lu();
    Ok((Some(faer::linalg::solvers::Solve::solve(&lu, &wv)), info))
}

/// A structured state feedback that respects the physical network:
/// block-diagonal `X ⪰ I` (one `n x n` block per node), `Y` with the
/// block sparsity of `N_i ∪ {i}`, `sym(A X + B Y) ⪯ -1e-3 I`; `K = Y X^{-1}`
/// (so `A + B K` is Hurwitz and `K_ij = 0` outside `N_i ∪ {i}`, since `X`
/// is block diagonal). `None` if infeasible.
///
/// # Errors
/// As [`Lmi::solve`].
#[cfg(feature = "lmi")]
pub fn structured_feedback(
    sys: &crate::BlockSystem,
) -> Result<(Option<Vec<crate::Block>>, LmiInfo), DesignError> {
    let (n, m, nodes) = (sys.n(), sys.m(), sys.nodes());
    let a = sys.dense_a();
    let b = sys.dense_b();
    let phys = sys.physical_network();
    let mut l = Lmi::new();
    let blocks: Vec<SymVar> = (0..nodes).map(|_| l.sym_var(n)).collect();
    let mut mask = vec![false; m * nodes * n * nodes];
    for i in 0..nodes {
        let mut cols: Vec<usize> = phys.neighbors(i).iter().map(|&j| j as usize).collect();
        cols.push(i);
        for j in cols {
            for r in 0..m {
                for c in 0..n {
                    mask[(i * m + r) * (n * nodes) + j * n + c] = true;
                }
            }
        }
    }
    let y = l.mat_var(m * nodes, n * nodes, Some(mask));
    // X as one expression: block-diagonal placement of the node blocks
    let mut x_terms = Vec::new();
    for (k, bv) in blocks.iter().enumerate() {
        let e = l.sym(bv);
        for &(v, r, c, w) in &e.terms {
            x_terms.push((v, k * n + r, k * n + c, w));
        }
        // homogeneous in (X, Y): normalise with X_i ⪰ I
        l.psd_at_least(&e, 1.0)?;
        l.minimize_trace(&e, 1.0);
    }
    let xe = Affine {
        rows: n * nodes,
        cols: n * nodes,
        constant: Mat::zeros(n * nodes, n * nodes),
        terms: x_terms,
    };
    let ye = l.mat(&y);
    let core = xe.left_mul(&a).add(&ye.left_mul(&b)).sym();
    l.negative_definite(&core, 1e-6)?;
    let (out, info) = l.solve()?;
    let LmiOutcome::Solved { x, .. } = out else {
        return Ok((None, info));
    };
    let mut k_blocks = Vec::new();
    let yv = l.mat_value(&y, &x);
    for i in 0..nodes {
        let mut cols: Vec<usize> = phys.neighbors(i).iter().map(|&j| j as usize).collect();
        cols.push(i);
        cols.sort_unstable();
        for j in cols {
            let xj = l.sym_value(&blocks[j], &x);
            let xinv = faer::linalg::solvers::DenseSolveCore::inverse(&xj.partial_piv_lu());
            let yij = Mat::from_fn(m, n, |r, c| yv[(i * m + r, j * n + c)]);
            k_blocks.push(crate::Block {
                i,
                j,
                value: &yij * &xinv,
            });
        }
    }
    Ok((Some(k_blocks), info))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svec_is_an_isometry_and_smat_inverts_it() {
        let a = faer::mat![[1.0, -2.0, 0.5], [-2.0, 3.0, 4.0], [0.5, 4.0, -1.0]];
        let b = faer::mat![[2.0, 1.0, 0.0], [1.0, -1.0, 3.0], [0.0, 3.0, 5.0]];
        let (va, vb) = (svec(a.as_ref()), svec(b.as_ref()));
        let dot: f64 = va.iter().zip(&vb).map(|(x, y)| x * y).sum();
        let frob: f64 = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| a[(i, j)] * b[(i, j)])
            .sum();
        assert!((dot - frob).abs() < 1e-13);
        assert!((smat(&va) - &a).norm_l2() < 1e-15);
        // order: (0,0), (0,1), (1,1), (0,2), (1,2), (2,2)
        assert!((va[3] - 0.5 * std::f64::consts::SQRT_2).abs() < 1e-15);
        assert!((va[4] - 4.0 * std::f64::consts::SQRT_2).abs() < 1e-15);
    }

    #[test]
    fn lowering_reproduces_the_expression() {
        // S(x) = C + x0 M0 + ...: b - A x must equal svec(S(x)) for any x
        let mut l = Lmi::new();
        let p = l.sym_var(2);
        let w = l.mat_var(2, 1, None);
        let a = faer::mat![[0.0, 1.0], [-2.0, -3.0]];
        let c = faer::mat![[1.0, 0.0]];
        let pe = l.sym(&p);
        let e = pe
            .right_mul(&a)
            .add(&l.mat(&w).right_mul(&c).scale(-1.0))
            .sym()
            .add_identity(0.7);
        l.nsd(&e).unwrap();
        let prob = l.lower();
        let x = [0.3, -1.2, 2.5, 0.4, -0.9];
        let mut s = prob.b.clone();
        for &(r, cc, v) in &prob.a {
            s[r] -= v * x[cc];
        }
        let want = svec(e.value(&x).as_ref())
            .iter()
            .map(|v| -v)
            .collect::<Vec<_>>();
        for (p, q) in s.iter().zip(&want) {
            assert!((p - q).abs() < 1e-13, "{s:?} vs {want:?}");
        }
        assert_eq!(prob.cones, vec![2]);
    }
}
