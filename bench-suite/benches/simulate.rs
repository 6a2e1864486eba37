//! Criterion benchmarks of the closed loop's simulation on the paper's
//! example at theta = 15: the whole 10 s run at 47 nodes, and the set-up
//! of a run at 47 and 1,000 nodes (a horizon of one short step: the
//! Newton solver's block structure and ordering, the first Jacobian and
//! factorisation, the recorder), which every `cbdo simulate` pays once.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use closed_loop::integrate::Bdf;
use closed_loop::scenario::{example, CoverKind};
use closed_loop::simulate::{simulate_loop, SimulationSettings};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

fn whole_run(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulate_10s");
    g.sample_size(20);
    let sc = example(47, 0.85, CoverKind::Paper, 1).unwrap();
    let cl = sc.assemble(15.0).expect("the example assembles");
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    let s = SimulationSettings::default();
    g.bench_function(BenchmarkId::from_parameter(47), |b| {
        b.iter(|| simulate_loop(&cl, &z0, &s, &Bdf::default()).unwrap())
    });
    g.finish();
}

fn set_up(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulate_setup");
    g.sample_size(20);
    for n in [47usize, 1_000] {
        let sc = example(n, 0.85, CoverKind::Paper, 1).unwrap();
        let cl = sc.assemble(15.0).expect("the example assembles");
        let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
        let s = SimulationSettings {
            t_end: 1e-12,
            samples: 2,
            ..Default::default()
        };
        g.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| simulate_loop(&cl, &z0, &s, &Bdf::default()).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, whole_run, set_up);
criterion_main!(benches);
