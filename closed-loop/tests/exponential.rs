//! The exponential integrator of linear pieces (`closed_loop::expo`) on
//! linear problems with known solutions and on the saturated closed loop
//! against a tight BDF reference.

use closed_loop::assembly::Csr;
use closed_loop::expo::PiecewiseExp;
use closed_loop::integrate::{
    Bdf, DenseOutput, Flow, IntegrationStats, Integrator, OdeSystem, StepObserver,
};
use closed_loop::scenario::{example, CoverKind};
use closed_loop::simulate::{
    simulate_linear, simulate_loop, SimulationResult, SimulationSettings, Status,
};

/// x' = A x with A = [[-1, 1], [0, -1e6]]: x2 = e^{-1e6 t},
/// x1 = (1 + c) e^{-t} − c e^{-1e6 t}, c = 1 / (1e6 − 1).
fn exact_stiff(t: f64) -> [f64; 2] {
    let c = 1.0 / (1e6 - 1.0);
    [
        (1.0 + c) * (-t).exp() - c * (-1e6 * t).exp(),
        (-1e6 * t).exp(),
    ]
}

#[test]
fn a_stiff_linear_pair_is_exact_in_a_few_solves() {
    let a = Csr::from_triplets(2, 2, vec![(0, 0, -1.0), (0, 1, 1.0), (1, 1, -1e6)]);
    let s = SimulationSettings {
        t_end: 10.0,
        samples: 11,
        blowup: 1e6,
    };
    let r = simulate_linear(a, 0, &[1.0, 1.0], &s, &PiecewiseExp::default()).unwrap();
    assert_eq!(r.status, Status::Completed);
    for (t, x) in r.times.iter().zip(&r.plant) {
        let e = exact_stiff(*t);
        for k in 0..2 {
            assert!(
                (x[k] - e[k]).abs() < 1e-10 * (1.0 + e[k].abs()),
                "t={t} k={k}: {} vs {}",
                x[k],
                e[k]
            );
        }
    }
    // I_x from the spans' exact integrals
    let c = 1.0 / (1e6 - 1.0);
    let want = (1.0 + c) * (1.0 + c) * (1.0 - (-20f64).exp()) / 2.0 + 1.0 / 2e6
        - 2.0 * (1.0 + c) * c / (1e6 + 1.0)
        + c * c / 2e6;
    assert!((r.i_x - want).abs() < 1e-10, "{} vs {want}", r.i_x);
    // a three-dimensional space (with the affine part) is invariant: the
    // spans cost a few solves, not the BDF's hundreds of steps
    assert!(r.stats.spans >= 1 && r.stats.solves <= 40, "{:?}", r.stats);
}

#[test]
fn an_oscillator_with_a_constant_input_is_exact() {
    // x'' = −x + 1 written as an affine system through a third state held at
    // one: x = 1 + (x0 − 1) cos t
    let a = Csr::from_triplets(
        3,
        3,
        vec![(0, 1, 1.0), (1, 0, -1.0), (1, 2, 1.0), (2, 2, 0.0)],
    );
    let s = SimulationSettings {
        t_end: 20.0,
        samples: 41,
        blowup: 1e6,
    };
    let r = simulate_linear(a, 0, &[3.0, 0.0, 1.0], &s, &PiecewiseExp::default()).unwrap();
    for (t, x) in r.times.iter().zip(&r.plant) {
        let want = 1.0 + 2.0 * t.cos();
        assert!((x[0] - want).abs() < 1e-8, "t={t}: {} vs {want}", x[0]);
    }
}

fn max_rel(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    let big = b.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = a
        .iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
        .fold(0.0f64, f64::max);
    diff / big
}

fn loop_run(integrator: &dyn Integrator) -> SimulationResult {
    let sc = example(12, 0.85, CoverKind::Paper, 1).unwrap();
    let cl = sc.assemble(15.0).unwrap();
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    simulate_loop(&cl, &z0, &SimulationSettings::default(), integrator).unwrap()
}

#[test]
fn the_saturated_loop_agrees_with_a_tight_bdf() {
    let reference = loop_run(&Bdf {
        rtol: 1e-12,
        atol: 1e-14,
        ..Default::default()
    });
    let bdf = loop_run(&Bdf::default());
    let r = loop_run(&PiecewiseExp::default());
    assert!(
        reference.saturation_span.is_some(),
        "the test needs a saturation window"
    );
    assert!(r.saturation_span.is_some(), "the window is seen");
    let (e_exp, e_bdf) = (
        max_rel(&r.plant, &reference.plant),
        max_rel(&bdf.plant, &reference.plant),
    );
    let (i_exp, i_bdf) = (
        (r.i_x - reference.i_x).abs() / reference.i_x,
        (bdf.i_x - reference.i_x).abs() / reference.i_x,
    );
    // no less accurate than the BDF at the same tolerances (with a margin
    // for the BDF's luck), and within them
    assert!(
        e_exp < 1e-7 && e_exp < 3.0 * e_bdf.max(1e-9),
        "{e_exp:e} vs {e_bdf:e}"
    );
    assert!(
        i_exp < 1e-7 && i_exp < 3.0 * i_bdf.max(1e-9),
        "{i_exp:e} vs {i_bdf:e}"
    );
    let obs = r
        .observer_error
        .iter()
        .zip(&reference.observer_error)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f64, f64::max);
    let big = reference
        .observer_error
        .iter()
        .fold(0.0f64, |m, v| m.max(*v));
    assert!(obs / big < 1e-7, "{obs:e} of {big:e}");
    assert!(r.stats.spans >= 2, "{:?}", r.stats);
}

/// Stops after `left` steps, checking the steps join up.
struct StopAfter {
    left: usize,
    last: f64,
}

impl StepObserver for StopAfter {
    fn step(&mut self, t_old: f64, t_new: f64, _y: &[f64], _d: &dyn DenseOutput) -> Flow {
        assert_eq!(t_old.to_bits(), self.last.to_bits(), "the steps join up");
        assert!(t_new > t_old);
        self.last = t_new;
        self.left -= 1;
        if self.left == 0 {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }
}

#[test]
fn an_observer_stops_the_run_inside_a_span() {
    let a = Csr::from_triplets(2, 2, vec![(0, 0, -1.0), (0, 1, 1.0), (1, 1, -1e6)]);
    let ode = closed_loop::assembly::LinearOde::new(a);
    let mut obs = StopAfter { left: 3, last: 0.0 };
    let st: IntegrationStats = PiecewiseExp::default()
        .integrate(&ode, 0.0, &[1.0, 1.0], 10.0, &mut obs)
        .unwrap();
    assert!(st.stopped);
    assert_eq!(st.steps, 3);
    assert_eq!(st.t_final.to_bits(), obs.last.to_bits());
    assert!(st.t_final < 10.0);
    assert_eq!(ode.dim(), 2);
}

/// The spans' loops compiled with AVX2 and without (`closed_loop::wide`)
/// give the same bits.
#[test]
fn the_wide_loops_change_no_bit_of_the_spans() {
    let run = |wide: bool| {
        closed_loop::wide::set_enabled(wide);
        let r = loop_run(&PiecewiseExp::default());
        closed_loop::wide::set_enabled(true);
        r
    };
    let (a, b) = (run(true), run(false));
    assert!(a.stats.spans >= 2, "{:?}", a.stats);
    assert_eq!(a.i_x.to_bits(), b.i_x.to_bits());
    assert_eq!(a.stats, b.stats);
    for (x, y) in a.plant.iter().zip(&b.plant) {
        assert!(x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()));
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 12, ..Default::default() })]

    /// On random loops of the example's kind (size, gain, seed, cover and
    /// controller drawn) the spans stay within the tolerance of a tight
    /// BDF, as the default integrator must wherever it is used.
    #[test]
    fn random_loops_agree_with_a_tight_bdf(
        nodes in 4usize..16,
        theta in 2.0f64..40.0,
        seed in 1u64..1000,
        pair_merge in proptest::bool::ANY,
        lqr in proptest::bool::ANY,
    ) {
        use closed_loop::scenario::Controller;
        let cover = if pair_merge { CoverKind::PairMerge } else { CoverKind::Paper };
        let mut sc = example(nodes, 0.85, cover, seed).unwrap();
        if lqr {
            sc.use_controller(Controller::Lqr { q: 1.0, r: 1.0 }).unwrap();
        }
        let cl = sc.assemble(theta).unwrap();
        let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
        let s = SimulationSettings::default();
        let tight = Bdf { rtol: 1e-12, atol: 1e-14, ..Default::default() };
        let reference = simulate_loop(&cl, &z0, &s, &tight).unwrap();
        let r = simulate_loop(&cl, &z0, &s, &PiecewiseExp::default()).unwrap();
        proptest::prop_assert_eq!(&r.status, &reference.status);
        let e = max_rel(&r.plant, &reference.plant);
        let i = (r.i_x - reference.i_x).abs() / reference.i_x;
        proptest::prop_assert!(e < 2e-7 && i < 2e-7, "plant {:e}, I_x {:e}", e, i);
        proptest::prop_assert!(r.stats.spans >= 1, "{:?}", r.stats);
    }
}

/// Evaluates every step's dense output at the sample times inside it, one
/// time at a time and all at once.
struct BothWays {
    times: Vec<f64>,
    next: usize,
    one: Vec<Vec<f64>>,
    many: Vec<Vec<f64>>,
}

impl StepObserver for BothWays {
    fn step(&mut self, _t_old: f64, t_new: f64, y: &[f64], dense: &dyn DenseOutput) -> Flow {
        let n = y.len();
        let start = self.next;
        while self.next < self.times.len() && self.times[self.next] <= t_new * (1.0 + 1e-14) {
            let mut v = vec![0.0; n];
            dense.eval(self.times[self.next], 0..n, &mut v);
            self.one.push(v);
            self.next += 1;
        }
        let ts = &self.times[start..self.next];
        // a range that is not the whole state and not a multiple of four
        let r = 3..n - 5;
        let mut all = vec![0.0; ts.len() * r.len()];
        dense.eval_many(ts, r.clone(), &mut all);
        for (k, block) in all.chunks_exact(r.len()).enumerate() {
            let mut v = self.one[start + k].clone();
            v[r.clone()].copy_from_slice(block);
            self.many.push(v);
        }
        Flow::Continue
    }
}

#[test]
fn the_samples_of_a_span_have_the_same_bits_one_by_one_and_together() {
    // 2,368 states: several blocks of rows, and two chunks of the recorder
    let sc = example(100, 0.85, CoverKind::Paper, 1).unwrap();
    let cl = sc.assemble(15.0).unwrap();
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    let s = SimulationSettings {
        samples: 2001,
        ..SimulationSettings::default()
    };
    let times: Vec<f64> = (1..s.samples)
        .map(|k| s.t_end * k as f64 / (s.samples - 1) as f64)
        .collect();
    let mut obs = BothWays {
        times,
        next: 0,
        one: Vec::new(),
        many: Vec::new(),
    };
    let ode = closed_loop::assembly::LoopOde::new(&cl);
    let st = PiecewiseExp::default()
        .integrate(&ode, 0.0, &z0, s.t_end, &mut obs)
        .unwrap();
    assert!(st.spans >= 1 && obs.one.len() == s.samples - 1);
    let bits =
        |v: &Vec<Vec<f64>>| -> Vec<u64> { v.iter().flatten().map(|x| x.to_bits()).collect() };
    assert_eq!(bits(&obs.one), bits(&obs.many));
    // and the recorder's samples (batches by chunks on the team) are these
    let r = simulate_loop(&cl, &z0, &s, &PiecewiseExp::default()).unwrap();
    let pd = cl.plant_dim();
    for (row, v) in r.plant[1..].iter().zip(&obs.one) {
        let a: Vec<u64> = row.iter().map(|x| x.to_bits()).collect();
        let b: Vec<u64> = v[..pd].iter().map(|x| x.to_bits()).collect();
        assert_eq!(a, b);
    }
}
