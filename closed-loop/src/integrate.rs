//! Time integration: the [`Integrator`] seam, a variable-order BDF with
//! error control and a sparse LU ([`Bdf`]), and fixed-step RK4 ([`Rk4`])
//! for validation.
//!
//! [`Bdf`] is the numerical differentiation formulas of orders 1–5
//! (Shampine & Reichelt's NDF, as in MATLAB's `ode15s` and scipy's `BDF`):
//! L-stable at order 1 and 2 and A(α)-stable above, quasi-constant step
//! size with the modified divided differences, local error estimate from
//! the Newton correction, order and step selection after `order + 1` equal
//! steps. The Newton matrix `I - c J` uses the system's exact sparse
//! Jacobian, either whole (faer's sparse LU, symbolic analysis once) or,
//! when the system names blocks that carry its stiff couplings
//! ([`OdeSystem::coupling_blocks`]), its block-diagonal part as a
//! block-Jacobi matrix, factorised block by block by the crate's own
//! fixed-order LU (only the blocks that changed; faer's pivoting LU when a
//! pivot is refused). Step-size increases below 20 % are not taken, and a
//! step at most `refactor_ratio` longer than the factorised one is snapped
//! to it, so that one factorisation serves many steps. A piecewise-linear
//! system ([`OdeSystem::linear_piece`]) then costs one right-hand side and
//! one solve per step: with the exact matrix on the Jacobian's piece the
//! Newton equation is affine and solved in one correction; with the
//! block-Jacobi matrix of the block LU the first correction is accepted
//! from the contraction rate measured on earlier steps (with a margin of
//! 10).
//!
//! A system with clamps `sat(w_k)`, `w = S y` ([`OdeSystem::clamps`])
//! has a kink at every switch: `y''` jumps by `± b_k w_k'`. A multistep
//! method's differences, made on the old piece, do not follow it, so a
//! step across a switch would commit an error of the order of the jump
//! times `h^2` that its error estimate under-reports. [`Bdf`] therefore
//! finds, after each step, the clamps whose state changed, locates each
//! crossing on the step's interpolating polynomial of `w_k` (bisection),
//! and moves the differences to the new piece — the past values gain
//! `jump (s - t*)^2 / 2`, which changes the first three differences — and
//! the step's solution with them, by one solve with the Newton matrix (the
//! Newton equation being affine on the piece). The dense output subtracts
//! the quadratic again before each switch.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuRef, NumericLu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, Par};

use crate::block_lu::{BlockLu, Correction};
use crate::team;

/// A first-order system `y' = f(t, y)` with a sparse Jacobian of fixed
/// pattern (compressed sparse columns, diagonal included).
pub trait OdeSystem {
    /// State dimension.
    fn dim(&self) -> usize;
    /// `dy = f(t, y)`.
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]);
    /// The Jacobian pattern: column pointers and row indices (sorted in
    /// each column; every diagonal entry present).
    fn jacobian_pattern(&self) -> (&[usize], &[usize]);
    /// The Jacobian values at `(t, y)` in pattern order.
    fn jacobian(&self, t: f64, y: &[f64], values: &mut [f64]);
    /// For a piecewise linear system: writes into `piece` what identifies
    /// the linear piece `y` lies in (two states with equal identifiers
    /// have the same Jacobian) and returns `true`. The default, for
    /// systems that are not piecewise linear, returns `false`, which is
    /// always safe.
    fn linear_piece(&self, _y: &[f64], _piece: &mut Vec<i8>) -> bool {
        false
    }
    /// `dy = f(t, y)` and [`OdeSystem::linear_piece`] of `y` in one call.
    /// A system whose right-hand side computes what identifies its piece
    /// on the way (a saturated loop's clamp arguments) overrides it to
    /// share that work; the default calls the two.
    fn rhs_and_piece(&self, t: f64, y: &[f64], dy: &mut [f64], piece: &mut Vec<i8>) -> bool {
        self.rhs(t, y, dy);
        self.linear_piece(y, piece)
    }
    /// A partition of the state into blocks that carry the stiff couplings
    /// (the couplings between blocks being mild), for the block-Jacobi
    /// Newton solver; `None` if there is none.
    fn coupling_blocks(&self) -> Option<Vec<Vec<usize>>> {
        None
    }
    /// The clamps of a piecewise-linear system (see [`Clamps`]); `None`
    /// (the default) for a system without.
    fn clamps(&self) -> Option<&dyn Clamps> {
        None
    }
}

/// The clamps of a piecewise-linear system `y' = A y + sum_k b_k sat(w_k)
/// + c` whose pieces are cut where a clamp argument `w = S y` crosses
/// `±level`: with them, [`Bdf`] locates every crossing inside a step and
/// moves its differences to the new piece (see [`Bdf::locate_switches`]).
/// A system offers them through [`OdeSystem::clamps`].
pub trait Clamps {
    /// The number of clamps.
    fn count(&self) -> usize;
    /// `w_k = (S y)_k` (linear in `y`: it is also applied to differences
    /// of states).
    fn value(&self, k: usize, y: &[f64]) -> f64;
    /// `w = S y` (all clamps; by default one [`Clamps::value`] each).
    fn values(&self, y: &[f64], w: &mut [f64]) {
        for (k, wk) in w.iter_mut().enumerate() {
            *wk = self.value(k, y);
        }
    }
    /// The clamp level (`sat(w) = w.clamp(-level, level)`).
    fn level(&self) -> f64;
    /// The entries `(row, value)` of the column `b_k` through which clamp
    /// `k` enters `f`, into `out` (cleared first).
    fn column(&self, k: usize, out: &mut Vec<(usize, f64)>);
    /// Whether the system's linear piece ([`OdeSystem::linear_piece`]) is
    /// the clamps' states, [`clamp_state`]`(w_k, level)` for every `k` in
    /// order. [`Bdf`] then takes the piece of a Newton iterate from the
    /// clamp arguments it needs there anyway (one product `S y` instead of
    /// two). Default `false`.
    fn pieces_are_clamp_states(&self) -> bool {
        false
    }
}

/// How [`Bdf`] solves its Newton systems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NewtonSolver {
    /// Block-Jacobi when the system offers blocks, falling back to the
    /// sparse LU for the rest of the run after two consecutive Newton
    /// failures with a fresh Jacobian.
    #[default]
    Auto,
    /// Always the exact sparse LU of `I - c J`.
    SparseLu,
    /// Always block-Jacobi (modified Newton with the block-diagonal part
    /// of `I - c J`, factorised block by block; fill stays inside the
    /// blocks); needs [`OdeSystem::coupling_blocks`].
    BlockJacobi,
}

/// Evaluation of the solution inside the last step (`Sync`: an observer
/// may evaluate parts of it on several threads).
pub trait DenseOutput: Sync {
    /// `y(t)` restricted to the components `range`, into `out`.
    fn eval(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]);
    /// `y(t_k)` restricted to `range` for every `t_k` of `ts`, into `out`:
    /// `ts.len()` blocks of `range.len()` entries, one per time, each with
    /// the bits [`Self::eval`] gives. The default evaluates one time after
    /// the other; an exponential span reads its Krylov basis once for all
    /// of them ([`crate::expo`]).
    fn eval_many(&self, ts: &[f64], range: std::ops::Range<usize>, out: &mut [f64]) {
        let len = range.len();
        for (&t, o) in ts.iter().zip(out.chunks_exact_mut(len.max(1))) {
            self.eval(t, range.clone(), o);
        }
    }
    /// `∫ Σ_{i ∈ range} y_i(t)² dt` over the step, where the dense output
    /// gives it exactly (an exponential span, [`crate::expo`]); `None`,
    /// the default, where an observer must use a quadrature.
    fn integral_of_squares(&self, _range: std::ops::Range<usize>) -> Option<f64> {
        None
    }
}

/// What an observer wants after a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// Stop the integration here (e.g. divergence detected).
    Stop,
}

/// Called after every accepted step with the step's interval, the new state
/// and the dense output over the step.
pub trait StepObserver {
    /// One accepted step from `t_old` to `t_new`.
    fn step(&mut self, t_old: f64, t_new: f64, y: &[f64], dense: &dyn DenseOutput) -> Flow;
}

/// Statistics of an integration.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IntegrationStats {
    /// Accepted steps.
    pub steps: usize,
    /// Rejected steps (error test or Newton failure).
    pub rejected: usize,
    /// Right-hand side evaluations.
    pub rhs_evaluations: usize,
    /// Jacobian evaluations.
    pub jacobian_evaluations: usize,
    /// Sparse LU factorisations.
    pub factorizations: usize,
    /// Linear solves.
    pub solves: usize,
    /// Time reached.
    pub t_final: f64,
    /// Whether an observer stopped the run.
    pub stopped: bool,
    /// Step attempts in which clamp switches were located and the
    /// differences and the step's solution moved to the new piece
    /// ([`Bdf::locate_switches`]).
    pub switch_steps: usize,
    /// Whether the block-Jacobi Newton solver had to give way to the sparse LU.
    pub solver_fallback: bool,
    /// Exponential spans ([`crate::expo::PiecewiseExp`]; 0 for the BDF).
    pub spans: usize,
    /// Threads the integration's large passes were shared among (the
    /// calling thread's [`team`]; the result does not depend
    /// on it).
    pub threads: usize,
}

/// Why an integration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IntegrationError {
    /// The step size fell below the resolution of `t`.
    #[error("step size too small at t = {t:.6e} (h = {h:.3e}); the largest state component is #{index} = {value:.3e}")]
    StepTooSmall {
        /// Time.
        t: f64,
        /// Step size.
        h: f64,
        /// Index of the largest component.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The sparse factorisation failed (singular Newton matrix).
    #[error("sparse LU failed at t = {t:.6e}: {message}")]
    Factorization {
        /// Time.
        t: f64,
        /// faer's message.
        message: String,
    },
    /// Bad settings or initial state.
    #[error("{0}")]
    Invalid(String),
}

/// The integrator seam. Integrators are plain settings, shared between
/// threads (`Sync`): a simulation may run on a worker of the thread pool.
pub trait Integrator: Sync {
    /// Integrates from `(t0, y0)` to `t_end`, calling `observer` after every
    /// accepted step.
    ///
    /// # Errors
    /// [`IntegrationError`] when the method cannot continue.
    fn integrate(
        &self,
        sys: &dyn OdeSystem,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        observer: &mut dyn StepObserver,
    ) -> Result<IntegrationStats, IntegrationError>;
}

/// Another integrator that also reports the time reached after every
/// accepted step, e.g. to a progress bar, and stops where the report says
/// [`Flow::Stop`] (an interrupt, say); results and statistics are the
/// wrapped integrator's.
///
/// ```
/// use closed_loop::integrate::{Bdf, Flow, Reporting};
/// let bdf = Bdf::default();
/// let report = |t: f64| {
///     eprint!("\r{t:.3} s");
///     Flow::Continue
/// };
/// let integrator = Reporting { inner: &bdf, report: &report };
/// # let _ = integrator;
/// ```
pub struct Reporting<'a> {
    /// The integrator that does the work.
    pub inner: &'a dyn Integrator,
    /// Called with the time reached after every accepted step; the
    /// integration stops (before the step is observed) where it returns
    /// [`Flow::Stop`].
    pub report: &'a (dyn Fn(f64) -> Flow + Sync),
}

struct ReportingObserver<'a, 'b> {
    inner: &'a mut dyn StepObserver,
    report: &'b (dyn Fn(f64) -> Flow + Sync),
}

impl StepObserver for ReportingObserver<'_, '_> {
    fn step(&mut self, t_old: f64, t_new: f64, y: &[f64], dense: &dyn DenseOutput) -> Flow {
        if matches!((self.report)(t_new), Flow::Stop) {
            return Flow::Stop;
        }
        self.inner.step(t_old, t_new, y, dense)
    }
}

impl Integrator for Reporting<'_> {
    fn integrate(
        &self,
        sys: &dyn OdeSystem,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        observer: &mut dyn StepObserver,
    ) -> Result<IntegrationStats, IntegrationError> {
        let mut obs = ReportingObserver {
            inner: observer,
            report: self.report,
        };
        self.inner.integrate(sys, t0, y0, t_end, &mut obs)
    }
}

fn rms(v: impl Iterator<Item = f64>, n: usize) -> f64 {
    (v.map(|x| x * x).sum::<f64>() / n.max(1) as f64).sqrt()
}

fn largest(y: &[f64]) -> (usize, f64) {
    y.iter()
        .enumerate()
        .map(|(i, &v)| (i, v))
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .unwrap_or((0, 0.0))
}

/// Settings of [`Bdf`].
#[derive(Debug, Clone, PartialEq)]
pub struct Bdf {
    /// Relative tolerance (default `1e-8`).
    pub rtol: f64,
    /// Absolute tolerance (default `1e-10`).
    pub atol: f64,
    /// Largest step (default: unbounded).
    pub max_step: f64,
    /// Largest order, 1..=5 (default 5).
    pub max_order: usize,
    /// Keep the factorised Newton matrix while `|c / c_lu - 1|` is at most
    /// this (default 0.1): a modified Newton iteration with a slightly
    /// stale matrix converges at rate about that ratio and costs solves
    /// instead of factorisations. A proposed step at most this much longer
    /// than the factorised one is also shortened to it. At 0.3 (CVODE's
    /// classic `dgmax`) the paper's loop took 576 steps and 88
    /// factorisations at 47 nodes; at 0.1 it takes 554 and 100, with 3.4 %
    /// fewer instructions (2 % at 1,000 nodes) and no larger errors of the
    /// trajectory at rtol 1e-8 to 1e-10: the shortened steps had cost
    /// more than the factorisations they saved.
    pub refactor_ratio: f64,
    /// The Newton linear solver (default [`NewtonSolver::Auto`]).
    pub solver: NewtonSolver,
    /// For a system with clamps ([`OdeSystem::clamps`]): locate the
    /// time of every clamp switch inside a step and move the differences,
    /// and the step's solution with them, to the new piece (default
    /// `true`). Across a switch the solution's second derivative jumps,
    /// which the differences of a multistep method, made on the old piece,
    /// do not follow: without this the local error there is of the order
    /// of the jump times `h^2`, not `h^(k+1)`, and the error estimate, made
    /// for smooth solutions, under-reports it.
    pub locate_switches: bool,
}

impl Default for Bdf {
    fn default() -> Self {
        Bdf {
            rtol: 1e-8,
            atol: 1e-10,
            max_step: f64::INFINITY,
            max_order: 5,
            refactor_ratio: 0.1,
            solver: NewtonSolver::Auto,
            locate_switches: true,
        }
    }
}

const MAX_ORDER: usize = 5;
const NEWTON_MAXITER: usize = 4;
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;
/// A first Newton correction judged by a rate measured on earlier steps
/// must pass the convergence test with this margin.
const RATE_MARGIN: f64 = 0.1;
/// The relative change of `c = h / alpha` below which the factorised
/// matrix counts as made at the current `c`. A step of unchanged length
/// has `h = (t + h) - t`, which differs from the previous `h` by ulps of
/// `t` (relative 1e-14 at `t / h` = 100, accumulating over the steps that
/// keep one factorisation); a matrix that far off leaves a Newton error of
/// about that fraction of the correction after one iteration, far below
/// any Newton tolerance.
const C_ROUNDING: f64 = 1e-10;
const KAPPA: [f64; 6] = [0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0];

/// `R` of Shampine's step-change formula (order+1 square, row-major).
fn compute_r(order: usize, factor: f64) -> Vec<f64> {
    let k = order + 1;
    let mut m = vec![0.0; k * k];
    for j in 0..k {
        m[j] = 1.0;
    }
    for i in 1..k {
        for j in 1..k {
            m[i * k + j] = (i as f64 - 1.0 - factor * j as f64) / i as f64;
        }
    }
    // cumulative product down the columns
    for i in 1..k {
        for j in 0..k {
            m[i * k + j] *= m[(i - 1) * k + j];
        }
    }
    m
}

/// `D[0..=order] <- (R U)^T D[0..=order]` (the step change of scipy's
/// `BDF`): eight entries at a time, their old differences on the stack,
/// so a rescaling reads and writes each difference once. (It had copied
/// every chunk into a fresh allocation first: the 47-node run's rescalings
/// took 16.2 M instructions, now 9.8 M; the same bits.)
fn change_d(d: &mut [Vec<f64>], order: usize, factor: f64) {
    crate::wide::pick!(
        change_d_avx2(d, order, factor),
        change_d_base(d, order, factor)
    )
}

crate::wide::twice! {
    /// The body of [`change_d`], compiled twice ([`crate::wide`]).
    fn change_d_base / change_d_avx2(d: &mut [Vec<f64>], order: usize, factor: f64) {
        let k = order + 1;
        let r = compute_r(order, factor);
        let u = compute_r(order, 1.0);
        let mut ru = vec![0.0; k * k];
        for i in 0..k {
            for j in 0..k {
                let mut s = 0.0;
                for l in 0..k {
                    s += r[i * k + l] * u[l * k + j];
                }
                ru[i * k + j] = s;
            }
        }
        // the non-zero coefficients of each new difference, in the order of
        // the old ones
        let terms: Vec<Vec<(usize, f64)>> = (0..k)
            .map(|j| {
                (0..k)
                    .map(|i| (i, ru[i * k + j]))
                    .filter(|&(_, c)| c != 0.0)
                    .collect()
            })
            .collect();
        let mut sums = Vec::new();
        team::chunked(d_slices(d), &mut sums, &|r, mut v| {
            // eight entries at a time: their old differences on the stack,
            // then the new ones, each a sum over the old in their order
            const LANES: usize = 8;
            for lo in (0..r.len()).step_by(LANES) {
                let m = LANES.min(r.len() - lo);
                let mut old = [[0.0; LANES]; MAX_ORDER + 1];
                for (o, vi) in old[..k].iter_mut().zip(v.iter()) {
                    o[..m].copy_from_slice(&vi[lo..lo + m]);
                }
                for (out, tj) in v[..k].iter_mut().zip(&terms) {
                    let mut acc = [0.0; LANES];
                    for &(i, c) in tj {
                        for (a, &x) in acc.iter_mut().zip(&old[i]) {
                            *a += c * x;
                        }
                    }
                    out[lo..lo + m].copy_from_slice(&acc[..m]);
                }
            }
            0.0
        });
    }
}

/// `y = d[0] + d[1] + ...` (the prediction, the same sums as the step's
/// first pass) and `dcorr = 0`.
fn predict(d: &[Vec<f64>], y: &mut [f64], dcorr: &mut [f64], sums: &mut Vec<f64>) {
    team::chunked([y, dcorr], sums, &|r, [y, dcorr]| {
        y.copy_from_slice(&d[0][r.clone()]);
        dcorr.fill(0.0);
        for dk in &d[1..] {
            for (a, &v) in y.iter_mut().zip(&dk[r.clone()]) {
                *a += v;
            }
        }
        0.0
    });
}

/// One chunk of the prediction: `y_pred = D_0 + D_1 + ... + D_k` and
/// `psi = sum_{j >= 1} gk_j D_j` (`d0` and `rest` the chunks of `D_0` and
/// `D_1..=D_k`), one pass per difference over the chunk (in cache). Every
/// prediction is made here, so it has the same bits whichever pass makes
/// it.
// inlined, so that the wide versions of its callers widen it too
#[inline(always)]
fn prediction_sums<'d>(
    d0: &[f64],
    rest: impl Iterator<Item = &'d [f64]>,
    gk: &[f64; MAX_ORDER + 1],
    y_pred: &mut [f64],
    psi: &mut [f64],
) {
    y_pred.copy_from_slice(d0);
    psi.fill(0.0);
    for (dk, &g) in rest.zip(&gk[1..]) {
        for ((yp, ps), &v) in y_pred.iter_mut().zip(psi.iter_mut()).zip(dk) {
            *yp += v;
            *ps += g * v;
        }
    }
}

/// The inverse error weights `1 / (atol + rtol |y|)` of one chunk.
// inlined, so that the wide versions of its callers widen it too
#[inline(always)]
fn inverse_weights(w: &mut [f64], y: &[f64], rtol: f64, atol: f64) {
    for (w, yv) in w.iter_mut().zip(y) {
        *w = 1.0 / (atol + rtol * yv.abs());
    }
}

/// Accumulators of [`weighted_sum_sq`].
const SUM_LANES: usize = 8;

/// `sum_i (k a_i w_i)^2` (over the shorter of `a` and `w`), by eight
/// accumulators, entry `i` into accumulator `i mod 8`, added pairwise at
/// the end, then the tail. One accumulator is a chain of dependent
/// additions, which the compiler may not reorder: the error norms were
/// bound by its latency (four cycles an entry), about 8 % of the 47-node
/// run.
#[inline(always)]
fn weighted_sum_sq(k: f64, a: &[f64], w: &[f64]) -> f64 {
    let n = a.len().min(w.len());
    let (a, w) = (&a[..n], &w[..n]);
    let mut acc = [0.0; SUM_LANES];
    let (qa, qw) = (a.chunks_exact(SUM_LANES), w.chunks_exact(SUM_LANES));
    let (ra, rw) = (qa.remainder(), qw.remainder());
    for (xa, xw) in qa.zip(qw) {
        for ((s, &x), &y) in acc.iter_mut().zip(xa).zip(xw) {
            let e = k * x * y;
            *s += e * e;
        }
    }
    let mut tail = 0.0;
    for (&x, &y) in ra.iter().zip(rw) {
        let e = k * x * y;
        tail += e * e;
    }
    let [a0, a1, a2, a3, a4, a5, a6, a7] = acc;
    (((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7))) + tail
}

/// The difference vectors as one array of slices (for [`team::chunked`]).
fn d_slices(d: &mut [Vec<f64>]) -> [&mut [f64]; MAX_ORDER + 3] {
    let mut it = d.iter_mut();
    std::array::from_fn(|_| it.next().expect("MAX_ORDER + 3 differences").as_mut_slice())
}

struct BdfDense<'a> {
    t: f64,
    h: f64,
    order: usize,
    d: &'a [Vec<f64>],
    /// the clamp switches inside the step: before each, the solution is
    /// the polynomial less that kink's quadratic
    kinks: &'a [Kink],
}

impl DenseOutput for BdfDense<'_> {
    fn eval(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]) {
        crate::wide::pick!(self.eval_avx2(t, range, out), self.eval_base(t, range, out))
    }
}

impl BdfDense<'_> {
    crate::wide::twice! {
        /// The body of [`DenseOutput::eval`], compiled twice ([`crate::wide`]).
        fn eval_base / eval_avx2(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]) {
            let mut p = [0.0; MAX_ORDER + 1];
            let mut acc = 1.0;
            for k in 0..self.order {
                let shift = self.t - self.h * k as f64;
                acc *= (t - shift) / (self.h * (k + 1) as f64);
                p[k] = acc;
            }
            // one pass per difference (vectorised)
            out.copy_from_slice(&self.d[0][range.clone()]);
            for k in 0..self.order {
                for (o, &x) in out.iter_mut().zip(&self.d[k + 1][range.clone()]) {
                    *o += x * p[k];
                }
            }
            for kink in self.kinks.iter().filter(|k| t < k.t) {
                let q = 0.5 * (t - kink.t) * (t - kink.t);
                for &(i, v) in &kink.jump {
                    if range.contains(&i) {
                        out[i - range.start] -= q * v;
                    }
                }
            }
        }
    }
}

/// A clamp switch located inside a step: its time and the jump of the
/// solution's second derivative there (sparse: the clamp's column times
/// the rate of its argument, negated when the clamp engages).
struct Kink {
    t: f64,
    jump: Vec<(usize, f64)>,
}

impl Kink {
    /// The backward differences `0..=2` at `t` (grid of step `h`) of the
    /// quadratic `(s - t*)^2 / 2` the kink adds to the past, per unit of
    /// its jump (higher differences vanish).
    fn differences(&self, t: f64, h: f64) -> [f64; 3] {
        let a = t - self.t;
        [0.5 * a * a, 0.5 * (2.0 * a * h - h * h), h * h]
    }
}

/// The clamp of argument `w` at `level`: -1, 0 (free) or 1 (the piece
/// identifier of [`OdeSystem::linear_piece`] for a clamped system).
///
/// Written without branches, so that the passes over all the clamps
/// vectorise; the upper clamp wins when both comparisons hold (a level of
/// zero or below), and a NaN argument is free.
#[inline]
pub fn clamp_state(w: f64, level: f64) -> i8 {
    let up = w >= level;
    i8::from(up) - i8::from(!up & (w <= -level))
}

/// The clamp states of all the arguments `w` at `level`, into `piece`
/// (cleared first): the linear piece of a clamped system.
pub fn clamp_states(w: &[f64], level: f64, piece: &mut Vec<i8>) {
    crate::wide::pick!(
        clamp_states_avx2(w, level, piece),
        clamp_states_base(w, level, piece)
    )
}

crate::wide::twice! {
    /// The body of [`clamp_states`], compiled twice ([`crate::wide`]).
    fn clamp_states_base / clamp_states_avx2(w: &[f64], level: f64, piece: &mut Vec<i8>) {
        // written in place (an `extend` of the states did not vectorise: about
        // nine instructions a clamp, at 10,000 nodes a fifth of what the
        // leading thread runs alone)
        piece.resize(w.len(), 0);
        for (p, &a) in piece.iter_mut().zip(w) {
            *p = clamp_state(a, level);
        }
    }
}

/// What [`Bdf`] tracks of a system's clamps.
struct Switches<'c> {
    /// the system's clamps (`None`: none, or not located)
    clamps: Option<&'c dyn Clamps>,
    level: f64,
    /// `S y` at the step's start
    w_start: Vec<f64>,
    /// `S y` at the step's end
    w_end: Vec<f64>,
    /// `w_end` is already `S y` of the step's solution: the Newton
    /// iteration ended on the first correction's check of its piece, which
    /// [`Switches::end_piece`] took from these values (set there, taken by
    /// [`Switches::locate`])
    end_known: bool,
    kinks: Vec<Kink>,
    /// the entries of `d[0..=2]` the move changed, `(j, i, d[j][i])`
    /// before it, in the order changed (the kinks' columns are sparse, so
    /// these few entries, not whole vectors, are what a rejected step
    /// puts back)
    saved: Vec<(usize, usize, f64)>,
    /// whether the differences were moved to a new piece in this step
    moved: bool,
    column: Vec<(usize, f64)>,
    /// scratch of [`Switches::shift`]
    pred: Vec<f64>,
}

impl<'c> Switches<'c> {
    fn new(clamps: Option<&'c dyn Clamps>, y0: &[f64]) -> Self {
        let count = clamps.map_or(0, |c| c.count());
        let mut w_start = vec![0.0; count];
        if let Some(c) = clamps {
            c.values(y0, &mut w_start);
        }
        Switches {
            clamps,
            level: clamps.map_or(f64::INFINITY, |c| c.level()),
            w_end: vec![0.0; count],
            end_known: false,
            w_start,
            kinks: Vec::new(),
            saved: Vec::new(),
            moved: false,
            column: Vec::new(),
            pred: Vec::new(),
        }
    }

    /// The kinks the differences were moved across in this step.
    fn kinks(&self) -> &[Kink] {
        if self.moved {
            &self.kinks
        } else {
            &[]
        }
    }

    /// Locates the clamp switches of the step `t .. t_new` (differences
    /// `d` before the step, correction `dcorr`, end `y_new`) on the step's
    /// interpolating polynomial; returns whether there are any.
    fn locate(&mut self, d: &[Vec<f64>], dcorr: &[f64], y_new: &[f64], t: f64, t_new: f64) -> bool {
        let level = self.level;
        let Some(sys) = self.clamps else {
            return false;
        };
        if !std::mem::take(&mut self.end_known) {
            sys.values(y_new, &mut self.w_end);
        }
        let changed = self
            .w_start
            .iter()
            .zip(&self.w_end)
            .any(|(&a, &b)| clamp_state(a, level) != clamp_state(b, level));
        self.kinks.clear();
        if !changed {
            return false;
        }
        let order = d.len() - 1;
        let h = t_new - t;
        for k in 0..self.w_start.len() {
            let (p0, p1) = (
                clamp_state(self.w_start[k], level),
                clamp_state(self.w_end[k], level),
            );
            if p0 == p1 {
                continue;
            }
            // the new polynomial's differences of w_k:
            // S_k (dcorr + sum_{i >= j} d_i)
            let mut wd = [0.0; MAX_ORDER + 1];
            let mut acc = sys.value(k, dcorr);
            for j in (1..=order).rev() {
                acc += sys.value(k, &d[j]);
                wd[j] = acc;
            }
            wd[0] = self.w_end[k];
            let poly = |s: f64| -> (f64, f64) {
                // value and derivative
                let (mut v, mut dv) = (wd[0], 0.0);
                let (mut p, mut dp) = (1.0, 0.0);
                for m in 0..order {
                    let den = h * (m + 1) as f64;
                    let a = (s - (t_new - h * m as f64)) / den;
                    dp = dp * a + p / den;
                    p *= a;
                    v += wd[m + 1] * p;
                    dv += wd[m + 1] * dp;
                }
                (v, dv)
            };
            // the boundaries crossed, in order: leaving a clamp (the jump
            // is +b_k w'), engaging one (-b_k w')
            let mut crossings = [(0.0, 0.0); 2];
            let mut nc = 0;
            if p0 != 0 {
                crossings[nc] = (p0 as f64 * level, 1.0);
                nc += 1;
            }
            if p1 != 0 {
                crossings[nc] = (p1 as f64 * level, -1.0);
                nc += 1;
            }
            let mut lo = t;
            for &(b, sign) in &crossings[..nc] {
                let f_lo = poly(lo).0 - b;
                let f_hi = poly(t_new).0 - b;
                if f_lo == 0.0 || f_lo.signum() == f_hi.signum() {
                    continue;
                }
                let (mut a, mut c) = (lo, t_new);
                for _ in 0..60 {
                    let mid = 0.5 * (a + c);
                    let fm = poly(mid).0 - b;
                    if fm.signum() == f_lo.signum() {
                        a = mid;
                    } else {
                        c = mid;
                    }
                    if c - a <= 4.0 * f64::EPSILON * t_new.abs() {
                        break;
                    }
                }
                let ts = 0.5 * (a + c);
                let slope = poly(ts).1;
                sys.column(k, &mut self.column);
                self.kinks.push(Kink {
                    t: ts,
                    jump: self
                        .column
                        .iter()
                        .map(|&(i, v)| (i, sign * slope * v))
                        .collect(),
                });
                lo = ts;
            }
        }
        !self.kinks.is_empty()
    }

    /// Moves the differences before the step (`t`, step `h`) from the old
    /// piece to the new one: each kink at `t*` with jump `J` adds the
    /// quadratic `J (s - t*)^2 / 2` to the past, which changes `d[0..=2]`.
    fn move_differences(&mut self, d: &mut [Vec<f64>], order: usize, t: f64, h: f64) {
        let kept = order.min(2) + 1;
        self.saved.clear();
        self.moved = true;
        for kink in &self.kinks {
            let c = kink.differences(t, h);
            for &(i, v) in &kink.jump {
                for (j, (dj, cj)) in d[..kept].iter_mut().zip(c).enumerate() {
                    self.saved.push((j, i, dj[i]));
                    dj[i] += cj * v;
                }
            }
        }
    }

    /// The moved differences' change of the Newton right-hand side,
    /// `sum_j coef_j dD_j`, added into `rhs`; returns their change of the
    /// prediction, `sum_j dD_j`.
    fn shift(&mut self, order: usize, t: f64, h: f64, coef: &[f64; 3], rhs: &mut [f64]) -> &[f64] {
        let kept = order.min(2) + 1;
        let pred = &mut self.pred;
        pred.clear();
        pred.resize(rhs.len(), 0.0);
        for kink in &self.kinks {
            let c = kink.differences(t, h);
            let (mut r, mut p) = (0.0, 0.0);
            for j in 0..kept {
                r += coef[j] * c[j];
                p += c[j];
            }
            for &(i, v) in &kink.jump {
                rhs[i] += r * v;
                pred[i] += p * v;
            }
        }
        &self.pred
    }

    /// Puts back the differences of the step's start (a rejected step).
    fn restore(&mut self, d: &mut [Vec<f64>]) {
        if self.moved {
            // in reverse, so that an entry changed twice gets its first value
            for &(j, i, v) in self.saved.iter().rev() {
                d[j][i] = v;
            }
            self.moved = false;
        }
    }

    /// The linear piece of the Newton iterate `y` from its clamp
    /// arguments, written to `w_end`; `false` (and nothing written) unless
    /// the system's pieces are its clamps' states.
    fn end_piece(&mut self, y: &[f64], piece: &mut Vec<i8>) -> bool {
        let Some(c) = self.clamps.filter(|c| c.pieces_are_clamp_states()) else {
            return false;
        };
        c.values(y, &mut self.w_end);
        clamp_states(&self.w_end, self.level, piece);
        true
    }

    /// Whether [`Switches::end_piece`] takes pieces from the clamps.
    fn shares_pieces(&self) -> bool {
        self.clamps.is_some_and(|c| c.pieces_are_clamp_states())
    }

    /// After an accepted step ending at `y`: the clamp arguments there
    /// (those of [`Switches::locate`] unless the step was taken again).
    fn accept(&mut self, y: &[f64]) {
        if self.moved {
            if let Some(c) = self.clamps {
                c.values(y, &mut self.w_start);
            }
        } else {
            std::mem::swap(&mut self.w_start, &mut self.w_end);
        }
        self.moved = false;
    }
}

/// Positions of the diagonal entries in a CSC pattern.
fn diag_positions(n: usize, cp: &[usize], ri: &[usize]) -> Result<Vec<usize>, IntegrationError> {
    (0..n)
        .map(|j| {
            ri[cp[j]..cp[j + 1]]
                .binary_search(&j)
                .map(|k| cp[j] + k)
                .map_err(|_| {
                    IntegrationError::Invalid(format!(
                        "the Jacobian pattern lacks diagonal entry {j}"
                    ))
                })
        })
        .collect()
}

/// faer's sparse LU of `I - c J`: symbolic analysis and work spaces made
/// once; sequential (parallelism belongs a level up, across runs).
struct SparseLu {
    /// positions of the diagonal entries in the pattern
    diag: Vec<usize>,
    /// for a sub-pattern: the position in the full Jacobian of each entry
    map: Option<Vec<usize>>,
    symbolic: SymbolicSparseColMat<usize>,
    lu_symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    fbuf: MemBuffer,
    sbuf: MemBuffer,
    mat: Vec<f64>,
}

impl SparseLu {
    fn new(n: usize, cp: &[usize], ri: &[usize]) -> Result<Self, IntegrationError> {
        let symbolic = SymbolicSparseColMat::new_checked(n, n, cp.to_vec(), None, ri.to_vec());
        let lu_symbolic =
            factorize_symbolic_lu(symbolic.as_ref(), Default::default()).map_err(|e| {
                IntegrationError::Factorization {
                    t: 0.0,
                    message: format!("{e:?}"),
                }
            })?;
        let fbuf = MemBuffer::new(
            lu_symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
        );
        let sbuf = MemBuffer::new(lu_symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        Ok(SparseLu {
            symbolic,
            lu_symbolic,
            numeric: NumericLu::new(),
            fbuf,
            sbuf,
            mat: vec![0.0; ri.len()],
            diag: diag_positions(n, cp, ri)?,
            map: None,
        })
    }

    /// The LU of the block-diagonal part of `I - c J`: the entries of the
    /// pattern `(cp, ri)` whose row and column lie in the same block.
    fn block_diagonal(
        n: usize,
        cp: &[usize],
        ri: &[usize],
        block_of: &[u32],
    ) -> Result<Self, IntegrationError> {
        let mut bcp = vec![0usize; n + 1];
        let mut bri = Vec::new();
        let mut map = Vec::new();
        for col in 0..n {
            for k in cp[col]..cp[col + 1] {
                if block_of[ri[k]] == block_of[col] {
                    bri.push(ri[k]);
                    map.push(k);
                }
            }
            bcp[col + 1] = bri.len();
        }
        let mut lu = SparseLu::new(n, &bcp, &bri)?;
        lu.map = Some(map);
        Ok(lu)
    }

    fn factor(&mut self, c: f64, jac: &[f64], t: f64) -> Result<(), IntegrationError> {
        match &self.map {
            None => {
                for (m, &j) in self.mat.iter_mut().zip(jac) {
                    *m = -c * j;
                }
            }
            Some(map) => {
                for (m, &k) in self.mat.iter_mut().zip(map) {
                    *m = -c * jac[k];
                }
            }
        }
        for &p in &self.diag {
            self.mat[p] += 1.0;
        }
        let mref = SparseColMatRef::new(self.symbolic.as_ref(), &self.mat);
        self.lu_symbolic
            .factorize_numeric_lu(
                &mut self.numeric,
                mref,
                Par::Seq,
                MemStack::new(&mut self.fbuf),
                Default::default(),
            )
            .map_err(|e| IntegrationError::Factorization {
                t,
                message: format!("{e:?}"),
            })?;
        Ok(())
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        let n = rhs.len();
        let mat = faer::MatMut::from_column_major_slice_mut(rhs, n, 1);
        LuRef::new_unchecked(&self.lu_symbolic, &self.numeric).solve_in_place_with_conj(
            Conj::No,
            mat,
            Par::Seq,
            MemStack::new(&mut self.sbuf),
        );
    }
}

/// Checks that `blocks` partition `0..n`; returns each index's block.
fn block_membership(n: usize, blocks: &[Vec<usize>]) -> Result<Vec<u32>, IntegrationError> {
    let mut block_of = vec![u32::MAX; n];
    for (b, idx) in blocks.iter().enumerate() {
        for &g in idx {
            if g >= n || block_of[g] != u32::MAX {
                return Err(IntegrationError::Invalid(
                    "the coupling blocks are not a partition of the state".into(),
                ));
            }
            block_of[g] = b as u32;
        }
    }
    if block_of.contains(&u32::MAX) {
        return Err(IntegrationError::Invalid(
            "the coupling blocks do not cover the state".into(),
        ));
    }
    Ok(block_of)
}

/// The Newton matrix `I - c J` and its factorisation (sparse LU or
/// block-Jacobi).
pub(crate) struct Newton {
    n: usize,
    col_ptr: Vec<usize>,
    row: Vec<usize>,
    jac: Vec<f64>,
    sparse: Option<SparseLu>,
    /// block-Jacobi: the block-diagonal part of `I - c J`, factorised by
    /// blocks (`small`) or, for large blocks or a refused pivot, as one
    /// pivoting sparse LU (its fill stays inside the blocks)
    block_lu: Option<SparseLu>,
    small: Option<BlockLu>,
    /// what `block_lu` is made from, kept until it is first needed
    blocks: Option<(Vec<Vec<usize>>, Vec<u32>)>,
    use_blocks: bool,
    factored: bool,
    /// what it was made for
    solver: NewtonSolver,
}

impl Newton {
    pub(crate) fn new(sys: &dyn OdeSystem, solver: NewtonSolver) -> Result<Self, IntegrationError> {
        let n = sys.dim();
        let (cp, ri) = sys.jacobian_pattern();
        let blocks = match solver {
            NewtonSolver::SparseLu => None,
            NewtonSolver::Auto => sys.coupling_blocks(),
            NewtonSolver::BlockJacobi => Some(sys.coupling_blocks().ok_or_else(|| {
                IntegrationError::Invalid("the system offers no coupling blocks".into())
            })?),
        };
        let blocks = match blocks {
            Some(b) => {
                let of = block_membership(n, &b)?;
                Some((b, of))
            }
            None => None,
        };
        let small = blocks
            .as_ref()
            .and_then(|(b, of)| BlockLu::new(cp, ri, b, of));
        let block_lu = match (&blocks, &small) {
            (Some((_, of)), None) => Some(SparseLu::block_diagonal(n, cp, ri, of)?),
            _ => None,
        };
        // validates the pattern's diagonal early
        diag_positions(n, cp, ri)?;
        Ok(Newton {
            n,
            col_ptr: cp.to_vec(),
            row: ri.to_vec(),
            jac: vec![0.0; ri.len()],
            sparse: None,
            use_blocks: blocks.is_some(),
            block_lu,
            small,
            blocks,
            factored: false,
            solver,
        })
    }

    /// Whether this structure serves a new run with `solver` on a system
    /// of dimension `n` as one made for it would: made for the same
    /// solver, and not fallen back from the blocks.
    fn reusable(&self, n: usize, solver: NewtonSolver) -> bool {
        self.n == n && self.solver == solver && (self.blocks.is_none() || self.use_blocks)
    }

    /// Whether the factorised matrix is the exact `I - c J`.
    pub(crate) fn exact(&self) -> bool {
        !self.use_blocks
    }

    /// The Jacobian's values the next [`Newton::factor`] uses.
    pub(crate) fn jac_mut(&mut self) -> &mut [f64] {
        &mut self.jac
    }

    /// Each state's block while the block-diagonal part is used.
    pub(crate) fn block_of(&self) -> Option<&[u32]> {
        match (&self.blocks, self.use_blocks) {
            (Some((_, of)), true) => Some(of),
            _ => None,
        }
    }

    /// The order in which [`Newton::solve_ordered`] takes its vector, when
    /// the matrix is the crate's block LU (`None` otherwise).
    pub(crate) fn block_order(&self) -> Option<Vec<usize>> {
        match (&self.small, self.use_blocks) {
            (Some(small), true) => Some(small.order()),
            _ => None,
        }
    }

    /// Whether the matrix is the crate's block LU now (so that
    /// [`Newton::solve_ordered`] can be used).
    pub(crate) fn ordered(&self) -> bool {
        self.cheap()
    }

    /// [`Newton::solve`] of a vector in [`Newton::block_order`] (only
    /// while [`Newton::ordered`]).
    pub(crate) fn solve_ordered(&mut self, y: &mut [f64]) {
        match (&mut self.small, self.use_blocks) {
            (Some(small), true) => small.solve_ordered(y),
            _ => unreachable!("an ordered solve needs the block LU"),
        }
    }

    /// Whether a factorisation costs about a solve (the block LU).
    fn cheap(&self) -> bool {
        self.use_blocks && self.small.is_some()
    }

    /// Switches to the sparse LU for good.
    pub(crate) fn fall_back(&mut self) {
        self.use_blocks = false;
        self.factored = false;
    }

    pub(crate) fn factor(&mut self, c: f64, t: f64) -> Result<(), IntegrationError> {
        self.factored = false;
        if self.use_blocks {
            if let Some(small) = self.small.as_mut() {
                if small.factor(c, &self.jac) {
                    self.factored = true;
                    return Ok(());
                }
                // a pivot the fixed order cannot use: pivot from now on
                self.small = None;
            }
            if self.block_lu.is_none() {
                let (_, of) = self.blocks.as_ref().expect("blocks exist when used");
                self.block_lu = Some(SparseLu::block_diagonal(
                    self.n,
                    &self.col_ptr,
                    &self.row,
                    of,
                )?);
            }
            self.block_lu
                .as_mut()
                .expect("just made")
                .factor(c, &self.jac, t)?;
        } else {
            if self.sparse.is_none() {
                self.sparse = Some(SparseLu::new(self.n, &self.col_ptr, &self.row)?);
            }
            let s = self.sparse.as_mut().expect("just made");
            s.factor(c, &self.jac, t)?;
        }
        self.factored = true;
        Ok(())
    }

    /// One Newton correction: `dy = (I - c J)^-1 (c f - psi - dcorr)`
    /// (`dy` scratch), `y_new += dy`, `dcorr += dy`. Returns the sum of
    /// `(dy_i inv_scale_i)^2`, or `None` if `f` is not finite. The crate's
    /// block LU does it in one pass over its blocks.
    fn correct(
        &mut self,
        x: &Correction<'_>,
        dy: &mut [f64],
        y_new: &mut [f64],
        dcorr: &mut [f64],
        sums: &mut Vec<f64>,
    ) -> Option<f64> {
        if self.use_blocks {
            if let Some(small) = self.small.as_mut() {
                return small.correct(x, y_new, dcorr);
            }
        }
        let (f, psi, c, dv) = (x.f, x.psi, x.c, &*dcorr);
        let not_finite = team::chunked([&mut *dy], sums, &|r, [dy]| {
            let mut bad = 0.0;
            for (q, i) in r.enumerate() {
                if !f[i].is_finite() {
                    bad = 1.0;
                }
                dy[q] = c * f[i] - psi[i] - dv[i];
            }
            bad
        });
        if not_finite > 0.0 {
            return None;
        }
        self.solve(dy);
        let (dv, wv) = (&*dy, x.inv_scale);
        Some(team::chunked([y_new, dcorr], sums, &|r, [y_new, dcorr]| {
            let mut sum = 0.0;
            for (q, i) in r.enumerate() {
                let v = dv[i];
                let e = v * wv[i];
                sum += e * e;
                y_new[q] += v;
                dcorr[q] += v;
            }
            sum
        }))
    }

    pub(crate) fn solve(&mut self, rhs: &mut [f64]) {
        if self.use_blocks {
            match self.small.as_mut() {
                Some(small) => small.solve(rhs),
                None => self
                    .block_lu
                    .as_mut()
                    .expect("blocks exist when used")
                    .solve(rhs),
            }
        } else {
            self.sparse
                .as_mut()
                .expect("factorised before solving")
                .solve(rhs);
        }
    }
}

/// The initial state has the system's dimension and finite entries.
pub(crate) fn check_initial(n: usize, y0: &[f64]) -> Result<(), IntegrationError> {
    if y0.len() != n {
        return Err(IntegrationError::Invalid(format!(
            "y0 has {} entries, the system {n}",
            y0.len()
        )));
    }
    if let Some(i) = y0.iter().position(|v| !v.is_finite()) {
        return Err(IntegrationError::Invalid(format!(
            "the initial state has a non-finite entry (index {i}: {})",
            y0[i]
        )));
    }
    Ok(())
}

/// The fixed coefficients of the NDF family (scipy's `BDF`, after
/// Shampine & Reichelt 1997): `gamma_k = sum_{j <= k} 1/j`,
/// `alpha_k = (1 - kappa_k) gamma_k`, the error constants
/// `kappa_k gamma_k + 1/(k+1)`, and the Newton tolerance.
struct Coefficients {
    gamma: [f64; MAX_ORDER + 2],
    alpha: [f64; MAX_ORDER + 1],
    error_const: [f64; MAX_ORDER + 2],
    newton_tol: f64,
}

impl Coefficients {
    fn new(rtol: f64) -> Self {
        let mut gamma = [0.0; MAX_ORDER + 2];
        for k in 1..=MAX_ORDER + 1 {
            gamma[k] = gamma[k - 1] + 1.0 / k as f64;
        }
        let mut alpha = [0.0; MAX_ORDER + 1];
        let mut error_const = [0.0; MAX_ORDER + 2];
        for k in 0..=MAX_ORDER {
            alpha[k] = (1.0 - KAPPA[k]) * gamma[k];
            error_const[k] = KAPPA[k] * gamma[k] + 1.0 / (k + 1) as f64;
        }
        error_const[MAX_ORDER + 1] = 1.0 / (MAX_ORDER + 2) as f64;
        let newton_tol = (10.0 * f64::EPSILON / rtol).max(0.03f64.min(rtol.sqrt()));
        Coefficients {
            gamma,
            alpha,
            error_const,
            newton_tol,
        }
    }
}

/// The first step (Hairer, Nørsett & Wanner, as scipy's
/// `select_initial_step`): `h0 = 0.01 ||y0|| / ||f0||`, then
/// `h1 = (0.01 / max(||f0||, ||f(y0 + h0 f0) - f0|| / h0))^(1/2)`, in the
/// norm weighted by `atol + rtol |y0|`; the step is `min(100 h0, h1)`.
fn initial_step(
    cfg: &Bdf,
    sys: &dyn OdeSystem,
    (t0, t_end): (f64, f64),
    y0: &[f64],
    f0: &[f64],
    st: &mut IntegrationStats,
) -> f64 {
    let (n, rtol, atol) = (y0.len(), cfg.rtol, cfg.atol);
    let scale0: Vec<f64> = y0.iter().map(|y| atol + rtol * y.abs()).collect();
    let d0 = rms(y0.iter().zip(&scale0).map(|(y, s)| y / s), n);
    let d1 = rms(f0.iter().zip(&scale0).map(|(f, s)| f / s), n);
    let mut h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    h0 = h0.min(t_end - t0);
    let y1: Vec<f64> = y0.iter().zip(f0).map(|(y, f)| y + h0 * f).collect();
    let mut f1 = vec![0.0; n];
    sys.rhs(t0 + h0, &y1, &mut f1);
    st.rhs_evaluations += 1;
    let d2 = rms(
        f1.iter()
            .zip(f0)
            .zip(&scale0)
            .map(|((a, b), s)| (a - b) / s),
        n,
    ) / h0;
    let h1 = if d1 <= 1e-15 && d2 <= 1e-15 {
        (1e-6f64).max(h0 * 1e-3)
    } else {
        (0.01 / d1.max(d2)).sqrt()
    };
    (100.0 * h0).min(h1).min(t_end - t0).min(cfg.max_step)
}

/// The solution before a BDF's start, for a start at a higher order
/// ([`Bdf::integrate_reusing`]): `eval(t, out)` for `t` in `[t0 − reach,
/// t0]`, and a trial step.
pub(crate) struct History<'a> {
    pub(crate) eval: &'a dyn Fn(f64, &mut [f64]),
    pub(crate) reach: f64,
    pub(crate) step: f64,
}

/// One integration by [`Bdf`]: the method's state between steps and its
/// scratch vectors. A step is [`BdfRun::step`] (attempts until one is
/// accepted), then [`BdfRun::update_differences`], the observer, and
/// [`BdfRun::choose_step_and_order`].
struct BdfRun<'a> {
    cfg: &'a Bdf,
    sys: &'a dyn OdeSystem,
    co: Coefficients,
    n: usize,
    t: f64,
    t_end: f64,
    h_abs: f64,
    order: usize,
    /// steps taken with the current h and order
    n_equal: usize,
    /// the modified divided differences `D_0..D_{MAX_ORDER+2}`
    d: Vec<Vec<f64>>,
    newton: Newton,
    /// Newton failures in a row with a fresh Jacobian
    fresh_failures: usize,
    /// the c the current LU was made with
    lu_c: f64,
    /// the contraction rate of the block-LU iteration, measured on the
    /// second correction of a step at the factorised c
    known_rate: Option<f64>,
    /// linear pieces: of the Jacobian's state, of the prediction and of
    /// the first correction
    piece_jac: Vec<i8>,
    piece_pred: Vec<i8>,
    piece_new: Vec<i8>,
    jac_piecewise: bool,
    psi: Vec<f64>,
    y_new: Vec<f64>,
    /// `Some(order)` when `y_new` and `psi` already hold the next step's
    /// prediction at that order, made by [`BdfRun::update_differences`]
    /// (cleared whenever the differences are rescaled)
    predicted: Option<usize>,
    dcorr: Vec<f64>,
    f: Vec<f64>,
    dy: Vec<f64>,
    inv_scale: Vec<f64>,
    /// partial sums of the chunked passes
    sums: Vec<f64>,
    /// clamps: their arguments at the step's start, the kinks located in
    /// the current step, the differences before they were moved to the
    /// new piece
    switches: Switches<'a>,
    n_sw: usize,
    st: IntegrationStats,
}

/// What one Newton iteration starts from: the matrix's standing on the
/// linear pieces of the system.
struct NewtonStart {
    /// the factorised matrix is the exact `I - c J` of the prediction's
    /// piece, so one correction solves an affine Newton equation
    piecewise_exact: bool,
    /// the prediction lies on the Jacobian's piece
    on_jac_piece: bool,
    /// a contraction rate measured on earlier steps at this matrix
    rate_before: Option<f64>,
}

impl<'a> BdfRun<'a> {
    /// The first evaluations, the first step and the differences
    /// `D_0 = y0`, `D_1 = h f(y0)` of order 1.
    fn start(
        cfg: &'a Bdf,
        sys: &'a dyn OdeSystem,
        (t0, t_end): (f64, f64),
        y0: &[f64],
        mut st: IntegrationStats,
        mut newton: Newton,
    ) -> Result<Self, IntegrationError> {
        let n = sys.dim();
        let mut f0 = vec![0.0; n];
        sys.rhs(t0, y0, &mut f0);
        st.rhs_evaluations += 1;
        let h_abs = initial_step(cfg, sys, (t0, t_end), y0, &f0, &mut st);
        let mut d: Vec<Vec<f64>> = vec![vec![0.0; n]; MAX_ORDER + 3];
        d[0].copy_from_slice(y0);
        for (x, f) in d[1].iter_mut().zip(&f0) {
            *x = f * h_abs;
        }
        sys.jacobian(t0, y0, &mut newton.jac);
        st.jacobian_evaluations += 1;
        let mut piece_jac = Vec::new();
        let jac_piecewise = sys.linear_piece(y0, &mut piece_jac);
        let clamps = if cfg.locate_switches {
            sys.clamps()
        } else {
            None
        };
        Ok(BdfRun {
            cfg,
            sys,
            co: Coefficients::new(cfg.rtol),
            n,
            t: t0,
            t_end,
            h_abs,
            order: 1,
            n_equal: 0,
            d,
            newton,
            fresh_failures: 0,
            lu_c: f64::NAN,
            known_rate: None,
            piece_jac,
            piece_pred: Vec::new(),
            piece_new: Vec::new(),
            jac_piecewise,
            psi: vec![0.0; n],
            y_new: vec![0.0; n],
            predicted: None,
            dcorr: vec![0.0; n],
            f: vec![0.0; n],
            dy: vec![0.0; n],
            inv_scale: vec![0.0; n],
            sums: Vec::new(),
            n_sw: clamps.map_or(0, |c| c.count()),
            switches: Switches::new(clamps, y0),
            st,
        })
    }

    /// Differences of a higher order from the solution before `t0`:
    /// instead of order 1 and a step from the first derivatives, the order `q` and the step `h` that the error
    /// estimates of the history's own differences allow, `D_j = ∇^j y(t0)`
    /// at that step for `j ≤ q + 2` (the first step's order and error
    /// estimates read the last two).
    ///
    /// The step is found from a trial step (`past.step`): at each, every
    /// order's estimate `‖C_q ∇^{q+1} y‖` gives the step that would bring
    /// it to the tolerance, and the largest is taken, within a factor of
    /// ten of the trial, until it moves less than that (three rounds at
    /// most). The history must reach `MAX_ORDER + 2` such steps back.
    fn warm_start(&mut self, past: &History<'_>) {
        let k = MAX_ORDER + 2;
        let reach = past.reach / (k as f64 + 1.0);
        let mut h = past
            .step
            .min(reach)
            .min(self.cfg.max_step)
            .min(self.t_end - self.t);
        if h.is_nan() || h <= self.min_step() {
            return;
        }
        let mut w = vec![0.0; self.n];
        inverse_weights(&mut w, &self.d[0], self.cfg.rtol, self.cfg.atol);
        let mut diff: Vec<Vec<f64>> = vec![vec![0.0; self.n]; k + 1];
        let mut chosen = (1, h);
        for round in 0..3 {
            self.backward_differences(past, h, &mut diff);
            let mut best = (1, 0.0);
            for q in 1..=self.cfg.max_order {
                let e = weighted_error(self.co.error_const[q], &diff[q + 1], &w, &mut self.sums);
                let hq = h * (0.9 * e.powf(-1.0 / (q as f64 + 1.0))).min(MAX_FACTOR);
                if hq > best.1 {
                    best = (q, hq);
                }
            }
            let next = best
                .1
                .min(reach)
                .min(self.cfg.max_step)
                .min(self.t_end - self.t);
            chosen = (best.0, next);
            if round == 2 || (0.5..=2.0).contains(&(next / h)) {
                break;
            }
            h = next;
        }
        let (q, h_new) = chosen;
        if h_new.is_nan() || h_new <= self.min_step() {
            return;
        }
        if h_new.to_bits() != h.to_bits() {
            self.backward_differences(past, h_new, &mut diff);
        }
        for (j, dj) in self.d.iter_mut().enumerate() {
            if j <= q + 2 {
                dj.copy_from_slice(&diff[j]);
            } else {
                dj.fill(0.0);
            }
        }
        self.order = q;
        self.h_abs = h_new;
        self.n_equal = 0;
        self.predicted = None;
    }

    /// `∇^j y(t0)` at step `h` for `j = 0..diff.len()`, from the history
    /// at `t0 − i h` (`y(t0)` itself is `D_0`).
    fn backward_differences(&mut self, past: &History<'_>, h: f64, diff: &mut [Vec<f64>]) {
        diff[0].copy_from_slice(&self.d[0]);
        for (i, di) in diff.iter_mut().enumerate().skip(1) {
            (past.eval)(self.t - i as f64 * h, di);
        }
        for j in 1..diff.len() {
            for i in (j..diff.len()).rev() {
                let (lo, hi) = diff.split_at_mut(i);
                for (b, &a) in hi[0].iter_mut().zip(&lo[i - 1]) {
                    *b = a - *b;
                }
            }
        }
    }

    /// The shortest step at the current time.
    fn min_step(&self) -> f64 {
        10.0 * (self.t.abs() * f64::EPSILON).max(f64::MIN_POSITIVE)
    }

    /// Rescales the differences to a new step `h_abs * factor`
    /// (Shampine's `D <- D R U`) and restarts the count of equal steps.
    fn rescale(&mut self, factor: f64) {
        change_d(&mut self.d, self.order, factor);
        self.n_equal = 0;
        self.predicted = None;
    }

    /// `gamma_k / alpha_order` for `k = 1..=order` (psi's coefficients).
    fn psi_coefficients(&self) -> [f64; MAX_ORDER + 1] {
        let mut gk = [0.0; MAX_ORDER + 1];
        for k in 1..=self.order {
            gk[k] = self.co.gamma[k] / self.co.alpha[self.order];
        }
        gk
    }

    /// Keeps the step within `[min_step, max_step]`.
    fn bound_step(&mut self) {
        let min_step = self.min_step();
        if self.h_abs > self.cfg.max_step {
            self.rescale(self.cfg.max_step / self.h_abs);
            self.h_abs = self.cfg.max_step;
        } else if self.h_abs < min_step {
            self.rescale(min_step / self.h_abs);
            self.h_abs = min_step;
        }
    }

    /// Attempts steps, halving on a Newton failure and shrinking on a
    /// failed error test, until one is accepted; returns its end and its
    /// Newton iterations. On return `y_new` is the step's solution and
    /// `dcorr` its correction `y_new - y_pred`.
    fn step(&mut self) -> Result<(f64, usize), IntegrationError> {
        let min_step = self.min_step();
        let mut current_jac = false;
        loop {
            if self.h_abs < min_step {
                let (index, value) = largest(&self.d[0]);
                return Err(IntegrationError::StepTooSmall {
                    t: self.t,
                    h: self.h_abs,
                    index,
                    value,
                });
            }
            let mut t_new = self.t + self.h_abs;
            if t_new > self.t_end || (self.t_end - t_new) < min_step {
                t_new = self.t_end;
                self.rescale((t_new - self.t) / self.h_abs);
            }
            let h = t_new - self.t;
            self.h_abs = h;
            let gk = self.psi_coefficients();
            self.predict(&gk);
            let c = h / self.co.alpha[self.order];
            let (converged, iters) = self.solve_newton(c, t_new, &mut current_jac)?;
            if !converged {
                self.st.rejected += 1;
                self.h_abs *= 0.5;
                self.rescale(0.5);
                continue;
            }
            if self.n_sw > 0 {
                let order = self.order;
                if self
                    .switches
                    .locate(&self.d[..=order], &self.dcorr, &self.y_new, self.t, t_new)
                {
                    self.move_to_new_piece(h, &gk);
                }
            }
            let err = self.error_norm();
            if err > 1.0 {
                self.switches.restore(&mut self.d);
                self.st.rejected += 1;
                let safety = safety(iters);
                let factor = MIN_FACTOR.max(safety * err.powf(-1.0 / (self.order as f64 + 1.0)));
                self.h_abs *= factor;
                self.rescale(factor);
                continue;
            }
            return Ok((t_new, iters));
        }
    }

    /// The prediction `y_pred = sum_{k <= order} D_k` (into `y_new`, the
    /// Newton iteration's start, with `dcorr = 0`),
    /// `psi = sum_k gamma_k / alpha_order D_k` and the inverse weights
    /// `1 / (atol + rtol |y_pred|)`, in one pass.
    ///
    /// When the last accepted step made the prediction already (the step
    /// and the order unchanged since), only `dcorr` and the weights are
    /// set here.
    fn predict(&mut self, gk: &[f64; MAX_ORDER + 1]) {
        crate::wide::pick!(self.predict_avx2(gk), self.predict_base(gk))
    }

    crate::wide::twice! {
        /// The body of [`Self::predict`], compiled twice ([`crate::wide`]).
        fn predict_base / predict_avx2(&mut self, gk: &[f64; MAX_ORDER + 1]) {
            let (rtol, atol) = (self.cfg.rtol, self.cfg.atol);
            if self.predicted.take() == Some(self.order) {
                let y_pred = &self.y_new;
                team::chunked(
                    [&mut self.dcorr, &mut self.inv_scale],
                    &mut self.sums,
                    &|r, [dcorr, inv_scale]| {
                        dcorr.fill(0.0);
                        inverse_weights(inv_scale, &y_pred[r], rtol, atol);
                        0.0
                    },
                );
                return;
            }
            let dd = &self.d[..=self.order];
            team::chunked(
                [
                    &mut self.y_new,
                    &mut self.dcorr,
                    &mut self.psi,
                    &mut self.inv_scale,
                ],
                &mut self.sums,
                &|r, [y_pred, dcorr, psi, inv_scale]| {
                    let rest = dd[1..].iter().map(|dk| &dk[r.clone()]);
                    prediction_sums(&dd[0][r.clone()], rest, gk, y_pred, psi);
                    dcorr.fill(0.0);
                    inverse_weights(inv_scale, y_pred, rtol, atol);
                    0.0
                },
            );
        }
    }

    /// Solves the step's equation `c f(t_new, y_pred + d) - psi - d = 0`
    /// by a modified Newton iteration, refactorising when `c` moved by
    /// more than [`Bdf::refactor_ratio`] and retrying once with a fresh
    /// Jacobian. Returns whether it converged and the iterations.
    fn solve_newton(
        &mut self,
        c: f64,
        t_new: f64,
        current_jac: &mut bool,
    ) -> Result<(bool, usize), IntegrationError> {
        loop {
            self.refactor_if_stale(c)?;
            // y_new is at the prediction here (every path back to this
            // point puts it there)
            let start = self.newton_start(c, t_new)?;
            let (converged, iters) = self.iterate(c, t_new, &start);
            if converged {
                self.fresh_failures = 0;
                return Ok((true, iters));
            }
            if *current_jac {
                self.fresh_failures += 1;
                if self.fresh_failures >= 2
                    && !self.newton.exact()
                    && self.cfg.solver == NewtonSolver::Auto
                {
                    // the couplings between blocks are not mild here
                    self.newton.fall_back();
                    self.st.solver_fallback = true;
                    self.fresh_failures = 0;
                }
                return Ok((false, iters));
            }
            // back to the prediction for the Jacobian and the next try
            let order = self.order;
            predict(
                &self.d[..=order],
                &mut self.y_new,
                &mut self.dcorr,
                &mut self.sums,
            );
            self.sys.jacobian(t_new, &self.y_new, &mut self.newton.jac);
            self.jac_piecewise = self.sys.linear_piece(&self.y_new, &mut self.piece_jac);
            self.st.jacobian_evaluations += 1;
            self.newton.factored = false;
            *current_jac = true;
        }
    }

    /// Factorises `I - c J` unless the current factorisation is of a `c`
    /// within [`Bdf::refactor_ratio`].
    fn refactor_if_stale(&mut self, c: f64) -> Result<(), IntegrationError> {
        let stale = !self.newton.factored || (c / self.lu_c - 1.0).abs() > self.cfg.refactor_ratio;
        if !stale {
            return Ok(());
        }
        // the rate of a block matrix comes from the couplings between
        // blocks, which scale with c; another matrix starts unknown
        self.known_rate = if self.newton.cheap() && self.newton.factored {
            self.known_rate.map(|r| r * (c / self.lu_c).max(1.0))
        } else {
            None
        };
        self.newton.factor(c, self.t)?;
        self.st.factorizations += 1;
        self.lu_c = c;
        Ok(())
    }

    /// Where the iteration stands on the system's linear pieces; a block
    /// matrix is remade on the prediction's piece if the Jacobian's
    /// differs (it is cheap to remake).
    fn newton_start(&mut self, c: f64, t_new: f64) -> Result<NewtonStart, IntegrationError> {
        let newton = &mut self.newton;
        // the matrix is that of this c up to the rounding of `t + h - t`,
        // which moves `c` by ulps of `t / h`
        let c_exact = (c / self.lu_c - 1.0).abs() <= C_ROUNDING;
        // the first correction's right-hand side at the prediction, with
        // its piece where that is asked (one evaluation of the clamps)
        let ask_piece = c_exact && self.jac_piecewise && (newton.exact() || newton.cheap());
        let pred_piecewise = if ask_piece {
            self.sys
                .rhs_and_piece(t_new, &self.y_new, &mut self.f, &mut self.piece_pred)
        } else {
            self.sys.rhs(t_new, &self.y_new, &mut self.f);
            false
        };
        self.st.rhs_evaluations += 1;
        if pred_piecewise && newton.cheap() && self.piece_pred != self.piece_jac {
            // a block matrix is cheap to remake: keep its blocks exact on
            // the prediction's piece
            self.sys.jacobian(t_new, &self.y_new, &mut newton.jac);
            self.st.jacobian_evaluations += 1;
            self.piece_jac.clone_from(&self.piece_pred);
            newton.factor(c, self.t)?;
            self.st.factorizations += 1;
        }
        let on_jac_piece = pred_piecewise && self.piece_pred == self.piece_jac;
        // the block LU at its own c, made on the prediction's piece, with
        // a measured contraction rate: the first correction may be
        // accepted from that rate (the faer fallback of block-Jacobi
        // always checks a second one)
        let rate_before = if newton.cheap() {
            self.known_rate.filter(|_| on_jac_piece)
        } else {
            None
        };
        Ok(NewtonStart {
            piecewise_exact: newton.exact() && on_jac_piece,
            on_jac_piece,
            rate_before,
        })
    }

    /// At most `NEWTON_MAXITER` corrections
    /// `d += (I - c J)^-1 (c f(y_pred + d) - psi - d)`, stopped when the
    /// contraction rate `r` says the remaining error `r / (1 - r) ||dd||`
    /// is below the Newton tolerance, or (one correction) when the
    /// equation is affine on the matrix's piece. Returns whether it
    /// converged and the iterations.
    fn iterate(&mut self, c: f64, t_new: f64, start: &NewtonStart) -> (bool, usize) {
        let newton_tol = self.co.newton_tol;
        let mut old_norm: Option<f64> = None;
        let mut k_done = 0;
        self.switches.end_known = false;
        for k in 0..NEWTON_MAXITER {
            k_done = k + 1;
            // the first right-hand side, at the prediction, is
            // `newton_start`'s
            if k > 0 {
                self.sys.rhs(t_new, &self.y_new, &mut self.f);
                self.st.rhs_evaluations += 1;
            }
            let x = Correction {
                c,
                f: &self.f,
                psi: &self.psi,
                inv_scale: &self.inv_scale,
            };
            // the correction's weighted norm, applied in the same pass (a
            // diverging iteration is discarded as a whole)
            let Some(sum) = self.newton.correct(
                &x,
                &mut self.dy,
                &mut self.y_new,
                &mut self.dcorr,
                &mut self.sums,
            ) else {
                break;
            };
            self.st.solves += 1;
            let dy_norm = (sum / self.n as f64).sqrt();
            let rate = old_norm.map(|o| dy_norm / o);
            if k == 1 && self.newton.cheap() && start.on_jac_piece {
                self.known_rate = rate;
            }
            if let Some(r) = rate {
                if r >= 1.0
                    || r.powi((NEWTON_MAXITER - k) as i32) / (1.0 - r) * dy_norm > newton_tol
                {
                    break;
                }
            }
            if dy_norm == 0.0 || rate.is_some_and(|r| r / (1.0 - r) * dy_norm < newton_tol) {
                return (true, k_done);
            }
            if k == 0 && self.affine_after_first(start, dy_norm) {
                // its last check took the solution's piece from `S y`
                self.switches.end_known = self.switches.shares_pieces();
                return (true, k_done);
            }
            old_norm = Some(dy_norm);
        }
        (false, k_done)
    }

    /// Whether the first correction solved the step's equation: an exact
    /// Jacobian of an affine piece solves the (affine) Newton equation in
    /// one step, and so, within the measured rate, does a block matrix;
    /// either only if the correction stayed on the matrix's piece.
    fn affine_after_first(&mut self, start: &NewtonStart, dy_norm: f64) -> bool {
        let newton_tol = self.co.newton_tol;
        (start.piecewise_exact && self.stays_on_jac_piece())
            || (start
                .rate_before
                .is_some_and(|r| r < 0.5 && r / (1.0 - r) * dy_norm < RATE_MARGIN * newton_tol)
                && self.stays_on_jac_piece())
    }

    /// Whether `y_new` lies on the Jacobian's linear piece.
    fn stays_on_jac_piece(&mut self) -> bool {
        let piecewise = self.switches.end_piece(&self.y_new, &mut self.piece_new)
            || self.sys.linear_piece(&self.y_new, &mut self.piece_new);
        piecewise && self.piece_new == self.piece_jac
    }

    /// Moves the differences to the new piece after a located clamp
    /// switch, and the step's solution with them: the Newton equation
    /// `c f(y_pred + d) - psi - d = 0` is affine on the piece, and the
    /// moved differences shift the prediction by `P = sum_j dD_j` and psi
    /// by `sum_j g_j dD_j`, so the solution moves by
    /// `(I - c J)^-1 (P - sum_j g_j dD_j)` and the correction `d` by that
    /// less `P`.
    fn move_to_new_piece(&mut self, h: f64, gk: &[f64; MAX_ORDER + 1]) {
        let order = self.order;
        self.switches
            .move_differences(&mut self.d, order, self.t, h);
        self.st.switch_steps += 1;
        let mut coef = [1.0; 3];
        for (j, cj) in coef.iter_mut().enumerate().take(order + 1).skip(1) {
            *cj -= gk[j];
        }
        self.dy.fill(0.0);
        let shift = self.switches.shift(order, self.t, h, &coef, &mut self.dy);
        self.newton.solve(&mut self.dy);
        self.st.solves += 1;
        for (((yv, dc), &v), &p) in self
            .y_new
            .iter_mut()
            .zip(self.dcorr.iter_mut())
            .zip(&*self.dy)
            .zip(shift)
        {
            *yv += v;
            *dc += v - p;
        }
    }

    /// The local error estimate `C_k ||dcorr||` in the norm weighted at
    /// the new state; the inverse weights are kept for the order choice.
    fn error_norm(&mut self) -> f64 {
        crate::wide::pick!(self.error_norm_avx2(), self.error_norm_base())
    }

    crate::wide::twice! {
        /// The body of [`Self::error_norm`], compiled twice ([`crate::wide`]).
        fn error_norm_base / error_norm_avx2(&mut self) -> f64 {
            let (rtol, atol) = (self.cfg.rtol, self.cfg.atol);
            let (yv, dv) = (&self.y_new, &self.dcorr);
            let sum = team::chunked([&mut self.inv_scale], &mut self.sums, &|r, [w]| {
                inverse_weights(w, &yv[r.clone()], rtol, atol);
                weighted_sum_sq(1.0, &dv[r], w)
            });
            self.co.error_const[self.order].abs() * (sum / self.n as f64).sqrt()
        }
    }

    /// After an accepted step: `D_{k+2} = dcorr - D_{k+1}`,
    /// `D_{k+1} = dcorr`, then `D_j += D_{j+1}` for `j = k..0`; and, in
    /// the same pass while the chunk is in cache, the next step's
    /// prediction at this order and step ([`BdfRun::predict`]'s sums, in
    /// its order, so the same bits), into `y_new` and `psi`: most steps
    /// keep both, and the prediction then costs no pass of its own over
    /// the differences.
    fn update_differences(&mut self, t_new: f64) {
        crate::wide::pick!(
            self.update_differences_avx2(t_new),
            self.update_differences_base(t_new)
        )
    }

    crate::wide::twice! {
        /// The body of [`Self::update_differences`], compiled twice ([`crate::wide`]).
        fn update_differences_base / update_differences_avx2(&mut self, t_new: f64) {
            let order = self.order;
            let gk = self.psi_coefficients();
            let dv = &self.dcorr;
            let mut all = self
                .d
                .iter_mut()
                .map(Vec::as_mut_slice)
                .chain([self.y_new.as_mut_slice(), self.psi.as_mut_slice()]);
            let vectors: [&mut [f64]; MAX_ORDER + 5] =
                std::array::from_fn(|_| all.next().expect("the differences, y_new and psi"));
            team::chunked(vectors, &mut self.sums, &|r, mut v| {
                let (v, next) = v.split_at_mut(MAX_ORDER + 3);
                // one pass per difference over the chunk (in cache)
                let (lo, hi) = v.split_at_mut(order + 2);
                for ((a, b), &x) in hi[0].iter_mut().zip(lo[order + 1].iter_mut()).zip(&dv[r]) {
                    *a = x - *b;
                    *b = x;
                }
                for k in (0..=order).rev() {
                    let (lo, hi) = v.split_at_mut(k + 1);
                    for (a, b) in lo[k].iter_mut().zip(hi[0].iter()) {
                        *a += b;
                    }
                }
                let (y_pred, psi) = next.split_at_mut(1);
                let rest = v[1..=order].iter().map(|dk| &**dk);
                prediction_sums(v[0], rest, &gk, y_pred[0], psi[0]);
                0.0
            });
            self.predicted = Some(order);
            self.st.steps += 1;
            self.n_equal += 1;
            self.t = t_new;
            self.st.t_final = t_new;
        }
    }

    /// Hands the accepted step, with its dense output, to the observer.
    fn report(&mut self, t_old: f64, observer: &mut dyn StepObserver) -> Flow {
        let flow = observer.step(
            t_old,
            self.t,
            &self.d[0],
            &BdfDense {
                t: self.t,
                h: self.t - t_old,
                order: self.order,
                d: &self.d[..=self.order],
                kinks: self.switches.kinks(),
            },
        );
        if self.n_sw > 0 {
            self.switches.accept(&self.d[0]);
        }
        flow
    }

    /// After `order + 1` equal steps: the order among `k - 1, k, k + 1`
    /// whose error estimate allows the longest step, and that step
    /// (snapped to keep the factorised matrix where it is close).
    fn choose_step_and_order(&mut self, n_iter: usize) {
        let order = self.order;
        if self.n_equal < order + 1 {
            return;
        }
        let (ec, w, sums) = (&self.co.error_const, &self.inv_scale, &mut self.sums);
        let e_m = if order > 1 {
            weighted_error(ec[order - 1], &self.d[order], w, sums)
        } else {
            f64::INFINITY
        };
        let e_0 = weighted_error(ec[order], &self.dcorr, w, sums);
        let e_p = if order < self.cfg.max_order {
            weighted_error(ec[order + 1], &self.d[order + 2], w, sums)
        } else {
            f64::INFINITY
        };
        let factors = [
            e_m.powf(-1.0 / order as f64),
            e_0.powf(-1.0 / (order as f64 + 1.0)),
            e_p.powf(-1.0 / (order as f64 + 2.0)),
        ];
        let best = (0..3)
            .max_by(|&a, &b| factors[a].total_cmp(&factors[b]))
            .unwrap_or(1);
        let new_order = (order as isize + best as isize - 1) as usize;
        let factor = self.snap(new_order, MAX_FACTOR.min(safety(n_iter) * factors[best]));
        if new_order == order && (1.0..1.2).contains(&factor) {
            // keep h (and the factorisation) for small gains
            return;
        }
        self.order = new_order;
        self.h_abs *= factor;
        self.rescale(factor);
    }

    /// A step a little shorter than proposed that keeps the factorised
    /// matrix exact (`c = h / alpha` equal to the LU's) is cheaper than the
    /// proposed one with a stale matrix: snap to it. A shorter step with a
    /// stale block matrix costs a Newton iteration on every step, a
    /// factorisation by blocks about one: drop it.
    fn snap(&mut self, new_order: usize, factor: f64) -> f64 {
        if !(self.newton.factored && self.lu_c.is_finite()) {
            return factor;
        }
        let alpha = self.co.alpha[new_order];
        let c_prop = self.h_abs * factor / alpha;
        if c_prop >= self.lu_c && c_prop <= self.lu_c * (1.0 + self.cfg.refactor_ratio) {
            return self.lu_c * alpha / self.h_abs;
        }
        if c_prop < self.lu_c && self.newton.cheap() {
            self.newton.factored = false;
        }
        factor
    }
}

/// The weighted RMS norm of `e_k a` (`w` the inverse weights).
fn weighted_error(e_k: f64, a: &[f64], w: &[f64], sums: &mut Vec<f64>) -> f64 {
    crate::wide::pick!(
        weighted_error_avx2(e_k, a, w, sums),
        weighted_error_base(e_k, a, w, sums)
    )
}

crate::wide::twice! {
    /// The body of [`weighted_error`], compiled twice ([`crate::wide`]).
    fn weighted_error_base / weighted_error_avx2(e_k: f64, a: &[f64], w: &[f64], sums: &mut Vec<f64>) -> f64 {
        let n = a.len();
        team::scan(n, sums, &|r| weighted_sum_sq(e_k, &a[r.clone()], &w[r]));
        (sums.iter().sum::<f64>() / n as f64).sqrt()
    }
}

/// The step-size safety factor after `iters` Newton iterations (scipy's).
fn safety(iters: usize) -> f64 {
    0.9 * (2 * NEWTON_MAXITER + 1) as f64 / (2 * NEWTON_MAXITER + iters) as f64
}

impl Integrator for Bdf {
    fn integrate(
        &self,
        sys: &dyn OdeSystem,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        observer: &mut dyn StepObserver,
    ) -> Result<IntegrationStats, IntegrationError> {
        let n = sys.dim();
        check_initial(n, y0)?;
        if !(self.rtol > 0.0 && self.atol > 0.0 && (1..=MAX_ORDER).contains(&self.max_order)) {
            return Err(IntegrationError::Invalid(
                "rtol, atol must be positive and max_order in 1..=5".into(),
            ));
        }
        let st = IntegrationStats {
            t_final: t0,
            threads: team::parts(),
            ..Default::default()
        };
        if t_end <= t0 || n == 0 {
            return Ok(st);
        }
        self.integrate_reusing(sys, (t0, t_end), y0, observer, &mut None, None)
    }
}

impl Bdf {
    /// [`Integrator::integrate`] with the Newton matrix's structure taken
    /// from `spare` where it holds one for `sys` (its block orderings cost
    /// about a millisecond at 47 nodes), and left there at the end: for a
    /// caller that runs the BDF in stretches ([`crate::expo`]). With a
    /// `history` of the solution before `t0`, the first step is of the
    /// order and length that its differences allow
    /// ([`BdfRun::warm_start`]) rather than of order 1.
    pub(crate) fn integrate_reusing(
        &self,
        sys: &dyn OdeSystem,
        (t0, t_end): (f64, f64),
        y0: &[f64],
        observer: &mut dyn StepObserver,
        spare: &mut Option<Newton>,
        history: Option<&History<'_>>,
    ) -> Result<IntegrationStats, IntegrationError> {
        let n = sys.dim();
        check_initial(n, y0)?;
        if !(self.rtol > 0.0 && self.atol > 0.0 && (1..=MAX_ORDER).contains(&self.max_order)) {
            return Err(IntegrationError::Invalid(
                "rtol, atol must be positive and max_order in 1..=5".into(),
            ));
        }
        let st = IntegrationStats {
            t_final: t0,
            threads: team::parts(),
            ..Default::default()
        };
        if t_end <= t0 || n == 0 {
            return Ok(st);
        }
        let newton = match spare.take() {
            Some(mut nw) if nw.reusable(n, self.solver) => {
                nw.factored = false;
                nw
            }
            _ => Newton::new(sys, self.solver)?,
        };
        let mut run = BdfRun::start(self, sys, (t0, t_end), y0, st, newton)?;
        if let Some(past) = history {
            run.warm_start(past);
        }
        let result = loop {
            run.bound_step();
            let (t_new, n_iter) = match run.step() {
                Ok(v) => v,
                Err(e) => break Err(e),
            };
            let t_old = run.t;
            run.update_differences(t_new);
            if run.report(t_old, observer) == Flow::Stop {
                run.st.stopped = true;
                break Ok(());
            }
            if run.t >= t_end {
                break Ok(());
            }
            run.choose_step_and_order(n_iter);
        };
        let st = std::mem::take(&mut run.st);
        *spare = Some(run.newton);
        result.map(|()| st)
    }
}

/// The integrators a user picks by name (`cbdo simulate --method`,
/// `cbdo.simulate(method=...)`), with the tolerances they share.
#[derive(Debug, Clone, PartialEq)]
pub enum Method {
    /// The exponential spans on the long linear pieces and the BDF between
    /// them ([`crate::expo::PiecewiseExp`]; the default).
    Exp(crate::expo::PiecewiseExp),
    /// The BDF alone.
    Bdf(Bdf),
    /// Fixed-step RK4, for validation.
    Rk4(Rk4),
}

impl Method {
    /// `exp`, `bdf` or `rk4` at the tolerances `rtol`, `atol` (the spans'
    /// and the BDF's) and the RK4 step `rk4_step`.
    ///
    /// # Errors
    /// A message naming the known methods.
    pub fn parse(name: &str, rtol: f64, atol: f64, rk4_step: f64) -> Result<Self, String> {
        let bdf = Bdf {
            rtol,
            atol,
            ..Bdf::default()
        };
        match name {
            "exp" => Ok(Self::Exp(crate::expo::PiecewiseExp {
                bdf,
                ..Default::default()
            })),
            "bdf" => Ok(Self::Bdf(bdf)),
            "rk4" => Ok(Self::Rk4(Rk4 { step: rk4_step })),
            _ => Err(format!("method must be exp, bdf or rk4, got '{name}'")),
        }
    }

    /// The integrator.
    pub fn integrator(&self) -> &dyn Integrator {
        match self {
            Self::Exp(e) => e,
            Self::Bdf(b) => b,
            Self::Rk4(r) => r,
        }
    }

    /// Vectors of the state's length it keeps beyond the BDF's (the
    /// spans' Krylov basis), for a memory estimate.
    pub fn extra_vectors(&self) -> usize {
        match self {
            Self::Exp(e) => e.max_dim + 1,
            Self::Bdf(_) | Self::Rk4(_) => 0,
        }
    }
}

/// Classical fixed-step fourth-order Runge–Kutta (for validation on
/// non-stiff settings; it needs steps below the fastest time constant).
#[derive(Debug, Clone, PartialEq)]
pub struct Rk4 {
    /// The step.
    pub step: f64,
}

struct Rk4Dense<'a> {
    t0: f64,
    h: f64,
    y0: &'a [f64],
    y1: &'a [f64],
    f0: &'a [f64],
    f1: &'a [f64],
}

impl DenseOutput for Rk4Dense<'_> {
    /// Cubic Hermite interpolation.
    fn eval(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]) {
        let s = (t - self.t0) / self.h;
        let (h00, h10, h01, h11) = (
            2.0 * s.powi(3) - 3.0 * s * s + 1.0,
            s.powi(3) - 2.0 * s * s + s,
            -2.0 * s.powi(3) + 3.0 * s * s,
            s.powi(3) - s * s,
        );
        for (o, i) in out.iter_mut().zip(range) {
            *o = h00 * self.y0[i]
                + h10 * self.h * self.f0[i]
                + h01 * self.y1[i]
                + h11 * self.h * self.f1[i];
        }
    }
}

impl Integrator for Rk4 {
    fn integrate(
        &self,
        sys: &dyn OdeSystem,
        t0: f64,
        y0: &[f64],
        t_end: f64,
        observer: &mut dyn StepObserver,
    ) -> Result<IntegrationStats, IntegrationError> {
        let n = sys.dim();
        check_initial(n, y0)?;
        if self.step.is_nan() || self.step <= 0.0 {
            return Err(IntegrationError::Invalid(
                "the RK4 step must be positive".into(),
            ));
        }
        let mut st = IntegrationStats {
            t_final: t0,
            threads: 1,
            ..Default::default()
        };
        let mut y = y0.to_vec();
        let (mut k1, mut k2, mut k3, mut k4) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let mut tmp = vec![0.0; n];
        let mut y_old = vec![0.0; n];
        let mut f_new = vec![0.0; n];
        let steps = ((t_end - t0) / self.step).ceil().max(0.0) as usize;
        sys.rhs(t0, &y, &mut k1);
        for s in 0..steps {
            let t = t0 + s as f64 * self.step;
            let h = (t_end - t).min(self.step);
            for i in 0..n {
                tmp[i] = y[i] + 0.5 * h * k1[i];
            }
            sys.rhs(t + 0.5 * h, &tmp, &mut k2);
            for i in 0..n {
                tmp[i] = y[i] + 0.5 * h * k2[i];
            }
            sys.rhs(t + 0.5 * h, &tmp, &mut k3);
            for i in 0..n {
                tmp[i] = y[i] + h * k3[i];
            }
            sys.rhs(t + h, &tmp, &mut k4);
            y_old.copy_from_slice(&y);
            for i in 0..n {
                y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            sys.rhs(t + h, &y, &mut f_new);
            st.rhs_evaluations += 5;
            st.steps += 1;
            st.t_final = t + h;
            let dense = Rk4Dense {
                t0: t,
                h,
                y0: &y_old,
                y1: &y,
                f0: &k1,
                f1: &f_new,
            };
            if observer.step(t, t + h, &y, &dense) == Flow::Stop {
                st.stopped = true;
                return Ok(st);
            }
            std::mem::swap(&mut k1, &mut f_new);
        }
        Ok(st)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A method's name gives that integrator at the given tolerances; an
    /// unknown name is an error naming the known ones.
    #[test]
    fn a_method_is_picked_by_name_with_its_tolerances() {
        let bdf = Bdf {
            rtol: 1e-7,
            atol: 1e-9,
            ..Bdf::default()
        };
        let exp = crate::expo::PiecewiseExp {
            bdf: bdf.clone(),
            ..Default::default()
        };
        let pick = |name| Method::parse(name, 1e-7, 1e-9, 0.5).unwrap();
        assert_eq!(pick("exp"), Method::Exp(exp));
        assert_eq!(pick("bdf"), Method::Bdf(bdf));
        assert_eq!(pick("rk4"), Method::Rk4(Rk4 { step: 0.5 }));
        let e = Method::parse("euler", 1e-7, 1e-9, 0.5).unwrap_err();
        assert!(
            e.contains("exp, bdf or rk4") && e.contains("'euler'"),
            "{e}"
        );
        assert_eq!(
            Method::parse("exp", 1e-8, 1e-10, 1e-5)
                .unwrap()
                .extra_vectors(),
            41
        );
        assert_eq!(
            Method::parse("bdf", 1e-8, 1e-10, 1e-5)
                .unwrap()
                .extra_vectors(),
            0
        );
    }

    /// Records every step's end and state.
    struct Ends(Vec<(u64, Vec<u64>)>);

    impl StepObserver for Ends {
        fn step(&mut self, _t0: f64, t1: f64, y: &[f64], _d: &dyn DenseOutput) -> Flow {
            self.0
                .push((t1.to_bits(), y.iter().map(|v| v.to_bits()).collect()));
            Flow::Continue
        }
    }

    /// A run on a borrowed Newton structure (one a previous run left, its
    /// factors stale) is the run on a fresh one, bit for bit, and leaves
    /// the structure for the next.
    #[test]
    fn a_borrowed_newton_structure_changes_no_bit() {
        let sc = crate::scenario::example(12, 0.85, crate::scenario::CoverKind::Paper, 1).unwrap();
        let cl = sc.assemble(15.0).unwrap();
        let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
        let ode = crate::assembly::LoopOde::new(&cl);
        let bdf = Bdf::default();
        let mut fresh = Ends(Vec::new());
        let st = bdf.integrate(&ode, 0.0, &z0, 0.5, &mut fresh).unwrap();
        let mut spare = None;
        let mut first = Ends(Vec::new());
        bdf.integrate_reusing(&ode, (0.0, 0.2), &z0, &mut first, &mut spare, None)
            .unwrap();
        assert!(spare.is_some(), "the structure is handed back");
        let mut again = Ends(Vec::new());
        let st2 = bdf
            .integrate_reusing(&ode, (0.0, 0.5), &z0, &mut again, &mut spare, None)
            .unwrap();
        assert_eq!(st, st2);
        assert!(fresh.0 == again.0, "the same steps and states");
    }

    /// A start from the solution's history (`y0 = e^{-t}`, `y1 = e^{-t} +
    /// e^{-50 t} / 2`, exact before `t0 = 1`) takes a first step of the
    /// order and length its differences allow, fewer steps than a start at
    /// order 1, and ends as accurately.
    #[test]
    fn a_start_from_the_history_takes_fewer_steps_as_accurately() {
        let a = crate::assembly::Csr::from_triplets(
            2,
            2,
            vec![(0, 0, -1.0), (1, 0, 49.0), (1, 1, -50.0)],
        );
        let ode = crate::assembly::LinearOde::new(a);
        let ode_exact = |t: f64| [(-t).exp(), (-t).exp() + 0.5 * (-50.0 * t).exp()];
        let exact = |t: f64, out: &mut [f64]| out.copy_from_slice(&ode_exact(t));
        let bdf = Bdf::default();
        let y0 = ode_exact(1.0);
        let runs: Vec<(Ends, IntegrationStats)> = [false, true]
            .into_iter()
            .map(|warm| {
                let history = History {
                    eval: &exact,
                    reach: 1.0,
                    step: 1e-3,
                };
                let mut ends = Ends(Vec::new());
                let st = bdf
                    .integrate_reusing(
                        &ode,
                        (1.0, 3.0),
                        &y0,
                        &mut ends,
                        &mut None,
                        warm.then_some(&history),
                    )
                    .unwrap();
                (ends, st)
            })
            .collect();
        let first = |e: &Ends| f64::from_bits(e.0[0].0) - 1.0;
        let (cold, warm) = (&runs[0], &runs[1]);
        assert!(
            first(&warm.0) > 100.0 * first(&cold.0),
            "first steps: warm {:e}, cold {:e}",
            first(&warm.0),
            first(&cold.0)
        );
        assert!(
            warm.1.steps < cold.1.steps,
            "{} steps against {}",
            warm.1.steps,
            cold.1.steps
        );
        let want = ode_exact(3.0);
        for (ends, _) in &runs {
            let last = &ends.0.last().unwrap().1;
            for (v, w) in last.iter().zip(want) {
                let err = (f64::from_bits(*v) - w).abs() / w.abs();
                assert!(err < 1e-6, "relative error {err:e} at t = 3");
            }
        }
    }

    /// A rejected step puts back exactly the differences before the move:
    /// kinks whose columns overlap (an entry moved twice), at orders 1, 2
    /// and 5 (one, two and three differences moved).
    #[test]
    fn a_rejected_step_puts_back_the_moved_differences() {
        let n = 9;
        for order in [1usize, 2, 5] {
            let mut d: Vec<Vec<f64>> = (0..=order)
                .map(|j| {
                    (0..n)
                        .map(|i| ((i * 7 + j * 3) as f64 * 0.37).sin())
                        .collect()
                })
                .collect();
            let before = d.clone();
            let mut sw = Switches::new(None, &[]);
            sw.kinks = vec![
                Kink {
                    t: 0.25,
                    jump: vec![(1, 2.0), (4, -1.5), (8, 0.75)],
                },
                Kink {
                    t: 0.75,
                    jump: vec![(4, 3.0), (0, 1.0)],
                },
            ];
            sw.move_differences(&mut d, order, 1.0, 0.5);
            let moved = (0..=order.min(2)).filter(|&j| d[j] != before[j]).count();
            assert_eq!(moved, order.min(2) + 1, "order {order}");
            sw.restore(&mut d);
            for (a, b) in d.iter().flatten().zip(before.iter().flatten()) {
                assert_eq!(a.to_bits(), b.to_bits(), "order {order}");
            }
            assert!(!sw.moved);
        }
    }

    /// The branch-free clamp state is the plain definition (upper clamp
    /// first, then lower, else free) at and around the levels, at zeros of
    /// both signs, infinities and NaN, for positive, zero, negative,
    /// infinite and NaN levels.
    /// The norms' eight-accumulator sum is the plain sum of the squares
    /// to rounding, and has the bits of its stated order (entry `i` into
    /// accumulator `i mod 8`, pairwise, then the tail), for every length
    /// around the lanes and for vectors of unequal length.
    #[test]
    fn the_eight_lane_sum_of_squares_is_the_sum() {
        let mut x = 0.37_f64;
        let mut next = || {
            x = (x * 997.0 + 0.123).fract();
            (x - 0.5) * 10f64.powi((x * 12.0) as i32 - 6)
        };
        for n in 0..=41 {
            let a: Vec<f64> = (0..n).map(|_| next()).collect();
            let w: Vec<f64> = (0..n + n % 3).map(|_| next().abs()).collect();
            let k = 0.25 + next().abs();
            let got = weighted_sum_sq(k, &a, &w);
            let plain: f64 = a.iter().zip(&w).map(|(a, w)| (k * a * w).powi(2)).sum();
            assert!(
                (got - plain).abs() <= 1e-14 * plain,
                "n = {n}: {got} against {plain}"
            );
            let body = n - n % SUM_LANES;
            let mut acc = [0.0; SUM_LANES];
            for i in 0..body {
                acc[i % SUM_LANES] += (k * a[i] * w[i]) * (k * a[i] * w[i]);
            }
            let mut tail = 0.0;
            for i in body..n {
                tail += (k * a[i] * w[i]) * (k * a[i] * w[i]);
            }
            let want = (((acc[0] + acc[1]) + (acc[2] + acc[3]))
                + ((acc[4] + acc[5]) + (acc[6] + acc[7])))
                + tail;
            assert_eq!(got.to_bits(), want.to_bits(), "n = {n}");
        }
    }

    #[test]
    fn the_clamp_state_is_the_plain_definition() {
        let plain = |w: f64, level: f64| -> i8 {
            if w >= level {
                1
            } else if w <= -level {
                -1
            } else {
                0
            }
        };
        let levels = [2.5, 1e-300, 0.0, -0.0, -1.0, f64::INFINITY, f64::NAN];
        let mut values = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for l in [2.5f64, 1e-300, 1.0] {
            values.extend([
                l,
                -l,
                l.next_up(),
                l.next_down(),
                -l.next_up(),
                -l.next_down(),
            ]);
        }
        let mut states = [0usize; 3];
        for &level in &levels {
            for &w in &values {
                let s = clamp_state(w, level);
                assert_eq!(s, plain(w, level), "w = {w:e}, level = {level:e}");
                states[(s + 1) as usize] += 1;
            }
        }
        assert!(states.iter().all(|&c| c > 5), "{states:?}");
    }

    /// The backward differences `nabla^j p(t)`, `j = 0..=order`, of step
    /// `h` of the polynomial with coefficients `c` (lowest first).
    fn backward(c: &[f64], t: f64, h: f64, order: usize) -> Vec<f64> {
        let p = |s: f64| c.iter().rev().fold(0.0, |acc, &a| acc * s + a);
        let mut v: Vec<f64> = (0..=order).map(|k| p(t - h * k as f64)).collect();
        let mut out = vec![v[0]];
        for _ in 0..order {
            for k in 0..v.len() - 1 {
                v[k] -= v[k + 1];
            }
            v.pop();
            out.push(v[0]);
        }
        out
    }

    /// A step change maps the differences of a polynomial of degree up to
    /// the order on the old grid to those on the new one, for every entry
    /// (entries in several chunks, lanes left over at the end), and leaves
    /// the differences above the order alone.
    #[test]
    fn a_step_change_keeps_the_polynomial() {
        let n = 2 * team::CHUNK + 13;
        let (t, h) = (0.7, 0.05);
        for order in 1..=MAX_ORDER {
            for factor in [0.2, 0.5, 1.3, 4.0] {
                let polys: Vec<Vec<f64>> = (0..n)
                    .map(|i| {
                        (0..=order)
                            .map(|k| ((i * 7 + k * 3) % 11) as f64 - 5.0)
                            .collect()
                    })
                    .collect();
                let mut d = vec![vec![0.0; n]; MAX_ORDER + 3];
                for (i, c) in polys.iter().enumerate() {
                    for (j, v) in backward(c, t, h, order).into_iter().enumerate() {
                        d[j][i] = v;
                    }
                    d[order + 1][i] = 1.5;
                }
                change_d(&mut d, order, factor);
                for (i, c) in polys.iter().enumerate() {
                    let want = backward(c, t, h * factor, order);
                    for (j, w) in want.iter().enumerate() {
                        let got = d[j][i];
                        assert!(
                            (got - w).abs() <= 1e-9 * (1.0 + w.abs()),
                            "order {order}, factor {factor}, entry {i}, D_{j}: {got} vs {w}"
                        );
                    }
                    assert_eq!(d[order + 1][i].to_bits(), 1.5f64.to_bits());
                }
            }
        }
    }
}
