//! Criterion benchmarks of `cbdo draw`'s work: the force-directed layout
//! and the SVG of case1354pegase's whole network with its paper cover
//! (issue floor: the whole command under 1 s).
#![allow(missing_docs)] // criterion_group! generates undocumented items

use bench_suite::shipped_grid_texts;
use closed_loop::netplot::{network_svg, NetworkView};
use cover_graph::layout::{layout, LayoutSettings};
use cover_graph::{node_count, CommNetwork, EdgeList, PhysicalNetwork};
use cover_solver::{CoverJob, CoverProblem};
use criterion::{criterion_group, criterion_main, Criterion};

fn draw(c: &mut Criterion) {
    let (p, cm) = shipped_grid_texts("case1354pegase");
    let pl = EdgeList::parse(&p, "physical").unwrap();
    let cl = EdgeList::parse(&cm, "comm").unwrap();
    let n = node_count(&[&pl, &cl], None).unwrap();
    let phys = PhysicalNetwork::from_edges(n, &pl, false).unwrap();
    let comm = CommNetwork::from_edges(n, &cl).unwrap();
    let problem = CoverProblem::new(&phys, &comm).unwrap();
    let sets = CoverJob::default().run(&problem, &|_| {}).unwrap().sets;
    let (pe, ce) = (phys.undirected_edges(), comm.edges());
    let both: Vec<(u32, u32)> = pe.iter().chain(&ce).copied().collect();
    let mut g = c.benchmark_group("draw_case1354pegase");
    g.sample_size(10);
    g.bench_function("layout", |b| {
        b.iter(|| layout(n, &both, &LayoutSettings::default()))
    });
    let pos = layout(n, &both, &LayoutSettings::default());
    let shown = vec![true; n];
    let all: Vec<(usize, &[u32])> = sets.iter().enumerate().map(|(k, s)| (k, &s[..])).collect();
    g.bench_function("svg", |b| {
        b.iter(|| {
            network_svg(&NetworkView {
                positions: &pos,
                shown: &shown,
                physical: &pe,
                comm: &ce,
                sets: &all,
                agent: None,
                title: String::new(),
            })
        })
    });
    g.finish();
}

criterion_group!(benches, draw);
criterion_main!(benches);
