//! How often does the paper's Pareto-optimality claim fail?
//!
//! Runs the paper's cover on every shipped grid and on seeded random
//! grid-like networks at several similarities, and counts the improving
//! moves `pareto_check` finds. Run with
//! `cargo run --release -p cover-solver --example pareto_census`.

#[path = "../tests/common/mod.rs"]
mod common;

use cover_graph::{random_grid, rewire_communication, CommNetwork, PhysicalNetwork};
use cover_solver::{
    pareto_check, validate, CoverProblem, CoverStats, CoverStrategy, PaperGreedy, ParetoMove,
};

fn census(p: &PhysicalNetwork, c: &CommNetwork) -> (usize, usize, CoverStats) {
    let problem = CoverProblem::new(p, c).unwrap();
    let sol = PaperGreedy::default().solve(&problem).unwrap();
    assert!(validate(&problem, &sol.cover).is_empty());
    let moves = pareto_check(&problem, &sol.cover);
    let sets = moves
        .iter()
        .filter(|m| matches!(m, ParetoMove::DeleteSet { .. }))
        .count();
    (
        moves.len() - sets,
        sets,
        CoverStats::new(&problem, &sol.cover, 2),
    )
}

fn main() {
    println!("| grid | N | sets | n*D max / mean / min | node deletions | set deletions |");
    println!("|---|---|---|---|---|---|");
    for name in common::GRIDS {
        let (p, c) = common::load_grid(name);
        let n = p.nodes();
        let (dn, ds, s) = census(&p, &c);
        println!(
            "| {name} | {n} | {} | {} / {:.2} / {} | {dn} | {ds} |",
            s.sets_count, s.max_dim, s.mean_dim, s.min_dim
        );
    }
    println!();
    println!(
        "| N | S_pc | instances | with a move | moves per instance (mean) | moves per 1000 nodes |"
    );
    println!("|---|---|---|---|---|---|");
    for n in [50usize, 200, 1000] {
        for s in [0.5, 0.7, 0.85, 1.0] {
            let seeds = 30u64;
            let (mut with, mut total) = (0, 0);
            for seed in 0..seeds {
                let pl = random_grid(n, 3.0, 100 + seed);
                let cl = rewire_communication(n, &pl, s, 200 + seed);
                let p = PhysicalNetwork::from_edges(n, &pl, false).unwrap();
                let c = CommNetwork::from_edges(n, &cl).unwrap();
                let (dn, ds, _) = census(&p, &c);
                with += usize::from(dn + ds > 0);
                total += dn + ds;
            }
            println!(
                "| {n} | {s:.2} | {seeds} | {with} ({:.0} %) | {:.2} | {:.1} |",
                100.0 * with as f64 / seeds as f64,
                total as f64 / seeds as f64,
                1000.0 * total as f64 / (seeds as f64 * n as f64)
            );
        }
    }
}
