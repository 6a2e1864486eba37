//! Exact integration of a piecewise-affine system's long linear pieces.
//!
//! On a linear piece the closed loop is affine, `z' = J z + c`, and its
//! solution is an exponential: `[z(t0 + s); 1] = exp(s Ã) [z(t0); 1]` with
//! `Ã = [[J, c], [0, 0]]`. [`PiecewiseExp`] approximates it by a
//! shift-and-invert Krylov space (van den Eshof and Hochbruck, SIAM J. Sci.
//! Comput. 27 (2006)): the Arnoldi process on `(I − σ Ã)⁻¹` gives `V_m`
//! and `H_m`, and
//!
//! `exp(s Ã) v ≈ β V_m exp(s H̃_m) e_1`,  `H̃_m = (I − H_m⁻¹) / σ`,
//!
//! which holds for every `s` of the span at once and is not limited by the
//! stiffness: the last piece of the paper's 47-node loop, 0.04 to 10 s,
//! which the BDF crosses in about 330 steps, takes three spans of Krylov
//! dimension 16, 9 and 9 here. The
//! solves with `I − σ J` are exact: the block-diagonal part is factorised
//! by the BDF's block LU, and the couplings between blocks are iterated on
//! to the last bits (two or three block solves on the paper's loop, whose
//! couplings between blocks are of order 1e-9; where the iteration is
//! slow, the sparse LU of the whole matrix). Where the pieces are short (a
//! saturation window, where a clamp switches every step or two), the BDF
//! integrates, and a span is tried again once the loop has stayed
//! [`PiecewiseExp::settle`] steps in one piece with no clamp at its level.
//! A span that a switch ends stops just before it, and the BDF after it
//! starts from the span's solution, at the order and step that the
//! backward differences of that solution allow, instead of at order 1
//! with a step from the first derivatives (on the paper's loop 2.8e-4 s
//! instead of 1.1e-7 s); its first step crosses the switch.
//!
//! A span's accuracy is judged at checkpoints of the Krylov dimension
//! (`judge`): where two successive ones agree to a tenth of the
//! tolerance, or where their distances shrink fast enough from one pair
//! to the next that what is left after the later one is within it.
//!
//! The small exponential is evaluated through the eigendecomposition of
//! `H_m` (whose eigenvectors are `H̃_m`'s; checked: a span whose terms do
//! not add up to `e_1` at `s = 0` is not used). The span ends where the
//! clamps' arguments `w = S z` cross a level: they are followed in the
//! small space (`S V_m`), eight points at a time, and a crossing is
//! narrowed by eight points inside its bracket at a time. The
//! observer sees the span as steps, two per decade of `s`, with a dense
//! output that also gives the exact integral of a sum of squares
//! ([`DenseOutput::integral_of_squares`], the performance index).
//!
//! **Cost.** A Krylov iteration (two block solves, the
//! orthogonalisation, a share of the small eigendecompositions) costs
//! two to three BDF steps. On the paper's loop the spans win by far on the
//! last piece and about break even on the first one, whose fast transient
//! needs the largest spaces; overall the integrator is 1.2–1.6× faster
//! than [`Bdf`] at 47 to 1,000 nodes (1.1× at 12), with errors of `I_x`
//! no larger and up to thirteen times smaller at the same tolerances
//! (`docs/closed-loop.md`, *Exponential spans on the linear pieces*;
//! `cargo run --release -p bench-suite --bin scaling -- expo`), and
//! 1.3–3.4× over 56 loops of 47 and 300 nodes at θ = 2 to 50 with other
//! covers and controllers (`scaling expo-sweep`); on loops of a few hundred
//! states the small eigendecompositions' fixed cost can make it up to 1.7×
//! slower. `cbdo simulate` and `cbdo demo` use it by default.

use std::ops::Range;
use std::sync::OnceLock;

use faer::{c64, Mat};

use crate::integrate::{
    check_initial, clamp_state, Bdf, DenseOutput, Flow, History, IntegrationError,
    IntegrationStats, Integrator, Newton, NewtonSolver, OdeSystem, StepObserver,
};

/// Settings of [`PiecewiseExp`].
#[derive(Debug, Clone, PartialEq)]
pub struct PiecewiseExp {
    /// The integrator of the stretches where the linear pieces are short;
    /// its `rtol` and `atol` also set the spans' tolerance.
    pub bdf: Bdf,
    /// The largest Krylov dimension of a span, at most 64 (default 40).
    pub max_dim: usize,
    /// BDF steps that must end in one linear piece before a span is tried
    /// again (default 8).
    pub settle: usize,
    /// A span's estimated error is at most this fraction of the tolerance
    /// (default 0.1). The checkpoints' Krylov dimensions are far enough
    /// apart that 0.01, 0.1 and 1 gave `I_x` equal to 2e-13 relative on the
    /// paper's 47-node loop; 0.01 took about 20 % longer than 0.1, and 1
    /// about 3 % less.
    pub safety: f64,
}

impl Default for PiecewiseExp {
    fn default() -> Self {
        PiecewiseExp {
            bdf: Bdf::default(),
            max_dim: 40,
            settle: 8,
            safety: 0.1,
        }
    }
}

/// The largest Krylov dimension allowed.
const MAX_DIM: usize = 64;
/// Krylov dimensions at which a span's accuracy is judged.
const CHECKPOINTS: [usize; 9] = [6, 9, 12, 16, 20, 25, 30, 35, 40];
/// Trial times per decade of `s` at which the accuracy is judged, and
/// decades below the target span.
const TRIALS_PER_DECADE: usize = 4;
const TRIAL_DECADES: usize = 8;
/// The target span is this many times the shift `σ`.
const SPAN_PER_SHIFT: f64 = 50.0;
/// A span cut short by a switch within this many of the BDF's last step
/// lengths doubles the wait before the next one, up to `MAX_SETTLE` steps.
const SHORT_SPAN: f64 = 100.0;
const MAX_SETTLE: usize = 1024;
/// Rows of a block of [`KrylovDense::eval_many`]: 256 rows of a basis of
/// 40 columns are 80 KB, which the second-level cache holds.
const EVAL_ROWS: usize = 256;
/// Observed steps per decade of a span, and points per observed step at
/// which the clamps are checked (sixteen per decade).
const STEPS_PER_DECADE: usize = 2;
const CLAMP_CHECKS: usize = 8;

impl Integrator for PiecewiseExp {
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
        if !(self.safety > 0.0
            && (CHECKPOINTS[0]..=MAX_DIM).contains(&self.max_dim)
            && self.settle >= 1)
        {
            return Err(IntegrationError::Invalid(format!(
                "safety must be positive, max_dim in {}..={MAX_DIM} and settle at least 1",
                CHECKPOINTS[0]
            )));
        }
        let mut probe = Vec::new();
        if n == 0 || t_end <= t0 || !sys.linear_piece(y0, &mut probe) {
            return self.bdf.integrate(sys, t0, y0, t_end, observer);
        }
        let mut run = Run::new(self, sys, t0, y0)?;
        let mut target = run.first_target();
        while run.t < t_end {
            let before = run.t;
            match run.span(observer, t_end, &mut target)? {
                SpanEnd::Stop => break,
                SpanEnd::Limit => {
                    run.settle = self.settle;
                    continue;
                }
                SpanEnd::Switch => {
                    // a span that a switch cut short cost more than the
                    // BDF steps it replaced: wait longer before the next
                    if run.t - before < SHORT_SPAN * run.h_bdf {
                        run.settle = (2 * run.settle).min(MAX_SETTLE);
                    }
                }
            }
            if run.t >= t_end {
                break;
            }
            if matches!(run.stretch(observer, t_end, &mut target)?, Flow::Stop) {
                break;
            }
        }
        run.stats.t_final = run.t;
        Ok(run.stats)
    }
}

/// How a span ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SpanEnd {
    /// The observer stopped the run.
    Stop,
    /// At the end of its accuracy (or `t_end`): another span follows.
    Limit,
    /// At a switch of the linear piece, or without progress: the BDF follows.
    Switch,
}

/// The state of one integration.
struct Run<'a> {
    set: &'a PiecewiseExp,
    sys: &'a dyn OdeSystem,
    n: usize,
    t: f64,
    z: Vec<f64>,
    jac: Vec<f64>,
    /// the Krylov basis's storage, kept from span to span (a fresh
    /// allocation of this size is a fresh mapping, whose page faults cost
    /// about a tenth of the run)
    basis: Vec<f64>,
    /// the last span, while the BDF stretch after it may start from its
    /// solution (its basis is the storage kept)
    last: Option<Last>,
    lu: Shifted,
    stats: IntegrationStats,
    /// BDF steps in one piece before the next span
    settle: usize,
    /// the BDF's last step length
    h_bdf: f64,
}

impl<'a> Run<'a> {
    fn new(
        set: &'a PiecewiseExp,
        sys: &'a dyn OdeSystem,
        t0: f64,
        y0: &[f64],
    ) -> Result<Self, IntegrationError> {
        let n = sys.dim();
        let ri = sys.jacobian_pattern().1;
        Ok(Run {
            set,
            sys,
            n,
            t: t0,
            z: y0.to_vec(),
            jac: vec![0.0; ri.len()],
            basis: Vec::new(),
            last: None,
            lu: Shifted::new(sys)?,
            settle: set.settle,
            h_bdf: 0.0,
            stats: IntegrationStats {
                t_final: t0,
                threads: 1,
                ..Default::default()
            },
        })
    }

    /// The first span's target: a thousand times the fastest diagonal
    /// rate's time scale.
    fn first_target(&mut self) -> f64 {
        let (cp, ri) = self.sys.jacobian_pattern();
        self.sys.jacobian(self.t, &self.z, &mut self.jac);
        let mut rate: f64 = 0.0;
        for c in 0..self.n {
            for k in cp[c]..cp[c + 1] {
                if ri[k] == c {
                    rate = rate.max(self.jac[k].abs());
                }
            }
        }
        if rate > 0.0 {
            1e3 / rate
        } else {
            f64::INFINITY
        }
    }

    /// The BDF from `t` until its steps have ended in one linear piece
    /// `settle` times (or `t_end`); sets the next span's target from its
    /// last step.
    fn stretch(
        &mut self,
        observer: &mut dyn StepObserver,
        t_end: f64,
        target: &mut f64,
    ) -> Result<Flow, IntegrationError> {
        let mut watch = Settle {
            inner: observer,
            sys: self.sys,
            settle: self.settle,
            piece: Vec::new(),
            probe: Vec::new(),
            same: 0,
            y: vec![0.0; self.n],
            t: self.t,
            h: 0.0,
            user_stop: false,
            clamped: self
                .sys
                .clamps()
                .is_some_and(|c| c.pieces_are_clamp_states()),
        };
        let last = self.last.take();
        let dense = last.as_ref().and_then(|l| l.dense(self.n));
        let eval = |t: f64, out: &mut [f64]| {
            if let Some(d) = &dense {
                d.eval(t, 0..out.len(), out);
            }
        };
        let history = dense.as_ref().map(|d| History {
            eval: &eval,
            reach: self.t - d.t0,
            step: if self.h_bdf > 0.0 {
                self.h_bdf
            } else {
                (self.t - d.t0) / 100.0
            },
        });
        let st = self.set.bdf.integrate_reusing(
            self.sys,
            (self.t, t_end),
            &self.z,
            &mut watch,
            &mut self.lu.newton,
            history.as_ref(),
        );
        if let Some(l) = last {
            self.basis = l.span.v;
        }
        let st = st?;
        add_stats(&mut self.stats, &st);
        if watch.t > self.t {
            self.t = watch.t;
            self.z.copy_from_slice(&watch.y);
        }
        *target = 1e3 * watch.h;
        self.h_bdf = watch.h;
        if watch.user_stop {
            self.stats.stopped = true;
            return Ok(Flow::Stop);
        }
        Ok(Flow::Continue)
    }

    /// One Krylov span from `t` (see the module's documentation), observed
    /// as steps; ends at its accuracy limit, at a clamp switch or at
    /// `t_end`.
    fn span(
        &mut self,
        observer: &mut dyn StepObserver,
        t_end: f64,
        target: &mut f64,
    ) -> Result<SpanEnd, IntegrationError> {
        let s_target = target.min(t_end - self.t);
        let c = self.affine_part();
        let sigma = s_target / SPAN_PER_SHIFT;
        // the Jacobian is the piece's, made anew: factorise every span
        self.lu.factor(self.sys, sigma, &self.jac, self.t)?;
        self.stats.factorizations += 1;
        let mut k = self.krylov(&c, sigma, s_target)?;
        if k.span <= 0.0 {
            self.basis = std::mem::take(&mut k.v);
            *target = s_target / 10.0;
            return Ok(SpanEnd::Switch);
        }
        let (t0, length) = (self.t, k.span);
        let end = self.observe(&k, observer);
        if matches!(end, Ok(SpanEnd::Switch)) && self.t > t0 {
            self.last = Some(Last { span: k, t0 });
        } else {
            self.basis = std::mem::take(&mut k.v);
        }
        let end = end?;
        self.stats.spans += 1;
        *target = if length >= s_target {
            10.0 * s_target
        } else {
            2.0 * length
        };
        Ok(end)
    }

    /// The Jacobian at `z` (into `jac`) and `c = f(z) − J z`.
    fn affine_part(&mut self) -> Vec<f64> {
        let (cp, ri) = self.sys.jacobian_pattern();
        self.sys.jacobian(self.t, &self.z, &mut self.jac);
        let mut c = vec![0.0; self.n];
        self.sys.rhs(self.t, &self.z, &mut c);
        for col in 0..self.n {
            let zc = self.z[col];
            for k in cp[col]..cp[col + 1] {
                c[ri[k]] -= self.jac[k] * zc;
            }
        }
        self.stats.rhs_evaluations += 1;
        self.stats.jacobian_evaluations += 1;
        c
    }

    /// The Arnoldi process on `(I − σ Ã)⁻¹` from `[z; 1]`, judged at the
    /// checkpoints; the span is the longest prefix of the trial times on
    /// which two successive checkpoints agree to the tolerance.
    fn krylov(&mut self, c: &[f64], sigma: f64, s_target: f64) -> Result<Span, IntegrationError> {
        let n1 = self.n + 1;
        let mmax = self.set.max_dim;
        // every column is written before it is read: the storage kept from
        // the last span needs no clearing
        if let Some(last) = self.last.take() {
            self.basis = last.span.v;
        }
        let mut v = std::mem::take(&mut self.basis);
        v.resize(n1 * (mmax + 1), 0.0);
        let mut h = Mat::<f64>::zeros(mmax + 1, mmax);
        v[..self.n].copy_from_slice(&self.z);
        v[self.n] = 1.0;
        let beta = norm(&v[..n1]);
        v[..n1].iter_mut().for_each(|x| *x /= beta);
        let trials = trial_times(s_target);
        let (rtol, atol) = (self.set.bdf.rtol, self.set.bdf.atol);
        let floor = atol * (n1 as f64).sqrt();
        let mut prev: Option<Judged> = None;
        let mut best = Span::empty(beta);
        let mut x = vec![0.0; n1];
        for j in 0..mmax {
            let (done, rest) = v.split_at_mut((j + 1) * n1);
            let vj = &done[j * n1..];
            shifted_input(vj, sigma, c, &mut x);
            self.stats.solves += self.lu.solve(&mut x[..self.n], self.t)?;
            let hnext = orthogonalise(done, &mut x, j + 1, &mut h);
            h[(j + 1, j)] = hnext;
            let m = j + 1;
            let happy = hnext <= 1e-14 * beta.max(1.0);
            if !happy {
                divided(&x, hnext, &mut rest[..n1]);
            }
            if !(CHECKPOINTS.contains(&m) || happy || m == mmax) {
                continue;
            }
            let Some(spec) = Spectral::new(&h, m, sigma) else {
                continue;
            };
            let (judged_ok, judged) = judge(
                &spec,
                prev.as_ref(),
                &trials,
                beta,
                rtol,
                floor,
                self.set.safety,
            );
            let ok = if happy { trials.len() } else { judged_ok };
            let span = if ok == 0 { 0.0 } else { trials[ok - 1] };
            if span >= best.span {
                best = Span {
                    m,
                    span,
                    beta,
                    v: Vec::new(),
                    spec: Some(spec.clone()),
                };
            }
            if ok == trials.len() {
                break;
            }
            prev = Some(judged);
        }
        best.m = best.m.max(1);
        // all of the storage, so that the next span's needs no filling
        // (the columns past the spectrum's dimension are not read)
        best.v = v;
        Ok(best)
    }

    /// Shows the span to the observer as steps, stopping at the first
    /// clamp switch; moves `t` and `z` to the span's end.
    fn observe(
        &mut self,
        k: &Span,
        observer: &mut dyn StepObserver,
    ) -> Result<SpanEnd, IntegrationError> {
        let spec = k
            .spec
            .as_ref()
            .expect("a span with a length has a spectrum");
        let clamps = ClampView::new(self.sys, k, self.n);
        let piece = clamps.as_ref().map(|cv| cv.states(spec, 0.0));
        let mut generic_piece = Vec::new();
        if clamps.is_none() {
            self.sys.linear_piece(&self.z, &mut generic_piece);
        }
        let dense = k.dense(self.n, self.t, spec);
        let mut z_end = vec![0.0; self.n];
        let mut probe = Vec::new();
        let mut s_old = 0.0;
        let mut end = SpanEnd::Limit;
        for s_new in step_ends(k.span) {
            let mut s_end = s_new;
            let mut switched = false;
            if let (Some(cv), Some(p)) = (&clamps, &piece) {
                // the step ends just before the switch: the BDF that
                // follows crosses it itself, from differences on this piece
                if let Some((before, _)) = cv.first_change(spec, p, s_old, s_new) {
                    if before <= s_old {
                        end = SpanEnd::Switch;
                        break;
                    }
                    s_end = before;
                    switched = true;
                }
            }
            dense.eval(self.t + s_end, 0..self.n, &mut z_end);
            if clamps.is_none() {
                self.sys.linear_piece(&z_end, &mut probe);
                if probe != generic_piece {
                    // the piece changed inside this step: keep the last end
                    // inside the old piece and let the BDF go on from there
                    end = SpanEnd::Switch;
                    break;
                }
            }
            self.stats.steps += 1;
            let d = StepDense {
                inner: &dense,
                t_old: self.t + s_old,
                t_new: self.t + s_end,
            };
            let flow = observer.step(self.t + s_old, self.t + s_end, &z_end, &d);
            s_old = s_end;
            if flow == Flow::Stop {
                self.stats.stopped = true;
                self.finish(s_old, &z_end);
                return Ok(SpanEnd::Stop);
            }
            if switched {
                end = SpanEnd::Switch;
                break;
            }
        }
        if s_old > 0.0 {
            self.finish(s_old, &z_end);
        } else {
            end = SpanEnd::Switch;
        }
        Ok(end)
    }

    fn finish(&mut self, s: f64, z_end: &[f64]) {
        self.t += s;
        self.z.copy_from_slice(z_end);
    }
}

/// Sweeps of the iteration on the couplings between blocks before the
/// whole matrix is factorised instead.
const MAX_SWEEPS: usize = 10;

/// `(I − σ J)⁻¹`, exactly: the block-diagonal part factorised by the
/// BDF's block LU and the couplings between blocks iterated on,
/// `x ← B⁻¹ (b + σ N x)`, until what is left is below the last bits;
/// where that is slow, faer's sparse LU of the whole matrix for the rest
/// of the run. (The whole matrix's LU had been the first design: it fills
/// in, and its factorisations took about 6 ms each at 47 nodes, against
/// about 0.1 ms for the blocks.)
struct Shifted {
    /// lent to the BDF's stretches between spans (`None` meanwhile)
    newton: Option<Newton>,
    /// the couplings between blocks: positions in the pattern and columns,
    /// by row
    off: Vec<(usize, usize)>,
    /// the couplings by row, `(row, entries)`, and their entries
    /// `(column, σ J_rc)` in the order of the columns, made by
    /// [`Shifted::factor`]
    coupling_rows: Vec<(usize, Range<usize>)>,
    coupling: Vec<(usize, f64)>,
    sigma: f64,
    b: Vec<f64>,
    r: Vec<f64>,
    /// the block LU's order (position to state) and the couplings in it,
    /// made at the first solve with it ([`Shifted::solve_ordered`])
    order: Option<Ordered>,
    x: Vec<f64>,
}

/// The couplings between blocks in the block LU's order.
struct Ordered {
    order: Vec<usize>,
    /// `(position of the row, entries)`, the entries `(position of the
    /// column, position in `Shifted::coupling`)`, each row's in the order
    /// of its columns as before
    rows: Vec<(usize, Range<usize>)>,
    entries: Vec<(usize, usize)>,
}

impl Shifted {
    fn new(sys: &dyn OdeSystem) -> Result<Self, IntegrationError> {
        let newton = Newton::new(sys, NewtonSolver::Auto)?;
        let (cp, ri) = sys.jacobian_pattern();
        let mut off = Vec::new();
        if let Some(of) = newton.block_of() {
            for col in 0..cp.len() - 1 {
                for (k, &r) in ri.iter().enumerate().take(cp[col + 1]).skip(cp[col]) {
                    if of[r] != of[col] {
                        off.push((k, col));
                    }
                }
            }
        }
        // by row, a row's entries in the order of their columns (stable)
        off.sort_by_key(|&(k, _)| ri[k]);
        let mut coupling_rows: Vec<(usize, Range<usize>)> = Vec::new();
        for (i, &(k, _)) in off.iter().enumerate() {
            match coupling_rows.last_mut() {
                Some((row, range)) if *row == ri[k] => range.end = i + 1,
                _ => coupling_rows.push((ri[k], i..i + 1)),
            }
        }
        // rows of one length after another: the loop over a row's entries
        // then ends at the same count row after row, which the processor
        // predicts (a row's sum is formed as before, so the same bits)
        coupling_rows.sort_by_key(|(_, r)| r.len());
        let coupling = off.iter().map(|&(_, col)| (col, 0.0)).collect();
        let n = sys.dim();
        Ok(Shifted {
            newton: Some(newton),
            off,
            coupling_rows,
            coupling,
            sigma: 0.0,
            b: vec![0.0; n],
            r: vec![0.0; n],
            order: None,
            x: vec![0.0; n],
        })
    }

    fn factor(
        &mut self,
        sys: &dyn OdeSystem,
        sigma: f64,
        jac: &[f64],
        t: f64,
    ) -> Result<(), IntegrationError> {
        let newton = match self.newton.take() {
            Some(nw) => nw,
            None => Newton::new(sys, NewtonSolver::Auto)?,
        };
        let newton = self.newton.insert(newton);
        newton.jac_mut().copy_from_slice(jac);
        newton.factor(sigma, t)?;
        self.sigma = sigma;
        for (e, &(k, _)) in self.coupling.iter_mut().zip(&self.off) {
            e.1 = sigma * jac[k];
        }
        Ok(())
    }

    /// `x ← (I − σ J)⁻¹ x`; returns the solves with the factors it took.
    fn solve(&mut self, x: &mut [f64], t: f64) -> Result<usize, IntegrationError> {
        let newton = self.newton.as_mut().expect("factorised before solving");
        if newton.exact() || self.off.is_empty() {
            newton.solve(x);
            return Ok(1);
        }
        if newton.ordered() {
            return self.solve_ordered(x, t);
        }
        self.b.copy_from_slice(x);
        newton.solve(x);
        let mut last = largest_change(&[], x).1;
        for sweep in 0..MAX_SWEEPS {
            let r = &mut self.r;
            r.copy_from_slice(&self.b);
            // each row's sum in the order of its columns
            for (row, range) in &self.coupling_rows {
                let mut acc = r[*row];
                for &(col, v) in &self.coupling[range.clone()] {
                    acc += v * x[col];
                }
                r[*row] = acc;
            }
            newton.solve(r);
            let (change, size) = largest_change(x, r);
            x.copy_from_slice(r);
            if settled(change, last, size) {
                return Ok(sweep + 2);
            }
            last = change;
        }
        // slow: the whole matrix from now on
        newton.fall_back();
        newton.factor(self.sigma, t)?;
        x.copy_from_slice(&self.b);
        newton.solve(x);
        Ok(MAX_SWEEPS + 2)
    }

    /// [`Shifted::solve`] with the block LU, in its order throughout the
    /// iteration: one gather and one scatter instead of one of each per
    /// block solve, the same sums (each row's couplings in the order of
    /// their columns, the largest changes independent of the order), so
    /// the same bits.
    fn solve_ordered(&mut self, x: &mut [f64], t: f64) -> Result<usize, IntegrationError> {
        let newton = self.newton.as_mut().expect("factorised before solving");
        let ord = self.order.get_or_insert_with(|| {
            Ordered::new(
                newton.block_order().expect("the block LU is in use"),
                &self.coupling_rows,
                &self.coupling,
            )
        });
        let (xp, bp, rp) = (&mut self.x, &mut self.b, &mut self.r);
        for (v, &g) in xp.iter_mut().zip(&ord.order) {
            *v = x[g];
        }
        bp.copy_from_slice(xp);
        newton.solve_ordered(xp);
        let mut last = largest_change(&[], xp).1;
        for sweep in 0..MAX_SWEEPS {
            rp.copy_from_slice(bp);
            for (row, range) in &ord.rows {
                let mut acc = rp[*row];
                for &(col, at) in &ord.entries[range.clone()] {
                    acc += self.coupling[at].1 * xp[col];
                }
                rp[*row] = acc;
            }
            newton.solve_ordered(rp);
            let (change, size) = largest_change(xp, rp);
            std::mem::swap(xp, rp);
            if settled(change, last, size) {
                for (v, &g) in xp.iter().zip(&ord.order) {
                    x[g] = *v;
                }
                return Ok(sweep + 2);
            }
            last = change;
        }
        // slow: the whole matrix from now on
        for (v, &g) in bp.iter().zip(&ord.order) {
            x[g] = *v;
        }
        newton.fall_back();
        newton.factor(self.sigma, t)?;
        newton.solve(x);
        Ok(MAX_SWEEPS + 2)
    }
}

impl Ordered {
    fn new(order: Vec<usize>, rows: &[(usize, Range<usize>)], coupling: &[(usize, f64)]) -> Self {
        let mut pos = vec![0; order.len()];
        for (p, &g) in order.iter().enumerate() {
            pos[g] = p;
        }
        let mut out_rows = Vec::with_capacity(rows.len());
        let mut entries = Vec::with_capacity(coupling.len());
        for (row, range) in rows {
            let start = entries.len();
            entries.extend(range.clone().map(|at| (pos[coupling[at].0], at)));
            out_rows.push((pos[*row], start..entries.len()));
        }
        Ordered {
            order,
            rows: out_rows,
            entries,
        }
    }
}

/// Whether the iteration on the couplings has reached the last bits: it
/// contracts at about `rate = change / last`, so what is left after this
/// sweep is about `rate / (1 − rate)` of its change.
fn settled(change: f64, last: f64, size: f64) -> bool {
    let rate = if last > 0.0 { change / last } else { 0.0 };
    change == 0.0 || (rate < 0.5 && rate / (1.0 - rate) * change <= 1e-15 * size)
}

/// `(max_i |new_i − old_i|, max_i |new_i|)`, `old` taken as zero where it
/// is empty; NaN entries are passed over, as `f64::max` does. By eight
/// lanes: a maximum is exact, so the order changes no bit, and a single
/// chain of them ran at the latency of its comparisons.
fn largest_change(old: &[f64], new: &[f64]) -> (f64, f64) {
    let (mut ch, mut sz) = ([0.0f64; 8], [0.0f64; 8]);
    let (cn, co) = (new.chunks(8), old.chunks(8));
    if old.is_empty() {
        for b in cn {
            for (s, &v) in sz.iter_mut().zip(b) {
                *s = s.max(v.abs());
            }
        }
    } else {
        for (b, a) in cn.zip(co) {
            for (((c, s), &v), &u) in ch.iter_mut().zip(sz.iter_mut()).zip(b).zip(a) {
                *c = c.max((v - u).abs());
                *s = s.max(v.abs());
            }
        }
    }
    let fold = |a: [f64; 8]| a.iter().fold(0.0f64, |m, &v| m.max(v));
    (fold(ch), fold(sz))
}

/// An accepted span: `z(t + s) ≈ β V y(s)` for `s` in `[0, span]`.
struct Span {
    m: usize,
    span: f64,
    beta: f64,
    /// the Krylov basis, `n + 1` per column, column-major
    v: Vec<f64>,
    spec: Option<Spectral>,
}

impl Span {
    /// Its dense output from `t0`, with its spectrum `spec`.
    fn dense<'a>(&'a self, n: usize, t0: f64, spec: &'a Spectral) -> KrylovDense<'a> {
        KrylovDense {
            n,
            m: spec.m,
            beta: self.beta,
            t0,
            v: &self.v,
            spec,
            gram: OnceLock::new(),
            inv_mu: OnceLock::new(),
        }
    }

    fn empty(beta: f64) -> Self {
        Span {
            m: 0,
            span: 0.0,
            beta,
            v: Vec::new(),
            spec: None,
        }
    }
}

/// A span that a switch ended, with its start.
struct Last {
    span: Span,
    t0: f64,
}

impl Last {
    /// Its dense output (`None` without a spectrum).
    fn dense(&self, n: usize) -> Option<KrylovDense<'_>> {
        let spec = self.span.spec.as_ref()?;
        Some(self.span.dense(n, self.t0, spec))
    }
}

/// `exp(s H̃_m) e_1 = Σ_j p_j e^{λ_j s}`.
#[derive(Clone)]
struct Spectral {
    m: usize,
    lambda: Vec<c64>,
    /// `p_j` in column `j`, row-major `m × m` (`p[i * m + j]`)
    p: Vec<c64>,
    /// The modes [`Spectral::y`] sums: every real one, and the first of
    /// each conjugate pair (whose partner adds the conjugate term).
    kept: Vec<usize>,
    /// `w_j Re p_j` and `w_j Im p_j` of the kept modes (`w_j` 2 for a
    /// pair, else 1), column-major `m × kept.len()`.
    p_re: Vec<f64>,
    p_im: Vec<f64>,
}

impl Spectral {
    /// `H̃_m = (I − H_m⁻¹) / σ` and its eigendecomposition; `None` when
    /// the decomposition fails or its terms do not add up to `e_1`.
    fn new(h: &Mat<f64>, m: usize, sigma: f64) -> Option<Self> {
        // H̃_m has the eigenvectors of H_m and the eigenvalues (1 − 1/θ) / σ
        let hm = Mat::from_fn(m, m, |i, j| h[(i, j)]);
        let (u, theta, paired) = eigen_seq(&hm)?;
        if theta.iter().any(|t| t.norm() == 0.0) {
            return None;
        }
        let lambda: Vec<c64> = theta
            .iter()
            .map(|t| (c64::new(1.0, 0.0) - 1.0 / t) / sigma)
            .collect();
        let coef = first_unit_coordinates(&u)?;
        let mut p = vec![c64::new(0.0, 0.0); m * m];
        for i in 0..m {
            for j in 0..m {
                p[i * m + j] = u[(i, j)] * coef[j];
            }
        }
        if lambda
            .iter()
            .any(|l| !(l.re.is_finite() && l.im.is_finite()))
        {
            return None;
        }
        // a pair's terms are conjugate: `U`'s columns are, so `U c = e_1`
        // (real) gives conjugate coefficients
        let mut kept = Vec::with_capacity(m);
        let (mut p_re, mut p_im) = (Vec::with_capacity(m * m), Vec::with_capacity(m * m));
        let mut j = 0;
        while j < m {
            let w = if paired[j] { 2.0 } else { 1.0 };
            kept.push(j);
            p_re.extend((0..m).map(|i| w * p[i * m + j].re));
            p_im.extend((0..m).map(|i| w * p[i * m + j].im));
            j += if paired[j] { 2 } else { 1 };
        }
        let spec = Spectral {
            m,
            lambda,
            p,
            kept,
            p_re,
            p_im,
        };
        let mut y0 = vec![0.0; m];
        spec.y(0.0, &mut y0);
        let off = y0
            .iter()
            .enumerate()
            .map(|(i, &v)| (v - if i == 0 { 1.0 } else { 0.0 }).abs())
            .fold(0.0, f64::max);
        (off <= 1e-10).then_some(spec)
    }

    /// `y(s) = Re Σ_j p_j e^{λ_j s}` into `out` (`m` entries), a
    /// conjugate pair as twice the real part of its first term.
    fn y(&self, s: f64, out: &mut [f64]) {
        let m = self.m;
        let (mut er, mut ei) = ([0.0; MAX_DIM], [0.0; MAX_DIM]);
        for (c, &j) in self.kept.iter().enumerate() {
            let l = self.lambda[j];
            if l.im == 0.0 {
                er[c] = (l.re * s).exp();
            } else {
                let e = (l * s).exp();
                (er[c], ei[c]) = (e.re, e.im);
            }
        }
        let k = self.kept.len();
        crate::wide::pick!(
            modal_sum_avx2(&self.p_re, &self.p_im, &er[..k], &ei[..k], &mut out[..m]),
            modal_sum_base(&self.p_re, &self.p_im, &er[..k], &ei[..k], &mut out[..m])
        );
    }
}

crate::wide::twice! {
    /// `out_i = Σ_c (re[i, c] er_c − im[i, c] ei_c)` (`re` and `im`
    /// column-major, `out.len()` rows), compiled twice ([`crate::wide`]).
    fn modal_sum_base / modal_sum_avx2(re: &[f64], im: &[f64], er: &[f64], ei: &[f64], out: &mut [f64]) {
        let m = out.len();
        out.iter_mut().for_each(|o| *o = 0.0);
        for (c, (&a, &b)) in er.iter().zip(ei).enumerate() {
            let (cr, ci) = (&re[c * m..(c + 1) * m], &im[c * m..(c + 1) * m]);
            for ((o, &x), &z) in out.iter_mut().zip(cr).zip(ci) {
                *o += x * a - z * b;
            }
        }
    }
}

/// `c` with `U c = e_1`, by Gaussian elimination with partial pivoting
/// (small: on the calling thread); `None` if `U` is singular.
fn first_unit_coordinates(u: &Mat<c64>) -> Option<Vec<c64>> {
    let m = u.nrows();
    let mut a: Vec<c64> = (0..m * m).map(|k| u[(k / m, k % m)]).collect();
    let mut b = vec![c64::new(0.0, 0.0); m];
    b[0] = c64::new(1.0, 0.0);
    for col in 0..m {
        let piv =
            (col..m).max_by(|&x, &y| a[x * m + col].norm().total_cmp(&a[y * m + col].norm()))?;
        if a[piv * m + col].norm() == 0.0 {
            return None;
        }
        if piv != col {
            for k in 0..m {
                a.swap(piv * m + k, col * m + k);
            }
            b.swap(piv, col);
        }
        let d = a[col * m + col];
        for r in col + 1..m {
            let f = a[r * m + col] / d;
            for k in col..m {
                let v = a[col * m + k];
                a[r * m + k] -= f * v;
            }
            let bc = b[col];
            b[r] -= f * bc;
        }
    }
    for col in (0..m).rev() {
        let mut acc = b[col];
        for k in col + 1..m {
            acc -= a[col * m + k] * b[k];
        }
        b[col] = acc / a[col * m + col];
    }
    Some(b)
}

/// The eigendecomposition of a small real matrix on the calling thread
/// (faer's `eigen` follows the global parallelism, and the rayon pool's
/// wake-ups cost more than these matrices): eigenvectors as columns, and
/// whether column `j` is the first of a conjugate pair (`j + 1` the
/// second).
fn eigen_seq(a: &Mat<f64>) -> Option<(Mat<c64>, Vec<c64>, Vec<bool>)> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::evd;
    let n = a.nrows();
    let mut ur = Mat::<f64>::zeros(n, n);
    let mut re = faer::diag::Diag::<f64>::zeros(n);
    let mut im = faer::diag::Diag::<f64>::zeros(n);
    let par = faer::Par::Seq;
    let scratch = evd::evd_scratch::<f64>(
        n,
        evd::ComputeEigenvectors::No,
        evd::ComputeEigenvectors::Yes,
        par,
        Default::default(),
    );
    evd::evd_real(
        a.as_ref(),
        re.as_mut(),
        im.as_mut(),
        None,
        Some(ur.as_mut()),
        par,
        MemStack::new(&mut MemBuffer::new(scratch)),
        Default::default(),
    )
    .ok()?;
    let mut u = Mat::<c64>::zeros(n, n);
    let mut lambda = vec![c64::new(0.0, 0.0); n];
    let mut paired = vec![false; n];
    let mut j = 0;
    while j < n {
        if im[j] == 0.0 || j + 1 == n {
            lambda[j] = c64::new(re[j], im[j]);
            for i in 0..n {
                u[(i, j)] = c64::new(ur[(i, j)], 0.0);
            }
            j += 1;
        } else {
            lambda[j] = c64::new(re[j], im[j]);
            lambda[j + 1] = c64::new(re[j], -im[j]);
            paired[j] = true;
            for i in 0..n {
                u[(i, j)] = c64::new(ur[(i, j)], ur[(i, j + 1)]);
                u[(i, j + 1)] = c64::new(ur[(i, j)], -ur[(i, j + 1)]);
            }
            j += 2;
        }
    }
    Some((u, lambda, paired))
}

/// A checkpoint's `y(s)` at the trial times (row by row, `m` each) and
/// its distance `β ‖y(s) − y_prev(s)‖` from the checkpoint before
/// (infinite where there was none).
struct Judged {
    m: usize,
    ys: Vec<f64>,
    d: Vec<f64>,
}

/// The largest contraction between checkpoints that
/// [`judge`] extrapolates from.
const MAX_RATE: f64 = 0.5;

/// Judges the checkpoint `new` against the one before: the number of
/// trial times, from the start, at which its error is within
/// `safety (rtol β ‖y_new(s)‖ + floor)`, and its [`Judged`] for the next.
///
/// The distance `d = β ‖y_new(s) − y_old(s)‖` is about the error of the
/// older one, so `d` within the tolerance accepts `new` (which is more
/// accurate still). Where the distances shrink geometrically, by `ρ =
/// d / d_old < 1/2` from one checkpoint to the next, the error of `new`
/// itself is about `ρ / (1 − ρ) d` (what is left of a geometric series
/// after its term `d`), and that within the tolerance accepts it too, a
/// checkpoint earlier than `d` would.
fn judge(
    new: &Spectral,
    old: Option<&Judged>,
    trials: &[f64],
    beta: f64,
    rtol: f64,
    floor: f64,
    safety: f64,
) -> (usize, Judged) {
    let m = new.m;
    let mut ys = vec![0.0; trials.len() * m];
    let mut d = vec![f64::INFINITY; trials.len()];
    let mut ok = if old.is_some() { None } else { Some(0) };
    for (k, (&s, a)) in trials.iter().zip(ys.chunks_exact_mut(m)).enumerate() {
        new.y(s, a);
        let Some(old) = old else { continue };
        let b = &old.ys[k * old.m..(k + 1) * old.m];
        let mut d2 = 0.0;
        for (i, &ai) in a.iter().enumerate() {
            let bi = b.get(i).copied().unwrap_or(0.0);
            d2 += (ai - bi) * (ai - bi);
        }
        d[k] = beta * d2.sqrt();
        if ok.is_some() {
            continue;
        }
        let bound = safety * (rtol * beta * norm(a) + floor);
        let rate = d[k] / old.d[k];
        // (no rate where the checkpoint before had none to measure)
        let geometric = old.d[k].is_finite() && rate < MAX_RATE;
        let within = d[k] <= bound || (geometric && rate / (1.0 - rate) * d[k] <= bound);
        if !within {
            ok = Some(k);
        }
    }
    (ok.unwrap_or(trials.len()), Judged { m, ys, d })
}

/// Trial times: `TRIALS_PER_DECADE` per decade over the `TRIAL_DECADES`
/// decades below `s_target`, and `s_target`.
fn trial_times(s_target: f64) -> Vec<f64> {
    let count = TRIALS_PER_DECADE * TRIAL_DECADES;
    (0..=count)
        .rev()
        .map(|k| s_target * 10f64.powf(-(k as f64) / TRIALS_PER_DECADE as f64))
        .collect()
}

/// The ends of the steps shown to the observer: `STEPS_PER_DECADE` per
/// decade of `s` over the six decades below `span`, and `span`.
fn step_ends(span: f64) -> Vec<f64> {
    let count = STEPS_PER_DECADE * 6;
    (0..=count)
        .rev()
        .map(|k| span * 10f64.powf(-(k as f64) / STEPS_PER_DECADE as f64))
        .collect()
}

/// Orthogonalises `x` against the first `cols` columns of `v` (classical
/// Gram–Schmidt, repeated once where the first pass cancelled more than
/// 1 − 1/√2 of the norm: "twice is enough", and once is where nothing
/// cancelled), adds the coefficients to column `cols − 1` of `h`, and
/// returns the norm of what is left.
fn orthogonalise(v: &[f64], x: &mut [f64], cols: usize, h: &mut Mat<f64>) -> f64 {
    crate::wide::pick!(
        orthogonalise_avx2(v, x, cols, h),
        orthogonalise_base(v, x, cols, h)
    )
}

crate::wide::twice! {
    /// The body of [`orthogonalise`], compiled twice ([`crate::wide`]).
    fn orthogonalise_base / orthogonalise_avx2(v: &[f64], x: &mut [f64], cols: usize, h: &mut Mat<f64>) -> f64 {
    let n1 = x.len();
    let mut coef = vec![0.0; cols];
    let mut before = norm_of(x);
    for _ in 0..2 {
        dots(&v[..cols * n1], x, &mut coef);
        for (q, &cq) in coef.iter().enumerate() {
            for (xi, vi) in x.iter_mut().zip(&v[q * n1..(q + 1) * n1]) {
                *xi -= cq * vi;
            }
            h[(q, cols - 1)] += cq;
        }
        let after = norm_of(x);
        if after >= std::f64::consts::FRAC_1_SQRT_2 * before {
            return after;
        }
        before = after;
    }
    before
}
}

/// The Arnoldi input `[v + σ v_n c; v_n]` of `(I − σ Ã)⁻¹` for the basis
/// vector `v` (`Ã`'s last column is `c`), into `x` (length `n + 1`).
fn shifted_input(v: &[f64], sigma: f64, c: &[f64], x: &mut [f64]) {
    crate::wide::pick!(
        shifted_input_avx2(v, sigma, c, x),
        shifted_input_base(v, sigma, c, x)
    )
}

crate::wide::twice! {
    /// The body of [`shifted_input`], compiled twice ([`crate::wide`]).
    fn shifted_input_base / shifted_input_avx2(v: &[f64], sigma: f64, c: &[f64], x: &mut [f64]) {
        let n = c.len();
        let a = sigma * v[n];
        for ((xi, &vi), &ci) in x[..n].iter_mut().zip(&v[..n]).zip(c) {
            *xi = vi + a * ci;
        }
        x[n] = v[n];
    }
}

/// `out = x / h`, element by element (a division each, so the same bits
/// as ever; AVX2 divides four at a time).
fn divided(x: &[f64], h: f64, out: &mut [f64]) {
    crate::wide::pick!(divided_avx2(x, h, out), divided_base(x, h, out))
}

crate::wide::twice! {
    /// The body of [`divided`], compiled twice ([`crate::wide`]).
    fn divided_base / divided_avx2(x: &[f64], h: f64, out: &mut [f64]) {
        for (o, xi) in out.iter_mut().zip(x) {
            *o = xi / h;
        }
    }
}

/// `‖x‖` by [`dots`].
fn norm_of(x: &[f64]) -> f64 {
    let mut s = [0.0];
    dots(x, x, &mut s);
    s[0].sqrt()
}

/// `out[q] = v_q · x` for the first `out.len()` columns of `v` (column
/// `q` at `v[q n..(q + 1) n]`, `n = x.len()`), each as [`dot`] forms it:
/// with AVX2 where [`crate::wide::active`] says so, the same bits either
/// way. (The compiler vectorises [`dot`]'s eight lanes as four pairs even
/// with AVX2 enabled; the orthogonalisation's dot products were a third
/// of the Krylov iterations' instructions.)
fn dots(v: &[f64], x: &[f64], out: &mut [f64]) {
    let n = x.len();
    assert!(v.len() >= out.len() * n, "dots: v holds too few columns");
    #[cfg(target_arch = "x86_64")]
    if crate::wide::active() {
        // SAFETY: the processor has AVX2 (`active` checked it), and `v`
        // holds `out.len()` columns of `n` (asserted).
        unsafe { dots_avx2(v, x, out) };
        return;
    }
    for (q, o) in out.iter_mut().enumerate() {
        *o = dot(&v[q * n..(q + 1) * n], x);
    }
}

/// [`dots`] with AVX2: [`dot`]'s two groups of four accumulators are the
/// two registers, added lane by lane, then as [`dot`] adds them.
///
/// # Safety
/// The processor must have AVX2, and `v` must hold `out.len()` columns of
/// `x.len()` entries.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dots_avx2(v: &[f64], x: &[f64], out: &mut [f64]) {
    use std::arch::x86_64::{
        _mm256_add_pd, _mm256_loadu_pd, _mm256_mul_pd, _mm256_setzero_pd, _mm256_storeu_pd,
    };
    let n = x.len();
    let body = n / 8 * 8;
    for (q, o) in out.iter_mut().enumerate() {
        let col = &v[q * n..(q + 1) * n];
        let (mut lo, mut hi) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut i = 0;
        while i < body {
            // SAFETY: `i + 8 <= body <= n`, the length of `col` and `x`.
            unsafe {
                let (a0, b0) = (
                    _mm256_loadu_pd(col.as_ptr().add(i)),
                    _mm256_loadu_pd(x.as_ptr().add(i)),
                );
                let (a1, b1) = (
                    _mm256_loadu_pd(col.as_ptr().add(i + 4)),
                    _mm256_loadu_pd(x.as_ptr().add(i + 4)),
                );
                lo = _mm256_add_pd(lo, _mm256_mul_pd(a0, b0));
                hi = _mm256_add_pd(hi, _mm256_mul_pd(a1, b1));
            }
            i += 8;
        }
        let mut s = [0.0; 4];
        // SAFETY: `s` holds four `f64`.
        unsafe { _mm256_storeu_pd(s.as_mut_ptr(), _mm256_add_pd(lo, hi)) };
        let mut tail = 0.0;
        for (&p, &r) in col[body..].iter().zip(&x[body..]) {
            tail += p * r;
        }
        *o = ((s[0] + s[2]) + (s[1] + s[3])) + tail;
    }
}

/// `a · b` by two groups of four accumulators, entry `8 q + k` into
/// accumulator `k` of group `k / 4`, the groups added lane by lane, then
/// lanes 0 + 2 and 1 + 3, then the tail (a chain of dependent additions
/// runs at the adder's latency; these are the Krylov space's inner loops).
/// The groups are the two AVX2 registers of [`dots_avx2`], which has the
/// same bits.
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let (mut lo, mut hi) = ([0.0; 4], [0.0; 4]);
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            lo[k] += x[k] * y[k];
            hi[k] += x[k + 4] * y[k + 4];
        }
    }
    let mut tail = 0.0;
    for (&p, &q) in ra.iter().zip(rb) {
        tail += p * q;
    }
    let s: [f64; 4] = std::array::from_fn(|k| lo[k] + hi[k]);
    ((s[0] + s[2]) + (s[1] + s[3])) + tail
}

#[inline(always)]
fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// The clamps followed in the small space: `w(s) = β (S V) y(s)`.
struct ClampView {
    level: f64,
    /// `β ‖(S V)_r‖`: `|w_r(s)|` is at most this times `‖y(s)‖`
    bound: Vec<f64>,
    /// `S V`, row-major `count × m`
    sv: Vec<f64>,
    count: usize,
    m: usize,
    beta: f64,
}

impl ClampView {
    /// `None` for a system whose pieces are not its clamps' states.
    fn new(sys: &dyn OdeSystem, k: &Span, n: usize) -> Option<Self> {
        let cl = sys.clamps().filter(|c| c.pieces_are_clamp_states())?;
        let m = k.spec.as_ref()?.m;
        let count = cl.count();
        let mut sv = vec![0.0; count * m];
        let mut w = vec![0.0; count];
        for q in 0..m {
            cl.values(&k.v[q * (n + 1)..q * (n + 1) + n], &mut w);
            for (r, &wr) in w.iter().enumerate() {
                sv[r * m + q] = wr;
            }
        }
        let bound = (0..count)
            .map(|r| k.beta * norm(&sv[r * m..(r + 1) * m]))
            .collect();
        Some(ClampView {
            level: cl.level(),
            bound,
            sv,
            count,
            m,
            beta: k.beta,
        })
    }

    /// The clamps' states at `s`.
    fn states(&self, spec: &Spectral, s: f64) -> Vec<i8> {
        let mut y = [0.0; MAX_DIM];
        spec.y(s, &mut y[..self.m]);
        (0..self.count)
            .map(|r| clamp_state(self.arg(r, &y[..self.m]), self.level))
            .collect()
    }

    /// `w_r = β (S V)_r y`.
    fn arg(&self, r: usize, y: &[f64]) -> f64 {
        self.beta * dot(&self.sv[r * self.m..(r + 1) * self.m], y)
    }

    /// The index of the first of `points` (at most [`CLAMP_CHECKS`], in
    /// increasing order) at which a clamp's state differs from `piece`.
    /// An unclamped argument whose bound `β ‖(S V)_r‖ ‖y(s)‖` stays below
    /// the level at a point needs no product there; the products of one
    /// clamp at all the points are formed at once.
    fn first_differing(&self, spec: &Spectral, piece: &[i8], points: &[f64]) -> Option<usize> {
        let m = self.m;
        let mut ys = [0.0; MAX_DIM * CLAMP_CHECKS];
        let mut size = [0.0; CLAMP_CHECKS];
        let mut y = [0.0; MAX_DIM];
        for (k, &s) in points.iter().enumerate() {
            spec.y(s, &mut y[..m]);
            size[k] = norm(&y[..m]);
            for (q, &yq) in y[..m].iter().enumerate() {
                ys[q * CLAMP_CHECKS + k] = yq;
            }
        }
        let mut first = points.len();
        let largest = size.iter().fold(0.0, |a: f64, &b| a.max(b));
        let mut w = [0.0; CLAMP_CHECKS];
        for (r, &pr) in piece.iter().enumerate().take(self.count) {
            if pr == 0 && self.bound[r] * largest < self.level {
                // below the level at every point
                continue;
            }
            let needed = |k: usize| !(pr == 0 && self.bound[r] * size[k] < self.level);
            if !(0..first).any(needed) {
                continue;
            }
            let row = &self.sv[r * m..(r + 1) * m];
            crate::wide::pick!(
                clamp_products_avx2(row, &ys, &mut w),
                clamp_products_base(row, &ys, &mut w)
            );
            if let Some(k) =
                (0..first).find(|&k| needed(k) && clamp_state(self.beta * w[k], self.level) != pr)
            {
                first = k;
            }
        }
        (first < points.len()).then_some(first)
    }

    /// The first `s` in `(a, b]` at which a clamp's state differs from
    /// `piece` (checked at [`CLAMP_CHECKS`] points, then narrowed by as
    /// many points inside the bracket at a time to the resolution of
    /// `s`): the last point before the switch and the first past it.
    fn first_change(&self, spec: &Spectral, piece: &[i8], a: f64, b: f64) -> Option<(f64, f64)> {
        let split = |lo: f64, hi: f64, parts: usize| -> Vec<f64> {
            (1..=CLAMP_CHECKS)
                .map(|i| lo + (hi - lo) * i as f64 / parts as f64)
                .filter(|&p| p > lo && p <= hi)
                .collect()
        };
        let grid = split(a, b, CLAMP_CHECKS);
        let k = self.first_differing(spec, piece, &grid)?;
        let (mut lo, mut hi) = (if k == 0 { a } else { grid[k - 1] }, grid[k]);
        for _ in 0..200 {
            let inside: Vec<f64> = split(lo, hi, CLAMP_CHECKS + 1)
                .into_iter()
                .filter(|&p| p < hi)
                .collect();
            let Some(&last) = inside.last() else {
                break;
            };
            match self.first_differing(spec, piece, &inside) {
                Some(j) => {
                    hi = inside[j];
                    if j > 0 {
                        lo = inside[j - 1];
                    }
                }
                None => lo = last,
            }
        }
        Some((lo, hi))
    }
}

crate::wide::twice! {
    /// `w_k = Σ_q row_q ys[q, k]` for the [`CLAMP_CHECKS`] columns of
    /// `ys` (row-major, `row.len()` rows), compiled twice
    /// ([`crate::wide`]).
    fn clamp_products_base / clamp_products_avx2(row: &[f64], ys: &[f64], w: &mut [f64; CLAMP_CHECKS]) {
        *w = [0.0; CLAMP_CHECKS];
        for (&a, yq) in row.iter().zip(ys.chunks_exact(CLAMP_CHECKS)) {
            for (wk, &y) in w.iter_mut().zip(yq) {
                *wk += a * y;
            }
        }
    }
}

/// The span's dense output: `z(t0 + s) = β V y(s)`.
struct KrylovDense<'a> {
    n: usize,
    m: usize,
    beta: f64,
    t0: f64,
    v: &'a [f64],
    spec: &'a Spectral,
    /// `(range, Q)`: `Q_jk = p_j^T V_r^T V_r p_k`, complex, row-major
    gram: OnceLock<(Range<usize>, Vec<c64>)>,
    /// [`KrylovDense::pair_inverses`]
    inv_mu: OnceLock<Vec<c64>>,
}

impl KrylovDense<'_> {
    fn eval(&self, t: f64, range: Range<usize>, out: &mut [f64]) {
        let mut y = [0.0; MAX_DIM];
        self.spec.y(t - self.t0, &mut y[..self.m]);
        let y = &y[..self.m];
        crate::wide::pick!(
            combine_avx2(self.v, self.n + 1, self.beta, y, range.clone(), out),
            combine_base(self.v, self.n + 1, self.beta, y, range, out)
        )
    }

    /// [`Self::eval`] at every time of `ts` (`out`: one block of
    /// `range.len()` per time), by blocks of [`EVAL_ROWS`] rows: a block of
    /// the basis is read from memory once and stays in the cache for the
    /// other times. Every entry is [`combine_base`]'s sum, so the bits are
    /// `eval`'s.
    fn eval_many(&self, ts: &[f64], range: Range<usize>, out: &mut [f64]) {
        let (m, len) = (self.m, range.len());
        let mut ys = vec![0.0; m * ts.len()];
        for (&t, y) in ts.iter().zip(ys.chunks_exact_mut(m.max(1))) {
            self.spec.y(t - self.t0, y);
        }
        for lo in (0..len).step_by(EVAL_ROWS) {
            let hi = (lo + EVAL_ROWS).min(len);
            let rows = range.start + lo..range.start + hi;
            for (y, o) in ys
                .chunks_exact(m.max(1))
                .zip(out.chunks_exact_mut(len.max(1)))
            {
                let o = &mut o[lo..hi];
                crate::wide::pick!(
                    combine_avx2(self.v, self.n + 1, self.beta, y, rows.clone(), o),
                    combine_base(self.v, self.n + 1, self.beta, y, rows.clone(), o)
                )
            }
        }
    }

    /// `Q = P^T (V_r^T V_r) P` for the rows `range`.
    fn gram(&self, range: &Range<usize>) -> Vec<c64> {
        let (m, n1) = (self.m, self.n + 1);
        let mut g = vec![0.0; m * m];
        for a in 0..m {
            for b in a..m {
                let s = dot(
                    &self.v[a * n1 + range.start..a * n1 + range.end],
                    &self.v[b * n1 + range.start..b * n1 + range.end],
                );
                g[a * m + b] = s;
                g[b * m + a] = s;
            }
        }
        // G P, then P^T (G P)
        let p = &self.spec.p;
        let mut gp = vec![c64::new(0.0, 0.0); m * m];
        for a in 0..m {
            for q in 0..m {
                let gaq = g[a * m + q];
                for k in 0..m {
                    gp[a * m + k] += p[q * m + k] * gaq;
                }
            }
        }
        let mut out = vec![c64::new(0.0, 0.0); m * m];
        for a in 0..m {
            for j in 0..m {
                let paj = p[a * m + j];
                for k in 0..m {
                    out[j * m + k] += paj * gp[a * m + k];
                }
            }
        }
        out
    }

    /// `∫ Σ_{i ∈ range} z_i(t)^2 dt` over `[t_old, t_new]`:
    /// `β² Σ_jk Q_jk ∫ e^{(λ_j + λ_k) s} ds`, each pair once (`Q` and the
    /// exponents are symmetric in `j` and `k`).
    fn integral(&self, t_old: f64, t_new: f64, range: Range<usize>) -> f64 {
        let (r, q) = self.gram.get_or_init(|| (range.clone(), self.gram(&range)));
        let other;
        let q: &[c64] = if *r == range {
            q
        } else {
            other = self.gram(&range);
            &other
        };
        let inv_mu = self.inv_mu.get_or_init(|| self.pair_inverses());
        let (a, h) = (t_old - self.t0, t_new - t_old);
        let lam = &self.spec.lambda;
        let ea: Vec<c64> = lam.iter().map(|l| (l * a).exp()).collect();
        let eh: Vec<c64> = lam.iter().map(|l| (l * h).exp()).collect();
        let m = self.m;
        let mut acc = c64::new(0.0, 0.0);
        for j in 0..m {
            let mut row = c64::new(0.0, 0.0);
            for k in j..m {
                let mu = lam[j] + lam[k];
                let x = mu * h;
                // ∫_a^{a+h} e^{μ s} ds = e^{μ a} h φ1(μ h)
                let int = if x.norm() < 1e-3 {
                    h * (c64::new(1.0, 0.0) + x * (0.5 + x * (1.0 / 6.0 + x / 24.0)))
                } else {
                    (eh[j] * eh[k] - 1.0) * inv_mu[j * m + k]
                };
                let w = q[j * m + k] * ea[k] * int;
                row += if k == j { w } else { w * 2.0 };
            }
            acc += row * ea[j];
        }
        self.beta * self.beta * acc.re
    }

    /// `1 / (λ_j + λ_k)` for `k ≥ j` (row-major `m × m`; zero where the
    /// sum is, where [`KrylovDense::integral`] takes the series).
    fn pair_inverses(&self) -> Vec<c64> {
        let (m, lam) = (self.m, &self.spec.lambda);
        let mut out = vec![c64::new(0.0, 0.0); m * m];
        for j in 0..m {
            for k in j..m {
                let mu = lam[j] + lam[k];
                if mu.norm() > 0.0 {
                    out[j * m + k] = mu.inv();
                }
            }
        }
        out
    }
}

crate::wide::twice! {
    /// `out = β Σ_q y_q V[range, q]` (`V` column-major, `n1` rows), the
    /// terms added in the order of `q`, four columns to a pass over `out`,
    /// compiled twice ([`crate::wide`]).
    fn combine_base / combine_avx2(v: &[f64], n1: usize, beta: f64, y: &[f64], range: Range<usize>, out: &mut [f64]) {
        let out = &mut out[..range.len()];
        let col = |q: usize| &v[q * n1 + range.start..q * n1 + range.end];
        let mut q = 0;
        if y.len() >= 4 {
            // the first four columns written, not added to zeros (the
            // same sums, but for the sign of a zero)
            let f = [beta * y[0], beta * y[1], beta * y[2], beta * y[3]];
            let (c0, c1, c2, c3) = (col(0), col(1), col(2), col(3));
            for (i, o) in out.iter_mut().enumerate() {
                *o = ((f[0] * c0[i] + f[1] * c1[i]) + f[2] * c2[i]) + f[3] * c3[i];
            }
            q = 4;
        } else {
            out.iter_mut().for_each(|o| *o = 0.0);
        }
        while q + 4 <= y.len() {
            let f = [beta * y[q], beta * y[q + 1], beta * y[q + 2], beta * y[q + 3]];
            let (c0, c1, c2, c3) = (col(q), col(q + 1), col(q + 2), col(q + 3));
            for (i, o) in out.iter_mut().enumerate() {
                *o = (((*o + f[0] * c0[i]) + f[1] * c1[i]) + f[2] * c2[i]) + f[3] * c3[i];
            }
            q += 4;
        }
        for (q, &yq) in y.iter().enumerate().skip(q) {
            let f = beta * yq;
            for (o, &vi) in out.iter_mut().zip(col(q)) {
                *o += f * vi;
            }
        }
    }
}

/// One observed step of a span.
struct StepDense<'a, 'b> {
    inner: &'a KrylovDense<'b>,
    t_old: f64,
    t_new: f64,
}

impl DenseOutput for StepDense<'_, '_> {
    fn eval(&self, t: f64, range: Range<usize>, out: &mut [f64]) {
        self.inner.eval(t, range, out);
    }
    fn eval_many(&self, ts: &[f64], range: Range<usize>, out: &mut [f64]) {
        self.inner.eval_many(ts, range, out);
    }
    fn integral_of_squares(&self, range: Range<usize>) -> Option<f64> {
        Some(self.inner.integral(self.t_old, self.t_new, range))
    }
}

/// Forwards the BDF's steps and stops it once they have ended in one
/// linear piece `settle` times.
struct Settle<'a> {
    inner: &'a mut dyn StepObserver,
    sys: &'a dyn OdeSystem,
    settle: usize,
    piece: Vec<i8>,
    probe: Vec<i8>,
    same: usize,
    y: Vec<f64>,
    t: f64,
    h: f64,
    user_stop: bool,
    /// the pieces are the clamps' states (0: not at the level)
    clamped: bool,
}

impl StepObserver for Settle<'_> {
    fn step(&mut self, t_old: f64, t_new: f64, y: &[f64], dense: &dyn DenseOutput) -> Flow {
        if self.inner.step(t_old, t_new, y, dense) == Flow::Stop {
            self.user_stop = true;
            return Flow::Stop;
        }
        self.y.copy_from_slice(y);
        self.t = t_new;
        self.h = t_new - t_old;
        self.sys.linear_piece(y, &mut self.probe);
        if self.clamped && self.probe.iter().any(|&c| c != 0) {
            // a piece with a clamp at its level: a saturation window, whose
            // pieces are short
            self.same = 0;
        } else if self.probe == self.piece {
            self.same += 1;
        } else {
            std::mem::swap(&mut self.piece, &mut self.probe);
            self.same = 1;
        }
        if self.same >= self.settle {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }
}

fn add_stats(to: &mut IntegrationStats, st: &IntegrationStats) {
    to.steps += st.steps;
    to.rejected += st.rejected;
    to.rhs_evaluations += st.rhs_evaluations;
    to.jacobian_evaluations += st.jacobian_evaluations;
    to.factorizations += st.factorizations;
    to.solves += st.solves;
    to.switch_steps += st.switch_steps;
    to.solver_fallback |= st.solver_fallback;
    to.threads = to.threads.max(st.threads);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(I − σ J)⁻¹ x` exactly, both where the iteration on the couplings
    /// between blocks converges (weak couplings) and where it cannot
    /// (strong ones: the whole matrix's LU takes over).
    #[test]
    fn the_shifted_solves_are_exact_with_weak_and_strong_couplings() {
        use crate::integrate::OdeSystem;
        for (coupling, sigma) in [(1e-3, 0.5), (10.0, 1.0)] {
            // two blocks of two states, coupled by `coupling`
            let t = vec![
                (0, 0, -3.0),
                (0, 1, 1.0),
                (1, 0, 0.5),
                (1, 1, -2.0),
                (2, 2, -1.0),
                (2, 3, 0.25),
                (3, 2, -0.75),
                (3, 3, -4.0),
                (0, 3, coupling),
                (2, 1, coupling),
            ];
            let a = crate::assembly::Csr::from_triplets(4, 4, t.clone());
            let ode = crate::assembly::LinearOde::new(a).with_blocks(vec![vec![0, 1], vec![2, 3]]);
            let mut jac = vec![0.0; ode.jacobian_pattern().1.len()];
            ode.jacobian(0.0, &[0.0; 4], &mut jac);
            let mut lu = Shifted::new(&ode).unwrap();
            lu.factor(&ode, sigma, &jac, 0.0).unwrap();
            let x = [1.0, -2.0, 0.5, 3.0];
            let mut y = x;
            let solves = lu.solve(&mut y, 0.0).unwrap();
            // (I − σ J) y = x
            let mut back = y;
            for &(r, c, v) in &t {
                back[r as usize] -= sigma * v * y[c as usize];
            }
            for (b, xi) in back.iter().zip(&x) {
                assert!(
                    (b - xi).abs() < 1e-14,
                    "{coupling}: {b} vs {xi} after {solves} solves"
                );
            }
            assert_eq!(
                solves > MAX_SWEEPS,
                coupling > 1.0,
                "{coupling}: {solves} solves"
            );
        }
    }

    /// A one-dimensional space, `y(s) = e^{λ s}`, judged against a
    /// checkpoint before it that is off by `gap` at every trial time and
    /// was itself `d_old` from the one before that.
    fn judged_against(gap: f64, d_old: f64) -> usize {
        let mut h = Mat::<f64>::zeros(2, 1);
        h[(0, 0)] = 0.5;
        let spec = Spectral::new(&h, 1, 0.1).expect("a 1 x 1 spectrum");
        let trials = trial_times(1.0);
        let mut ys = vec![0.0; trials.len()];
        for (y, &s) in ys.iter_mut().zip(&trials) {
            spec.y(s, std::slice::from_mut(y));
            *y += gap;
        }
        let old = Judged {
            m: 1,
            ys,
            d: vec![d_old; trials.len()],
        };
        // tolerance: 0.1 (1e-8 |y| + 1e-10), with |y| <= 1
        judge(&spec, Some(&old), &trials, 1.0, 1e-8, 1e-10, 0.1).0
    }

    #[test]
    fn a_checkpoint_is_accepted_by_its_distance_or_by_a_measured_rate() {
        let all = trial_times(1.0).len();
        // within the tolerance outright
        assert_eq!(judged_against(1e-12, f64::INFINITY), all);
        // 1e-8 off: too far, unless the distances shrink fast enough
        // that the rest (rate / (1 - rate) of it) is within
        assert_eq!(judged_against(1e-8, f64::INFINITY), 0);
        assert_eq!(judged_against(1e-8, 1e-4), all);
        // a rate of 0.1 leaves about 1.1e-9: too much
        assert_eq!(judged_against(1e-8, 1e-7), 0);
        // no extrapolation from a rate of a half or more
        assert_eq!(judged_against(1e-8, 1.5e-8), 0);
    }

    #[test]
    fn the_largest_change_is_the_plain_maximum() {
        let old: Vec<f64> = (0..37).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut new: Vec<f64> = (0..37).map(|i| (i as f64 * 0.91).cos() * 3.0).collect();
        new[5] = f64::NAN;
        let plain = old
            .iter()
            .zip(&new)
            .fold((0.0f64, 0.0f64), |(c, s), (&u, &v)| {
                (c.max((v - u).abs()), s.max(v.abs()))
            });
        assert_eq!(largest_change(&old, &new), plain);
        let size = new.iter().fold(0.0f64, |s, &v| s.max(v.abs()));
        assert_eq!(largest_change(&[], &new), (0.0, size));
    }

    #[test]
    fn the_dot_products_have_the_same_bits_either_way() {
        let n = 1_003;
        let v: Vec<f64> = (0..3 * n).map(|i| (i as f64 * 0.013).sin() * 1e3).collect();
        let x: Vec<f64> = (0..n).map(|i| 1.0 / (1.0 + i as f64)).collect();
        let (mut wide, mut base) = ([0.0; 3], [0.0; 3]);
        dots(&v, &x, &mut wide);
        crate::wide::set_enabled(false);
        dots(&v, &x, &mut base);
        crate::wide::set_enabled(true);
        for q in 0..3 {
            let plain = dot(&v[q * n..(q + 1) * n], &x);
            assert_eq!(wide[q].to_bits(), plain.to_bits());
            assert_eq!(base[q].to_bits(), plain.to_bits());
            let exact: f64 = v[q * n..(q + 1) * n]
                .iter()
                .zip(&x)
                .map(|(a, b)| a * b)
                .sum();
            assert!((plain - exact).abs() <= 1e-12 * exact.abs().max(1.0));
        }
    }
}
