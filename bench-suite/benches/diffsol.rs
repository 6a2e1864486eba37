//! The crate's BDF against diffsol's BDF with faer's sparse LU, the Rust
//! ODE library a user would pick instead, on the same closed loop (the
//! paper's example at theta = 15, 10 s, MODEL.md §4–6) at 47 and 1,000
//! nodes.
//!
//! Both get the same right-hand side and the same exact sparse Jacobian
//! (`closed_loop::assembly::LoopOde`; diffsol's is handed its pattern and
//! values, so it neither probes for the sparsity nor colours it), the same
//! tolerances (rtol 1e-8, atol 1e-10) and the same 201 output times. Each
//! case first measures accuracy: the plant trajectory of each integrator
//! against the crate's BDF at rtol 1e-12, atol 1e-14 (largest difference
//! over every sample and state, relative to the largest state). diffsol is
//! timed twice: at the same tolerances, and at the tolerances (divided by a
//! power of 2) at which it is as accurate as the crate's BDF. The errors
//! are printed; either integrator off by more than 1e-5 fails the case.
//!
//! Run with `cargo bench -p bench-suite --bench diffsol`.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use closed_loop::assembly::{ClosedLoop, LoopOde};
use closed_loop::integrate::{Bdf, OdeSystem};
use closed_loop::scenario::{example, CoverKind};
use closed_loop::simulate::{simulate_loop, SimulationSettings};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use diffsol::{
    ConstantOp, FaerContext, FaerSparseLU, FaerSparseMat, FaerVec, Matrix, MatrixCommon,
    NonLinearOp, NonLinearOpJacobian, OdeBuilder, OdeEquations, OdeEquationsRef, OdeSolverMethod,
    OdeSolverStopReason, Op, UnitCallable, Vector, VectorCommon,
};
use faer::sparse::SymbolicSparseColMat;

type M = FaerSparseMat<f64>;
type V = FaerVec<f64>;

const RTOL: f64 = 1e-8;
const ATOL: f64 = 1e-10;
const SAMPLES: usize = 201;

/// The closed loop as diffsol's equations: `z' = f(z)`, no mass matrix.
struct Loop<'a> {
    ode: LoopOde<'a>,
    z0: Vec<f64>,
    sparsity: SymbolicSparseColMat<usize>,
    ctx: FaerContext,
}

struct Rhs<'b, 'a>(&'b Loop<'a>);
struct Init<'b, 'a>(&'b Loop<'a>);

macro_rules! loop_op {
    ($t:ty) => {
        impl Op for $t {
            type T = f64;
            type V = V;
            type M = M;
            type C = FaerContext;
            fn context(&self) -> &FaerContext {
                &self.0.ctx
            }
            fn nstates(&self) -> usize {
                self.0.ode.dim()
            }
            fn nout(&self) -> usize {
                self.0.ode.dim()
            }
            fn nparams(&self) -> usize {
                0
            }
        }
    };
}
loop_op!(Rhs<'_, '_>);
loop_op!(Init<'_, '_>);

impl Op for Loop<'_> {
    type T = f64;
    type V = V;
    type M = M;
    type C = FaerContext;
    fn context(&self) -> &FaerContext {
        &self.ctx
    }
    fn nstates(&self) -> usize {
        self.ode.dim()
    }
    fn nout(&self) -> usize {
        self.ode.dim()
    }
    fn nparams(&self) -> usize {
        0
    }
}

impl NonLinearOp for Rhs<'_, '_> {
    fn call_inplace(&self, x: &V, t: f64, y: &mut V) {
        self.0.ode.rhs(
            t,
            x.inner().col_as_slice(0),
            y.inner_mut().col_as_slice_mut(0),
        );
    }
}

impl NonLinearOpJacobian for Rhs<'_, '_> {
    fn jac_mul_inplace(&self, x: &V, t: f64, v: &V, y: &mut V) {
        // J v from the exact sparse Jacobian (diffsol uses it for its own
        // checks; the Newton matrix comes from `jacobian_inplace`)
        let j = self.jacobian(x, t);
        let (xs, ys) = (v.inner().col_as_slice(0), y.inner_mut().col_as_slice_mut(0));
        ys.fill(0.0);
        let m = &j.inner()[0];
        let (cp, ri, val) = (m.col_ptr(), m.row_idx(), m.val());
        for (c, &xc) in xs.iter().enumerate() {
            for k in cp[c]..cp[c + 1] {
                ys[ri[k]] += val[k] * xc;
            }
        }
    }

    fn jacobian_sparsity(&self) -> Option<SymbolicSparseColMat<usize>> {
        Some(self.0.sparsity.clone())
    }

    fn jacobian_inplace(&self, x: &V, t: f64, y: &mut M) {
        let values = y.inner_mut()[0].val_mut();
        assert_eq!(
            values.len(),
            self.0.sparsity.row_idx().len(),
            "diffsol's Jacobian has the pattern it was given"
        );
        self.0.ode.jacobian(t, x.inner().col_as_slice(0), values);
    }
}

impl ConstantOp for Init<'_, '_> {
    fn call_inplace(&self, _t: f64, y: &mut V) {
        y.inner_mut()
            .col_as_slice_mut(0)
            .copy_from_slice(&self.0.z0);
    }
}

impl<'b, 'a> OdeEquationsRef<'b> for Loop<'a> {
    type Mass = UnitCallable<M>;
    type Rhs = Rhs<'b, 'a>;
    type Root = UnitCallable<M>;
    type Init = Init<'b, 'a>;
    type Out = UnitCallable<M>;
    type Reset = UnitCallable<M>;
}

impl<'a> OdeEquations for Loop<'a> {
    fn rhs(&self) -> Rhs<'_, 'a> {
        Rhs(self)
    }
    fn mass(&self) -> Option<UnitCallable<M>> {
        None
    }
    fn init(&self) -> Init<'_, 'a> {
        Init(self)
    }
    fn set_params(&mut self, _p: &V) {}
    fn get_params(&self, _p: &mut V) {}
}

fn loop_equations<'a>(cl: &'a ClosedLoop, z0: &[f64]) -> Loop<'a> {
    let ode = LoopOde::new(cl);
    let n = ode.dim();
    let (cp, ri) = ode.jacobian_pattern();
    let sparsity = SymbolicSparseColMat::new_checked(n, n, cp.to_vec(), None, ri.to_vec());
    Loop {
        ode,
        z0: z0.to_vec(),
        sparsity,
        ctx: FaerContext::default(),
    }
}

/// diffsol's BDF on the loop: the plant states at the output times, and
/// its steps, linear-solver set-ups (Jacobian and LU) and Newton
/// iterations.
fn diffsol_run(
    cl: &ClosedLoop,
    z0: &[f64],
    times: &[f64],
    rtol: f64,
    atol: f64,
) -> (Vec<Vec<f64>>, [usize; 3]) {
    let problem = OdeBuilder::<M>::new()
        .rtol(rtol)
        .atol([atol])
        .build_from_eqn(loop_equations(cl, z0))
        .expect("diffsol accepts the loop");
    let mut solver = problem
        .bdf::<FaerSparseLU<f64>>()
        .expect("diffsol's BDF starts");
    let t_end = *times.last().expect("output times");
    solver.set_stop_time(t_end).expect("a stop time");
    let np = cl.plant_dim();
    let mut out = vec![z0[..np].to_vec()];
    let mut v = V::zeros(z0.len(), FaerContext::default());
    let mut next = 1;
    loop {
        let reason = solver.step().expect("diffsol steps");
        let t = solver.state().t;
        while next < times.len() && times[next] <= t {
            solver
                .interpolate_inplace(times[next], &mut v)
                .expect("interpolates inside the step");
            out.push(v.inner().col_as_slice(0)[..np].to_vec());
            next += 1;
        }
        if matches!(reason, OdeSolverStopReason::TstopReached) {
            break;
        }
    }
    let st = solver.get_statistics();
    (
        out,
        [
            st.number_of_steps,
            st.number_of_linear_solver_setups,
            st.number_of_nonlinear_solver_iterations,
        ],
    )
}

/// The crate's BDF: the plant states at the output times, and its steps,
/// factorisations and Newton solves.
fn bdf_run(cl: &ClosedLoop, z0: &[f64], bdf: &Bdf) -> (Vec<Vec<f64>>, [usize; 3]) {
    let s = SimulationSettings {
        samples: SAMPLES,
        ..Default::default()
    };
    let r = simulate_loop(cl, z0, &s, bdf).expect("simulates");
    let st = &r.stats;
    (r.plant, [st.steps, st.factorizations, st.solves])
}

/// The largest difference over every sample and state, relative to the
/// largest magnitude of the reference.
fn max_rel_diff(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    assert_eq!(a.len(), b.len(), "the same samples");
    let scale = b.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let d = a
        .iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
        .fold(0.0f64, f64::max);
    d / scale
}

fn bdf_vs_diffsol(c: &mut Criterion) {
    let mut g = c.benchmark_group("bdf_vs_diffsol");
    g.sample_size(10);
    for nodes in [47usize, 1_000] {
        let sc = example(nodes, 0.85, CoverKind::Paper, 1).expect("example builds");
        let cl = sc.assemble(15.0).expect("the example assembles");
        let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
        let t_end = SimulationSettings::default().t_end;
        let times: Vec<f64> = (0..SAMPLES)
            .map(|k| t_end * k as f64 / (SAMPLES - 1) as f64)
            .collect();
        let ours = Bdf::default();
        let tight = Bdf {
            rtol: 1e-12,
            atol: 1e-14,
            ..Bdf::default()
        };
        let reference = bdf_run(&cl, &z0, &tight).0;
        let (run, w_ours) = bdf_run(&cl, &z0, &ours);
        let e_ours = max_rel_diff(&run, &reference);
        let (run, w_peer) = diffsol_run(&cl, &z0, &times, RTOL, ATOL);
        let e_peer = max_rel_diff(&run, &reference);
        // diffsol at the accuracy the crate's BDF reaches: both tolerances
        // divided by the first power of 2 that gets there
        let (scale, e_matched) = (0..8)
            .map(|k| f64::from(1u32 << k))
            .map(|f| {
                let run = diffsol_run(&cl, &z0, &times, RTOL / f, ATOL / f).0;
                (f, max_rel_diff(&run, &reference))
            })
            .find(|&(_, e)| e <= e_ours)
            .expect("diffsol reaches the crate's accuracy at a tighter tolerance");
        eprintln!(
            "{nodes} nodes, {} states, error against rtol 1e-12: crate BDF {e_ours:.2e}, diffsol BDF {e_peer:.2e} (same tolerances), {e_matched:.2e} (tolerances / {scale})",
            cl.dim()
        );
        eprintln!(
            "  work at rtol 1e-8: crate BDF {} steps, {} factorisations, {} Newton solves; diffsol BDF {} steps, {} Jacobian and LU set-ups, {} Newton iterations",
            w_ours[0], w_ours[1], w_ours[2], w_peer[0], w_peer[1], w_peer[2]
        );
        assert!(
            e_ours < 1e-5 && e_peer < 1e-5,
            "both integrators must meet the accuracy the comparison is made at"
        );
        g.bench_function(BenchmarkId::new("crate_bdf", nodes), |b| {
            b.iter(|| bdf_run(&cl, &z0, &ours))
        });
        g.bench_function(BenchmarkId::new("diffsol_bdf", nodes), |b| {
            b.iter(|| diffsol_run(&cl, &z0, &times, RTOL, ATOL))
        });
        g.bench_function(BenchmarkId::new("diffsol_bdf_equal_accuracy", nodes), |b| {
            b.iter(|| diffsol_run(&cl, &z0, &times, RTOL / scale, ATOL / scale))
        });
    }
    g.finish();
}

criterion_group!(benches, bdf_vs_diffsol);
criterion_main!(benches);
