//! Simulation of the closed loop and of the centralized reference, with
//! the performance index and sampled outputs.

use crate::adaptive::{AdaptiveLoop, AdaptiveOde};
use crate::assembly::{ClosedLoop, Csr, LinearOde, LoopOde};
use crate::integrate::{
    DenseOutput, Flow, IntegrationError, IntegrationStats, Integrator, OdeSystem, StepObserver,
};

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Reached `t_end`.
    Completed,
    /// A state exceeded the blow-up level (or became non-finite).
    Diverged {
        /// When it was detected.
        t: f64,
        /// The largest component's index.
        index: usize,
        /// Its value.
        value: f64,
    },
}

/// Settings of a simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationSettings {
    /// Horizon (default 10 s).
    pub t_end: f64,
    /// Samples, equally spaced from 0 to `t_end` inclusive (default 201).
    pub samples: usize,
    /// A run diverges when any state's magnitude exceeds this (default 1e6).
    pub blowup: f64,
}

impl Default for SimulationSettings {
    fn default() -> Self {
        SimulationSettings {
            t_end: 10.0,
            samples: 201,
            blowup: 1e6,
        }
    }
}

/// What a simulation gives.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationResult {
    /// How it ended.
    pub status: Status,
    /// Last time reached.
    pub t_stop: f64,
    /// Sample times (up to `t_stop`; the last row at `t_stop` if diverged).
    pub times: Vec<f64>,
    /// The plant state at each sample (`nN` values, node-major).
    pub plant: Vec<Vec<f64>>,
    /// `||all estimate errors||_2` at each sample (empty for the plant alone).
    pub observer_error: Vec<f64>,
    /// Whether any clamp is active at each sample.
    pub saturation_active: Vec<bool>,
    /// First and last step end (time) at which a clamp was active.
    pub saturation_span: Option<(f64, f64)>,
    /// `I_x = sum_i sum_k ∫_0^{t_stop} x_ik^2 dt`.
    pub i_x: f64,
    /// Integrator statistics.
    pub stats: IntegrationStats,
    /// With adaptive coupling (MODEL.md §4a), every gain `g_l^(p)` at
    /// `t_stop` ([`crate::adaptive`]'s order); empty otherwise.
    pub adaptive_gains: Vec<f64>,
}

/// The plant's states are evaluated at the quadrature points in pieces of
/// this many on the team's threads (the plant has a tenth or less of the
/// loop's states: at 1,000 nodes 2,000, which in chunks of
/// [`crate::team::CHUNK`] was one piece, the longest serial part of a
/// step after the products with `F`).
const GL_PIECE: usize = 512;

const GL_X: [f64; 5] = [
    0.0,
    -0.538_469_310_105_683_1,
    0.538_469_310_105_683_1,
    -0.906_179_845_938_664,
    0.906_179_845_938_664,
];
const GL_W: [f64; 5] = [
    0.568_888_888_888_888_9,
    0.478_628_670_499_366_5,
    0.478_628_670_499_366_5,
    0.236_926_885_056_189_1,
    0.236_926_885_056_189_1,
];

/// The most memory a batch of samples takes ([`Recorder::record_samples`]).
const BATCH_BYTES: usize = 32 << 20;

struct Recorder<'a> {
    cl: Option<&'a ClosedLoop>,
    plant_dim: usize,
    sample_t: Vec<f64>,
    next: usize,
    out: SimulationResult,
    buf: Vec<f64>,
    /// the plant at the Gauss–Legendre points of a step, one after the other
    gl: Vec<f64>,
    w: Vec<f64>,
    /// the chunks' largest magnitudes
    scan: Vec<f64>,
    /// a batch of samples, chunk by chunk ([`Recorder::record_samples`])
    many: Vec<f64>,
    blowup: f64,
    /// the states checked for divergence, `y[..checked]` (the rest are
    /// adaptive gains)
    checked: usize,
}

impl Recorder<'_> {
    fn record(&mut self, t: f64, y: &[f64]) {
        self.out.times.push(t);
        self.out.plant.push(y[..self.plant_dim].to_vec());
        if let Some(cl) = self.cl {
            self.out.observer_error.push(cl.observer_error_sq(y).sqrt());
            cl.saturated_inputs(y, &mut self.w);
            let m = cl.saturation;
            self.out
                .saturation_active
                .push(self.w.iter().any(|v| v.abs() >= m));
        }
    }

    /// The performance index over one step on the plant, by the 5-point
    /// Gauss–Legendre rule on the dense output.
    fn gauss_legendre(&mut self, t_old: f64, t_new: f64, dense: &dyn DenseOutput) {
        let (mid, half) = (0.5 * (t_old + t_new), 0.5 * (t_new - t_old));
        let pd = self.plant_dim;
        // the five points in one pass (by pieces on the team's threads),
        // then the sums here, point by point (the same bits either way)
        let mut parts = self.gl.chunks_exact_mut(pd.max(1));
        let points: [crate::team::Disjoint<'_>; GL_X.len()] =
            std::array::from_fn(|_| crate::team::Disjoint::new(parts.next().unwrap_or_default()));
        crate::team::pieces(pd.div_ceil(GL_PIECE), &|c| {
            let r = c * GL_PIECE..((c + 1) * GL_PIECE).min(pd);
            for (out, x) in points.iter().zip(GL_X) {
                // SAFETY: the pieces' ranges are disjoint, each run once.
                dense.eval(mid + half * x, r.clone(), unsafe { out.range(r.clone()) });
            }
        });
        let mut acc = 0.0;
        for (point, w) in self.gl.chunks_exact(pd.max(1)).zip(GL_W) {
            acc += w * sum_of_squares(point);
        }
        self.out.i_x += half * acc;
    }
}

impl Recorder<'_> {
    /// The samples in `(last, upto]`, from the step's dense output: up to
    /// [`Self::batch`] of them at once ([`DenseOutput::eval_many`]), by
    /// chunks of the state on the team's threads, each chunk's values for
    /// all of the batch's times side by side in `many`.
    fn record_samples(&mut self, upto: f64, n: usize, dense: &dyn DenseOutput) {
        use crate::team::CHUNK;
        let end = self.sample_t[self.next..]
            .iter()
            .position(|&t| t > upto * (1.0 + 1e-14))
            .map_or(self.sample_t.len(), |k| self.next + k);
        let batch = self.batch(n);
        let chunks = n.div_ceil(CHUNK);
        while self.next < end {
            let times = self.next..end.min(self.next + batch);
            let k = times.len();
            self.many.resize(self.many.len().max(k * n), 0.0);
            let ts = &self.sample_t[times.clone()];
            let view = crate::team::Disjoint::new(&mut self.many[..k * n]);
            crate::team::pieces(chunks, &|c| {
                let r = c * CHUNK..((c + 1) * CHUNK).min(n);
                // SAFETY: the chunks' blocks `k r` are disjoint, each run once.
                dense.eval_many(ts, r.clone(), unsafe { view.range(k * r.start..k * r.end) });
            });
            let mut b = std::mem::take(&mut self.buf);
            for j in 0..k {
                for c in 0..chunks {
                    let r = c * CHUNK..((c + 1) * CHUNK).min(n);
                    let at = k * r.start + j * r.len();
                    b[r.clone()].copy_from_slice(&self.many[at..at + r.len()]);
                }
                self.record(self.sample_t[times.start + j], &b[..n]);
            }
            self.buf = b;
            self.next = times.end;
        }
    }

    /// Samples evaluated at once: up to 16, in at most [`BATCH_BYTES`].
    fn batch(&self, n: usize) -> usize {
        (BATCH_BYTES / (8 * n.max(1))).clamp(1, 16)
    }

    /// Whether a checked state's magnitude exceeds the blow-up level or is
    /// not finite.
    fn blown(&mut self, y: &[f64]) -> bool {
        let largest = largest_magnitude(&y[..self.checked], &mut self.scan);
        !largest.is_finite() || largest > self.blowup
    }

    /// The first time of `(t_old, t_new]` at which the step's dense output
    /// is [`Self::blown`], by bisection to 1e-12 of the step (the state at
    /// `t_old` is not: the step before passed). A long step, such as an
    /// exponential span's last observed one, would otherwise report the
    /// divergence late and far above the level.
    fn blowup_time(&mut self, t_old: f64, t_new: f64, dense: &dyn DenseOutput) -> f64 {
        let c = self.checked;
        let mut probe = std::mem::take(&mut self.buf);
        let (mut lo, mut hi) = (t_old, t_new);
        while hi - lo > 1e-12 * (t_new - t_old) {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            dense.eval(mid, 0..c, &mut probe[..c]);
            if self.blown(&probe[..c]) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        self.buf = probe;
        hi
    }

    /// The end of a diverging run: the index, the samples and the last row
    /// up to where the state first crosses the blow-up level inside the
    /// step, and the state's largest (or first non-finite) component there.
    fn stop_at_blowup(
        &mut self,
        t_old: f64,
        t_new: f64,
        n: usize,
        dense: &dyn DenseOutput,
    ) -> Flow {
        let t = self.blowup_time(t_old, t_new, dense);
        self.gauss_legendre(t_old, t, dense);
        self.record_samples(t, n, dense);
        let mut buf = std::mem::take(&mut self.buf);
        dense.eval(t, 0..n, &mut buf[..n]);
        let y = &buf[..n];
        self.out.adaptive_gains.clear();
        self.out
            .adaptive_gains
            .extend_from_slice(&y[self.checked..]);
        let (index, value) = y
            .iter()
            .enumerate()
            .map(|(i, &v)| (i, v))
            .find(|(_, v)| !v.is_finite())
            .or_else(|| {
                y.iter()
                    .enumerate()
                    .map(|(i, &v)| (i, v))
                    .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            })
            .unwrap_or((0, 0.0));
        self.out.status = Status::Diverged { t, index, value };
        self.out.t_stop = t;
        if self.out.times.last().is_none_or(|&s| s < t) {
            self.record(t, y);
        }
        self.buf = buf;
        Flow::Stop
    }
}

impl StepObserver for Recorder<'_> {
    fn step(&mut self, t_old: f64, t_new: f64, y: &[f64], dense: &dyn DenseOutput) -> Flow {
        let n = y.len();
        if self.blown(y) {
            return self.stop_at_blowup(t_old, t_new, n, dense);
        }
        let pd = self.plant_dim;
        match dense.integral_of_squares(0..pd) {
            Some(v) => self.out.i_x += v,
            None => self.gauss_legendre(t_old, t_new, dense),
        }
        self.record_samples(t_new, n, dense);
        self.out.t_stop = t_new;
        if let Some(cl) = self.cl {
            cl.saturated_inputs(y, &mut self.w);
            // without an early exit, so that it vectorises (most steps have
            // no saturated input, and the whole vector is read anyway)
            let m = cl.saturation;
            if self.w.iter().fold(false, |any, v| any | (v.abs() >= m)) {
                let first = self.out.saturation_span.map_or(t_new, |s| s.0);
                self.out.saturation_span = Some((first, t_new));
            }
        }
        if n > self.checked {
            self.out.adaptive_gains.clear();
            self.out
                .adaptive_gains
                .extend_from_slice(&y[self.checked..]);
        }
        Flow::Continue
    }
}

/// The largest `|y_i|`, or a non-finite value if any `y_i` is not finite,
/// by chunks on the team's threads (`scratch` holds the chunks' values):
/// the bits of `|v|` order as the magnitudes do, and every infinity or NaN
/// comes above every finite value, so an integer maximum (which
/// vectorises) finds both.
fn largest_magnitude(y: &[f64], scratch: &mut Vec<f64>) -> f64 {
    crate::wide::pick!(
        largest_magnitude_avx2(y, scratch),
        largest_magnitude_base(y, scratch)
    )
}

crate::wide::twice! {
    /// The body of [`largest_magnitude`], compiled twice ([`crate::wide`]).
    fn largest_magnitude_base / largest_magnitude_avx2(y: &[f64], scratch: &mut Vec<f64>) -> f64 {
        crate::team::scan(y.len(), scratch, &|r| {
            let m = y[r]
                .iter()
                .map(|v| v.to_bits() & !(1u64 << 63))
                .max()
                .unwrap_or(0);
            f64::from_bits(m)
        });
        scratch
            .iter()
            .map(|v| v.to_bits())
            .max()
            .map_or(0.0, f64::from_bits)
    }
}

/// `sum v_i^2` with four accumulators (a single one is a chain of
/// dependent additions).
fn sum_of_squares(v: &[f64]) -> f64 {
    crate::wide::pick!(sum_of_squares_avx2(v), sum_of_squares_base(v))
}

crate::wide::twice! {
    /// The body of [`sum_of_squares`], compiled twice ([`crate::wide`]).
    fn sum_of_squares_base / sum_of_squares_avx2(v: &[f64]) -> f64 {
        let mut acc = [0.0; 4];
        let mut quads = v.chunks_exact(4);
        for q in &mut quads {
            for (a, x) in acc.iter_mut().zip(q) {
                *a += x * x;
            }
        }
        let rest: f64 = quads.remainder().iter().map(|x| x * x).sum();
        (acc[0] + acc[1]) + (acc[2] + acc[3]) + rest
    }
}

fn run(
    sys: &dyn OdeSystem,
    cl: Option<&ClosedLoop>,
    plant_dim: usize,
    checked: usize,
    z0: &[f64],
    s: &SimulationSettings,
    integrator: &dyn Integrator,
) -> Result<SimulationResult, IntegrationError> {
    let samples = s.samples.max(2);
    let sample_t: Vec<f64> = (0..samples)
        .map(|k| s.t_end * k as f64 / (samples - 1) as f64)
        .collect();
    let mut rec = Recorder {
        cl,
        plant_dim,
        sample_t,
        next: 1,
        out: SimulationResult {
            status: Status::Completed,
            t_stop: 0.0,
            times: Vec::new(),
            plant: Vec::new(),
            observer_error: Vec::new(),
            saturation_active: Vec::new(),
            saturation_span: None,
            i_x: 0.0,
            stats: IntegrationStats::default(),
            adaptive_gains: z0[checked..].to_vec(),
        },
        buf: vec![0.0; z0.len()],
        gl: vec![0.0; GL_X.len() * plant_dim],
        w: vec![0.0; cl.map_or(0, |c| c.saturated_count())],
        scan: Vec::new(),
        many: Vec::new(),
        blowup: s.blowup,
        checked,
    };
    rec.record(0.0, z0);
    let stats = integrator.integrate(sys, 0.0, z0, s.t_end, &mut rec)?;
    let mut out = rec.out;
    out.stats = stats;
    Ok(out)
}

/// Simulates the cover-based closed loop from `z0` (see
/// [`ClosedLoop::initial_state`]).
///
/// # Errors
/// [`IntegrationError`] when the integrator fails (a divergence is not an
/// error: it is reported in [`SimulationResult::status`]).
pub fn simulate_loop(
    cl: &ClosedLoop,
    z0: &[f64],
    s: &SimulationSettings,
    integrator: &dyn Integrator,
) -> Result<SimulationResult, IntegrationError> {
    on_team(cl.dim(), || {
        let ode = LoopOde::new(cl);
        run(&ode, Some(cl), cl.plant_dim(), z0.len(), z0, s, integrator)
    })
}

/// Runs `go` with the large passes of every step split over a team of
/// threads when the loop has [`TEAM_STATES`] states or more.
fn on_team<R>(dim: usize, go: impl FnOnce() -> R) -> R {
    if dim >= TEAM_STATES {
        crate::team::scope(go)
    } else {
        go()
    }
}

/// Simulates the closed loop with adaptive coupling (MODEL.md §4a) from
/// `z0` (see [`AdaptiveLoop::initial_state`]); the final gains are in
/// [`SimulationResult::adaptive_gains`]. Divergence is checked on the plant
/// and the estimates, not on the gains.
///
/// # Errors
/// As [`simulate_loop`].
pub fn simulate_adaptive(
    al: &AdaptiveLoop,
    z0: &[f64],
    s: &SimulationSettings,
    integrator: &dyn Integrator,
) -> Result<SimulationResult, IntegrationError> {
    let cl = &al.cl;
    on_team(cl.dim(), || {
        let ode = AdaptiveOde::new(al);
        run(&ode, Some(cl), cl.plant_dim(), cl.dim(), z0, s, integrator)
    })
}

/// Loops with fewer states run on one thread: handing out a pass costs a
/// few microseconds, and a step of the 100-node example (2,368 states,
/// about 90 µs) has a dozen passes (measured: 59 ms on one thread, 72 ms
/// on two; the 300-node one, 7,256 states: 0.27 s and 0.19 s).
const TEAM_STATES: usize = 5_000;

/// Simulates the linear system `x' = A x` (the centralized reference
/// `A + B K`) from `x0`; `block` > 0 offers consecutive blocks of that
/// size (one per node) to the block-Jacobi Newton solver.
///
/// # Errors
/// As [`simulate_loop`].
pub fn simulate_linear(
    a: Csr,
    block: usize,
    x0: &[f64],
    s: &SimulationSettings,
    integrator: &dyn Integrator,
) -> Result<SimulationResult, IntegrationError> {
    let n = a.nrows();
    let mut ode = LinearOde::new(a);
    if block > 0 {
        ode = ode.with_blocks(
            (0..n)
                .step_by(block)
                .map(|s0| (s0..(s0 + block).min(n)).collect())
                .collect(),
        );
    }
    run(&ode, None, n, n, x0, s, integrator)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_magnitude_sees_signs_infinities_and_nans() {
        let mut scratch = Vec::new();
        let mut y: Vec<f64> = (0..10_000).map(|i| (i as f64 * 0.1).sin()).collect();
        let direct = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert_eq!(
            largest_magnitude(&y, &mut scratch).to_bits(),
            direct.to_bits()
        );
        y[7_000] = -3.5;
        assert_eq!(
            largest_magnitude(&y, &mut scratch).to_bits(),
            3.5f64.to_bits()
        );
        y[9_999] = f64::NEG_INFINITY;
        assert!(largest_magnitude(&y, &mut scratch).is_infinite());
        y[9_999] = 0.0;
        y[3] = -f64::NAN;
        assert!(largest_magnitude(&y, &mut scratch).is_nan());
        assert_eq!(
            largest_magnitude(&[], &mut scratch).to_bits(),
            0.0f64.to_bits()
        );
        crate::team::scope_with(2, || {
            assert!(largest_magnitude(&y, &mut scratch).is_nan());
        });
    }

    #[test]
    fn sums_of_squares_by_four_match_the_plain_sum() {
        for n in [0, 1, 3, 4, 5, 1001] {
            let v: Vec<f64> = (0..n).map(|i| 1.0 + i as f64 * 0.5).collect();
            let plain: f64 = v.iter().map(|x| x * x).sum();
            assert!((sum_of_squares(&v) - plain).abs() <= 1e-12 * plain.max(1.0));
        }
    }
}
