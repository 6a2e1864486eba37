//! The integrators on linear test problems with known solutions, and
//! implicit against explicit on a small closed loop.

use closed_loop::assembly::Csr;
use closed_loop::integrate::{Bdf, Integrator, NewtonSolver, Reporting, Rk4};
use closed_loop::scenario::{example, CoverKind};
use closed_loop::simulate::{simulate_linear, simulate_loop, SimulationSettings, Status};

/// x' = A x with A = [[-1, 1], [0, -1e6]] (stiff); exact solution:
/// x2 = x2(0) e^{-1e6 t}, x1 = (x1(0) + c) e^{-t} - c e^{-1e6 t},
/// c = x2(0) / (1e6 - 1).
fn stiff_pair() -> (Csr, Vec<f64>) {
    let a = Csr::from_triplets(2, 2, vec![(0, 0, -1.0), (0, 1, 1.0), (1, 1, -1e6)]);
    (a, vec![1.0, 1.0])
}

fn exact_stiff(t: f64) -> [f64; 2] {
    let c = 1.0 / (1e6 - 1.0);
    [
        (1.0 + c) * (-t).exp() - c * (-1e6 * t).exp(),
        (-1e6 * t).exp(),
    ]
}

#[test]
fn bdf_matches_the_matrix_exponential_on_a_stiff_pair() {
    let (a, x0) = stiff_pair();
    for solver in [NewtonSolver::SparseLu, NewtonSolver::Auto] {
        let bdf = Bdf {
            rtol: 1e-10,
            atol: 1e-12,
            solver,
            ..Default::default()
        };
        let s = SimulationSettings {
            t_end: 10.0,
            samples: 11,
            blowup: 1e6,
        };
        let r = simulate_linear(a.clone(), 0, &x0, &s, &bdf).unwrap();
        assert_eq!(r.status, Status::Completed);
        for (t, x) in r.times.iter().zip(&r.plant) {
            let e = exact_stiff(*t);
            for k in 0..2 {
                assert!(
                    (x[k] - e[k]).abs() < 1e-8 * (1.0 + e[k].abs()),
                    "t={t} k={k}: {} vs {}",
                    x[k],
                    e[k]
                );
            }
        }
        // I_x = ∫ x1^2 + x2^2 ≈ (1+c)^2/2 + 1/(2e6) (cross terms negligible at 1e-12)
        let c = 1.0 / (1e6 - 1.0);
        let want = (1.0 + c) * (1.0 + c) * (1.0 - (-20f64).exp()) / 2.0 + 1.0 / 2e6
            - 2.0 * (1.0 + c) * c / (1e6 + 1.0)
            + c * c / 2e6;
        assert!((r.i_x - want).abs() < 1e-8, "{} vs {want}", r.i_x);
        // the stiff mode must not cost microsecond steps for 10 s
        assert!(r.stats.steps < 2000, "{:?}", r.stats);
    }
}

#[test]
fn bdf_on_an_oscillator_and_rk4_on_a_mild_problem() {
    // x'' = -x: x = cos t
    let a = Csr::from_triplets(2, 2, vec![(0, 1, 1.0), (1, 0, -1.0)]);
    let s = SimulationSettings {
        t_end: 6.0,
        samples: 7,
        blowup: 1e6,
    };
    let r = simulate_linear(
        a.clone(),
        0,
        &[1.0, 0.0],
        &s,
        &Bdf {
            rtol: 1e-10,
            atol: 1e-12,
            ..Default::default()
        },
    )
    .unwrap();
    for (t, x) in r.times.iter().zip(&r.plant) {
        assert!((x[0] - t.cos()).abs() < 1e-7, "t={t}: {}", x[0]);
    }
    let r = simulate_linear(a, 0, &[1.0, 0.0], &s, &Rk4 { step: 1e-3 }).unwrap();
    for (t, x) in r.times.iter().zip(&r.plant) {
        assert!((x[0] - t.cos()).abs() < 1e-10, "t={t}: {}", x[0]);
    }
    // ∫_0^6 cos^2 + sin^2 = 6
    assert!((r.i_x - 6.0).abs() < 1e-10);
}

#[test]
fn implicit_and_explicit_agree_on_a_small_closed_loop() {
    let sc = example(8, 0.85, CoverKind::Paper, 3).unwrap();
    let theta = 2.0; // g = 800: RK4 stable with 2e-5 steps
    let cl = sc.assemble(theta).unwrap();
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    let s = SimulationSettings {
        t_end: 2.0,
        samples: 21,
        blowup: 1e6,
    };
    let rb = simulate_loop(
        &cl,
        &z0,
        &s,
        &Bdf {
            rtol: 1e-10,
            atol: 1e-12,
            ..Default::default()
        },
    )
    .unwrap();
    let re = simulate_loop(&cl, &z0, &s, &Rk4 { step: 2e-5 }).unwrap();
    assert_eq!(rb.status, Status::Completed);
    assert_eq!(re.status, Status::Completed);
    let scale = rb
        .plant
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    for (xb, xe) in rb.plant.iter().zip(&re.plant) {
        for (p, q) in xb.iter().zip(xe) {
            assert!((p - q).abs() <= 1e-6 * scale, "{p} vs {q}");
        }
    }
    assert!((rb.i_x - re.i_x).abs() <= 1e-6 * re.i_x);
    // the statistics say what happened
    assert!(rb.stats.steps > 0 && rb.stats.factorizations > 0 && rb.stats.solves >= rb.stats.steps);
}

#[test]
fn divergence_is_detected_with_time_and_component() {
    // x' = x from 1: exceeds 1e6 at t = ln 1e6 ≈ 13.8. The time is located
    // inside the step on its dense output: to the BDF's global accuracy
    // (about 1e-7 of the time here at rtol 1e-8), and to the spans', whose
    // last observed step before 20 s begins near 6 s (without the location
    // they report t = 20)
    let spans = closed_loop::expo::PiecewiseExp::default();
    let cases: [(&dyn Integrator, f64); 2] = [(&Bdf::default(), 1e-5), (&spans, 1e-8)];
    for (integ, tol) in cases {
        let a = Csr::from_triplets(1, 1, vec![(0, 0, 1.0)]);
        let s = SimulationSettings {
            t_end: 20.0,
            samples: 21,
            blowup: 1e6,
        };
        let r = simulate_linear(a, 0, &[1.0], &s, integ).unwrap();
        match r.status {
            Status::Diverged { t, index, value } => {
                assert!((t - 1e6f64.ln()).abs() < tol, "t = {t}");
                assert_eq!(index, 0);
                assert!(value > 1e6 && value < 1e6 * (1.0 + tol), "{value}");
            }
            Status::Completed => panic!("not detected"),
        }
        assert!(
            (r.t_stop - r.times.last().copied().unwrap()).abs() < 1e-12,
            "last row at t_stop"
        );
        assert!(r.times.iter().all(|&t| t <= r.t_stop + 1e-12));
    }
}

/// The default BDF (block-Jacobi Newton matrix, first corrections accepted
/// from a measured contraction rate, steps snapped to the factorised
/// matrix) against a tight reference with the exact sparse LU, on the
/// example at the paper's theta = 15 over its 10 s horizon.
#[test]
fn default_bdf_is_accurate_on_the_stiff_example() {
    let sc = example(20, 0.85, CoverKind::Paper, 2).unwrap();
    let cl = sc.assemble(15.0).unwrap();
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    let s = SimulationSettings {
        t_end: 10.0,
        samples: 51,
        blowup: 1e6,
    };
    let fast = simulate_loop(&cl, &z0, &s, &Bdf::default()).unwrap();
    let reference = simulate_loop(
        &cl,
        &z0,
        &s,
        &Bdf {
            rtol: 1e-12,
            atol: 1e-14,
            solver: NewtonSolver::SparseLu,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(fast.status, Status::Completed);
    assert_eq!(reference.status, Status::Completed);
    let scale = reference
        .plant
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    for (a, b) in fast.plant.iter().zip(&reference.plant) {
        for (p, q) in a.iter().zip(b) {
            assert!((p - q).abs() <= 1e-6 * scale, "{p} vs {q}");
        }
    }
    assert!((fast.i_x - reference.i_x).abs() <= 1e-7 * reference.i_x);
    // nearly every step took a single Newton iteration (1.07 right-hand
    // sides per step; 1.40 when a matrix made at the same step length
    // counted as stale because `(t + h) - t` rounds `h`)
    assert!(
        5 * fast.stats.rhs_evaluations < 6 * fast.stats.steps,
        "{:?}",
        fast.stats
    );
}

/// The reporting wrapper changes nothing but reports every step's time:
/// increasing, one per accepted step, the last at t_end.
#[test]
fn reporting_wraps_an_integrator_without_changing_it() {
    let (a, x0) = stiff_pair();
    let s = SimulationSettings {
        t_end: 2.0,
        samples: 5,
        blowup: 1e6,
    };
    let bdf = Bdf::default();
    let plain = simulate_linear(a.clone(), 0, &x0, &s, &bdf).unwrap();
    let times = std::sync::Mutex::new(Vec::new());
    let report = |t: f64| {
        times.lock().unwrap().push(t);
        closed_loop::integrate::Flow::Continue
    };
    let wrapped = Reporting {
        inner: &bdf,
        report: &report,
    };
    let r = simulate_linear(a, 0, &x0, &s, &wrapped).unwrap();
    assert_eq!(r, plain);
    let times = times.into_inner().unwrap();
    assert_eq!(times.len(), r.stats.steps);
    assert!(times.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(times.last().copied(), Some(2.0));
}

/// Counts the accepted steps (and stops nothing).
struct Steps(usize);

impl closed_loop::integrate::StepObserver for Steps {
    fn step(
        &mut self,
        _t_old: f64,
        _t_new: f64,
        _y: &[f64],
        _dense: &dyn closed_loop::integrate::DenseOutput,
    ) -> closed_loop::integrate::Flow {
        self.0 += 1;
        closed_loop::integrate::Flow::Continue
    }
}

#[test]
fn both_integrators_refuse_an_initial_state_of_the_wrong_size_or_not_finite() {
    use closed_loop::integrate::{IntegrationError, Integrator};
    let (a, _) = stiff_pair();
    let ode = closed_loop::assembly::LinearOde::new(a);
    let bdf = Bdf::default();
    let rk4 = Rk4 { step: 1e-3 };
    let integrators: [&dyn Integrator; 2] = [&bdf, &rk4];
    for integrator in integrators {
        for (y0, says) in [
            (vec![1.0], "1 entries, the system 2"),
            (vec![1.0, 2.0, 3.0], "3 entries, the system 2"),
            (vec![1.0, f64::NAN], "index 1"),
            (vec![f64::INFINITY, 0.0], "index 0"),
        ] {
            let mut seen = Steps(0);
            match integrator.integrate(&ode, 0.0, &y0, 1.0, &mut seen) {
                Err(IntegrationError::Invalid(m)) => assert!(m.contains(says), "{m}"),
                other => panic!("{y0:?}: {other:?}"),
            }
            assert_eq!(seen.0, 0, "no step is taken");
        }
        // and a good one runs
        let mut seen = Steps(0);
        integrator
            .integrate(&ode, 0.0, &[1.0, 1.0], 0.01, &mut seen)
            .unwrap();
        assert!(seen.0 > 0);
    }
}

/// `y1' = sat(y2)`, `y2' = s` (clamp level 1): `y2 = y2(0) + s t`, and
/// `y1` a parabola until `y2` reaches the clamp, a line after it (a jump
/// of `y1''` there), or the other way round for `s < 0` from above.
struct Ramp {
    slope: f64,
    cp: Vec<usize>,
    ri: Vec<usize>,
}

impl Ramp {
    fn new(slope: f64) -> Self {
        Ramp {
            slope,
            cp: vec![0, 1, 3],
            ri: vec![0, 0, 1],
        }
    }
}

impl closed_loop::integrate::OdeSystem for Ramp {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        dy[0] = y[1].clamp(-1.0, 1.0);
        dy[1] = self.slope;
    }
    fn jacobian_pattern(&self) -> (&[usize], &[usize]) {
        (&self.cp, &self.ri)
    }
    fn jacobian(&self, _t: f64, y: &[f64], v: &mut [f64]) {
        v[0] = 0.0;
        v[1] = if y[1].abs() < 1.0 { 1.0 } else { 0.0 };
        v[2] = 0.0;
    }
    fn linear_piece(&self, y: &[f64], piece: &mut Vec<i8>) -> bool {
        piece.clear();
        piece.push(if y[1] >= 1.0 {
            1
        } else if y[1] <= -1.0 {
            -1
        } else {
            0
        });
        true
    }
    fn clamps(&self) -> Option<&dyn closed_loop::integrate::Clamps> {
        Some(self)
    }
}

impl closed_loop::integrate::Clamps for Ramp {
    fn count(&self) -> usize {
        1
    }
    fn value(&self, _k: usize, y: &[f64]) -> f64 {
        y[1]
    }
    fn level(&self) -> f64 {
        1.0
    }
    fn column(&self, _k: usize, out: &mut Vec<(usize, f64)>) {
        out.clear();
        out.push((0, 1.0));
    }
}

/// `y1` of [`Ramp`] from `y(0) = (0, w0)`, exactly.
fn ramp_exact(slope: f64, w0: f64, t: f64) -> f64 {
    // y1 = integral of sat(w0 + slope s) ds
    let sat_int = |a: f64, b: f64| -> f64 {
        // integral over [a, b] of sat(w0 + slope s)
        let n = 20_000;
        let h = (b - a) / n as f64;
        (0..n)
            .map(|k| {
                let s = a + (k as f64 + 0.5) * h;
                (w0 + slope * s).clamp(-1.0, 1.0) * h
            })
            .sum()
    };
    // split at the clamp times, where the integrand has a kink; the
    // midpoint rule is exact on the linear and constant pieces
    let mut cuts = vec![0.0, t];
    for level in [-1.0, 1.0] {
        let tc = (level - w0) / slope;
        if tc > 0.0 && tc < t {
            cuts.push(tc);
        }
    }
    cuts.sort_by(f64::total_cmp);
    cuts.windows(2).map(|w| sat_int(w[0], w[1])).sum()
}

#[test]
fn bdf_follows_a_clamp_switch_to_the_tolerance() {
    use closed_loop::integrate::{DenseOutput, Flow, Integrator, StepObserver};
    /// `y1` at every step's end and, from the dense output, at three
    /// points inside every step
    struct Ends(Vec<(f64, f64)>);
    impl StepObserver for Ends {
        fn step(&mut self, a: f64, b: f64, y: &[f64], d: &dyn DenseOutput) -> Flow {
            self.0.push((b, y[0]));
            for x in [0.25, 0.5, 0.75] {
                let t = a + x * (b - a);
                let mut out = [0.0];
                d.eval(t, 0..1, &mut out);
                self.0.push((t, out[0]));
            }
            Flow::Continue
        }
    }
    for (slope, w0) in [(1.0, 0.0), (-1.3, 2.0), (-0.7, 0.5)] {
        let sys = Ramp::new(slope);
        let mut worst = [0.0f64; 2];
        for (k, locate) in [false, true].into_iter().enumerate() {
            let bdf = Bdf {
                rtol: 1e-6,
                atol: 1e-8,
                locate_switches: locate,
                ..Default::default()
            };
            let mut ends = Ends(Vec::new());
            bdf.integrate(&sys, 0.0, &[0.0, w0], 5.0, &mut ends)
                .unwrap();
            for (t, y) in ends.0 {
                worst[k] = worst[k].max((y - ramp_exact(slope, w0, t)).abs());
            }
        }
        eprintln!(
            "slope {slope}: error without location {:.2e}, with {:.2e}",
            worst[0], worst[1]
        );
        assert!(
            worst[1] < 2e-7 && worst[1] < 0.1 * worst[0],
            "slope {slope}: {worst:?}"
        );
    }
}

/// The loop's right-hand side as a system that shares nothing: the
/// default `rhs_and_piece`, and clamps whose states the integrator may not
/// take for the pieces.
struct Unshared<'a>(closed_loop::assembly::LoopOde<'a>);

impl closed_loop::integrate::OdeSystem for Unshared<'_> {
    fn dim(&self) -> usize {
        self.0.dim()
    }
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        self.0.rhs(t, y, dy);
    }
    fn jacobian_pattern(&self) -> (&[usize], &[usize]) {
        self.0.jacobian_pattern()
    }
    fn jacobian(&self, t: f64, y: &[f64], values: &mut [f64]) {
        self.0.jacobian(t, y, values);
    }
    fn linear_piece(&self, y: &[f64], piece: &mut Vec<i8>) -> bool {
        self.0.linear_piece(y, piece)
    }
    fn coupling_blocks(&self) -> Option<Vec<Vec<usize>>> {
        self.0.coupling_blocks()
    }
    fn clamps(&self) -> Option<&dyn closed_loop::integrate::Clamps> {
        Some(self)
    }
}

impl closed_loop::integrate::Clamps for Unshared<'_> {
    fn count(&self) -> usize {
        self.0.count()
    }
    fn value(&self, k: usize, y: &[f64]) -> f64 {
        self.0.value(k, y)
    }
    fn values(&self, y: &[f64], w: &mut [f64]) {
        self.0.values(y, w);
    }
    fn level(&self) -> f64 {
        self.0.level()
    }
    fn column(&self, k: usize, out: &mut Vec<(usize, f64)>) {
        self.0.column(k, out);
    }
}

/// The last state of an integration.
struct Last(Vec<f64>);

impl closed_loop::integrate::StepObserver for Last {
    fn step(
        &mut self,
        _t_old: f64,
        _t_new: f64,
        y: &[f64],
        _dense: &dyn closed_loop::integrate::DenseOutput,
    ) -> closed_loop::integrate::Flow {
        self.0.clear();
        self.0.extend_from_slice(y);
        closed_loop::integrate::Flow::Continue
    }
}

/// The loop evaluates its clamp arguments once for the right-hand side
/// and the piece, and the integrator takes a Newton iterate's piece from
/// the clamp arguments it keeps for the switch location: the pieces and
/// right-hand sides are those of the separate calls, and a whole run
/// through a saturation window has the bits and the counts of a run
/// without any sharing.
#[test]
fn shared_clamp_evaluations_change_no_bit() {
    use closed_loop::assembly::LoopOde;
    use closed_loop::integrate::{clamp_state, Clamps, Integrator, OdeSystem};
    let sc = example(12, 0.85, CoverKind::Paper, 2).unwrap();
    let cl = sc.assemble(15.0).unwrap();
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    let ode = LoopOde::new(&cl);
    let n = ode.dim();
    let (mut dy, mut dy_shared) = (vec![0.0; n], vec![0.0; n]);
    let (mut piece, mut piece_shared) = (Vec::new(), Vec::new());
    let mut w = vec![0.0; ode.count()];
    let (mut free, mut clamped) = (0, 0);
    for scale in [1e-3, 0.1, 1.0, 30.0] {
        let z: Vec<f64> = z0.iter().map(|v| v * scale).collect();
        ode.rhs(0.0, &z, &mut dy);
        assert!(ode.linear_piece(&z, &mut piece));
        assert!(ode.rhs_and_piece(0.0, &z, &mut dy_shared, &mut piece_shared));
        assert_eq!(piece_shared, piece);
        assert!(dy
            .iter()
            .zip(&dy_shared)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(ode.pieces_are_clamp_states());
        ode.values(&z, &mut w);
        let states: Vec<i8> = w.iter().map(|&a| clamp_state(a, ode.level())).collect();
        assert_eq!(states, piece);
        free += piece.iter().filter(|&&p| p == 0).count();
        clamped += piece.iter().filter(|&&p| p != 0).count();
    }
    assert!(free > 0 && clamped > 0, "{free} free and {clamped} clamped");

    let bdf = Bdf::default();
    let mut shared = Last(Vec::new());
    let st = bdf.integrate(&ode, 0.0, &z0, 3.0, &mut shared).unwrap();
    let mut plain = Last(Vec::new());
    let unshared = Unshared(LoopOde::new(&cl));
    let st_plain = bdf.integrate(&unshared, 0.0, &z0, 3.0, &mut plain).unwrap();
    assert!(st.switch_steps > 0, "the run crosses clamp switches");
    assert_eq!(st, st_plain);
    assert_eq!(shared.0.len(), n);
    assert!(shared
        .0
        .iter()
        .zip(&plain.0)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
}
