//! Times each phase of `cbdo cover`'s work on one pair of edge lists.
use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
use cover_solver::{
    lower_bounds, pareto_check, validate, CoverProblem, CoverStrategy, PaperGreedy,
    PaperGreedySettings,
};
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let t = Instant::now();
    let (pe, ce) = (
        EdgeList::read(&a[0]).unwrap(),
        EdgeList::read(&a[1]).unwrap(),
    );
    let n = pe.max_id().max(ce.max_id()).unwrap() as usize + 1;
    let p = PhysicalNetwork::from_edges(n, &pe, false).unwrap();
    let c = CommNetwork::from_edges(n, &ce).unwrap();
    let problem = CoverProblem::new(&p, &c).unwrap();
    let read = t.elapsed();
    let best = |f: &dyn Fn()| {
        (0..5)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64() * 1e3
            })
            .fold(f64::INFINITY, f64::min)
    };
    let sol = PaperGreedy::default().solve(&problem).unwrap();
    if a.get(2).is_some_and(|x| x == "solve") {
        for _ in 0..50 {
            PaperGreedy::default().solve(&problem).unwrap();
        }
        return;
    }
    println!("read {:.2} ms", read.as_secs_f64() * 1e3);
    println!(
        "solve {:.2} ms",
        best(&|| {
            PaperGreedy::default().solve(&problem).unwrap();
        })
    );
    println!(
        "  of which phase 1 {:.2} ms",
        best(&|| {
            PaperGreedy::new(PaperGreedySettings {
                phase1_only: true,
                ..Default::default()
            })
            .solve(&problem)
            .unwrap();
        })
    );
    println!(
        "validate {:.2} ms",
        best(&|| {
            validate(&problem, &sol.cover);
        })
    );
    println!(
        "lower_bounds {:.2} ms",
        best(&|| {
            lower_bounds(&problem);
        })
    );
    println!(
        "pareto_check {:.2} ms",
        best(&|| {
            pareto_check(&problem, &sol.cover);
        })
    );
}
