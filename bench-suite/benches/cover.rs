//! Criterion benchmarks of the paper's cover solver.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use bench_suite::{cover_pipeline, grid_networks, grid_texts, shipped_grid_texts};
use cover_solver::{CoverProblem, CoverStrategy, PaperGreedy};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

fn solve(c: &mut Criterion) {
    let mut g = c.benchmark_group("cover_solve");
    g.sample_size(20);
    for n in [100usize, 1_000, 10_000, 100_000] {
        let (p, cm) = grid_networks(n, 0.85, 1);
        let problem = CoverProblem::new(&p, &cm).unwrap();
        g.bench_with_input(BenchmarkId::from_parameter(n), &problem, |b, pr| {
            b.iter(|| PaperGreedy::default().solve(pr).unwrap())
        });
    }
    g.finish();
}

fn pipeline(c: &mut Criterion) {
    let mut g = c.benchmark_group("cover_pipeline");
    g.sample_size(10);
    for n in [100usize, 1_000, 10_000, 100_000] {
        let (p, cm) = grid_texts(n, 0.85, 1);
        g.bench_with_input(BenchmarkId::from_parameter(n), &(p, cm), |b, (p, cm)| {
            b.iter(|| cover_pipeline(p, cm))
        });
    }
    let (p, cm) = shipped_grid_texts("case1354pegase");
    g.bench_function("case1354pegase", |b| b.iter(|| cover_pipeline(&p, &cm)));
    g.finish();
}

criterion_group!(benches, solve, pipeline);
criterion_main!(benches);
