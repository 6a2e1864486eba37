//! Criterion benchmarks of the cover solvers: the paper's greedy at scale,
//! the whole `cbdo cover` pipeline, and every strategy on the shipped grids
//! (side by side, for the run-time ratios of `docs/cover-quality.md`),
//! and pair-merge's budget from several starts.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use bench_suite::{cover_pipeline, grid_networks, grid_texts, shipped_grid_texts};
use cover_graph::{node_count, CommNetwork, EdgeList, PhysicalNetwork};
use cover_solver::{
    CoverObjective, CoverProblem, CoverStrategy, MultiStart, MultiStartSettings, PairMerge,
    PaperGreedy,
};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

/// A shipped grid's networks.
fn shipped_networks(name: &str) -> (PhysicalNetwork, CommNetwork) {
    let (p, cm) = shipped_grid_texts(name);
    let pl = EdgeList::parse(&p, "physical").unwrap();
    let cl = EdgeList::parse(&cm, "comm").unwrap();
    let n = node_count(&[&pl, &cl], None).unwrap();
    (
        PhysicalNetwork::from_edges(n, &pl, false).unwrap(),
        CommNetwork::from_edges(n, &cl).unwrap(),
    )
}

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
    for name in ["case1354pegase", "ACTIVSg25k"] {
        let (p, cm) = shipped_grid_texts(name);
        g.bench_function(name, |b| b.iter(|| cover_pipeline(&p, &cm)));
    }
    g.finish();
}

fn strategies(c: &mut Criterion) {
    let mut g = c.benchmark_group("strategies");
    g.sample_size(30);
    for name in ["case118", "case300", "case1354pegase"] {
        let (phys, comm) = shipped_networks(name);
        let problem = CoverProblem::new(&phys, &comm).unwrap();
        let paper = PaperGreedy::default().solve(&problem).unwrap().cover;
        let budget = paper.d_all().iter().copied().max().unwrap() * 7 / 10;
        g.bench_function(BenchmarkId::new("paper", name), |b| {
            b.iter(|| PaperGreedy::default().solve(&problem).unwrap())
        });
        for (label, objective) in [
            ("pair-merge-total", CoverObjective::Total),
            ("pair-merge-mix0.8", CoverObjective::Mix(0.8)),
            ("pair-merge-max", CoverObjective::Max),
            ("pair-merge-budget", CoverObjective::Budget(budget)),
        ] {
            let s = PairMerge::with_objective(objective);
            g.bench_function(BenchmarkId::new(label, name), |b| {
                b.iter(|| s.solve(&problem).unwrap())
            });
        }
    }
    g.finish();
}

/// Pair-merge with a budget of 70 % of the paper's worst agent from 33
/// starts (seed 0), beside the paper's solver and one start.
fn multistart(c: &mut Criterion) {
    let mut g = c.benchmark_group("multistart");
    g.sample_size(10);
    for name in ["case118", "case300", "case1354pegase"] {
        let (phys, comm) = shipped_networks(name);
        let problem = CoverProblem::new(&phys, &comm).unwrap();
        let paper = PaperGreedy::default().solve(&problem).unwrap().cover;
        let budget = CoverObjective::Budget(paper.d_all().iter().copied().max().unwrap() * 7 / 10);
        let inner = PairMerge::with_objective(budget);
        g.bench_function(BenchmarkId::new("paper", name), |b| {
            b.iter(|| PaperGreedy::default().solve(&problem).unwrap())
        });
        g.bench_function(BenchmarkId::new("budget-1-start", name), |b| {
            b.iter(|| inner.solve(&problem).unwrap())
        });
        let m = MultiStart::new(
            inner.clone(),
            MultiStartSettings {
                restarts: 32,
                seed: 0,
                objective: budget,
            },
        );
        g.bench_function(BenchmarkId::new("budget-33-starts", name), |b| {
            b.iter(|| m.solve(&problem).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, solve, pipeline, strategies, multistart);
criterion_main!(benches);
