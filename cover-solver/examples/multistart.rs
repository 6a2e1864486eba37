//! Pair-merge from several starts (`MultiStart`) on the larger shipped
//! grids: one start against 8, 32 and 128 (seed 0) for every objective,
//! and how the single relabelled starts of the budget objective spread.
//! Run with `cargo run --release -p cover-solver --example multistart`.

use std::time::Instant;

use rayon::prelude::*;

#[path = "../tests/common/mod.rs"]
mod common;

use cover_solver::{
    validate, Cover, CoverObjective, CoverProblem, CoverStrategy, MultiStart, MultiStartSettings,
    PairMerge, PaperGreedy,
};

fn worst(c: &Cover) -> usize {
    c.d_all().iter().copied().max().unwrap_or(0)
}

/// Pair-merge for `objective` from `restarts + 1` starts.
fn multi(objective: CoverObjective, restarts: usize, seed: u64) -> MultiStart<PairMerge> {
    let inner = PairMerge::with_objective(objective);
    let settings = MultiStartSettings {
        restarts,
        seed,
        objective,
    };
    MultiStart::new(inner, settings)
}

/// `f(name, problem, paper's cover, budget = 70 % of the paper's worst
/// agent in nodes)` on every larger grid.
fn each_grid(mut f: impl FnMut(&str, &CoverProblem<'_>, &Cover, usize)) {
    for name in ["case118", "case300", "case1354pegase"] {
        let (p, c) = common::load_grid(name);
        let problem = CoverProblem::new(&p, &c).unwrap();
        let paper = PaperGreedy::default().solve(&problem).unwrap().cover;
        f(name, &problem, &paper, worst(&paper) * 7 / 10);
    }
}

fn main() {
    let threads = rayon::current_num_threads();
    println!("states (n = 2): total / worst agent, wall time on {threads} threads; paper's cover for reference");
    println!();
    println!("| grid | objective | paper | 1 start | 9 starts | 33 starts | 129 starts |");
    println!("|---|---|---|---|---|---|---|");
    each_grid(|name, problem, paper, budget| {
        for (label, objective) in [
            ("total".to_string(), CoverObjective::Total),
            ("mix 0.8".to_string(), CoverObjective::Mix(0.8)),
            ("max".to_string(), CoverObjective::Max),
            (
                format!("budget {}", 2 * budget),
                CoverObjective::Budget(budget),
            ),
        ] {
            let mut row = format!(
                "| {name} | {label} | {} / {} |",
                2 * paper.total(),
                2 * worst(paper)
            );
            for restarts in [0, 8, 32, 128] {
                let t = Instant::now();
                let c = multi(objective, restarts, 0).solve(problem).unwrap().cover;
                let ms = t.elapsed().as_secs_f64() * 1e3;
                assert!(validate(problem, &c).is_empty());
                row += &format!(" {} / {} ({ms:.0} ms) |", 2 * c.total(), 2 * worst(&c));
            }
            println!("{row}");
        }
    });
    println!();
    println!("single relabelled starts of the budget objective (seed 0, starts 1..=200; 1..=50 on case1354pegase)");
    println!();
    println!("| grid | budget [states] | starts within it | and 20 % below the paper's total | min | median | max total within it |");
    println!("|---|---|---|---|---|---|---|");
    each_grid(|name, problem, paper, budget| {
        let starts = if name == "case1354pegase" { 50 } else { 200 };
        let m = multi(CoverObjective::Budget(budget), 0, 0);
        let runs: Vec<(usize, usize)> = (1..=starts)
            .into_par_iter()
            .map(|r| {
                let c = m.start(problem, r).unwrap().cover;
                assert!(validate(problem, &c).is_empty());
                (2 * c.total(), worst(&c))
            })
            .collect();
        let mut totals: Vec<usize> = runs.iter().filter(|r| r.1 <= budget).map(|r| r.0).collect();
        totals.sort_unstable();
        let hit = totals
            .iter()
            .filter(|&&t| (t as f64) <= 0.8 * 2.0 * paper.total() as f64)
            .count();
        println!(
            "| {name} | {} | {} of {starts} | {hit} | {} | {} | {} |",
            2 * budget,
            totals.len(),
            totals[0],
            totals[totals.len() / 2],
            totals[totals.len() - 1]
        );
    });
}
