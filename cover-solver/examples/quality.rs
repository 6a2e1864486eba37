//! Cover quality of every strategy on the shipped grids and on random
//! networks: total states, worst agent, mean, messages, time, and the
//! lower bounds; the optimum on the grids of at most 40 nodes. Run with
//! `cargo run --release -p cover-solver --example quality` (`-- --baseline`:
//! only the path baseline against pair-merge on the grids).

use std::time::Instant;

#[path = "../tests/common/mod.rs"]
mod common;

use cover_graph::{random_grid, rewire_communication, CommNetwork, PhysicalNetwork};
use cover_solver::{
    lower_bounds, prune, validate, CoverCost, CoverObjective, CoverProblem, CoverStrategy, Exact,
    ExactSettings, PairMerge, PaperGreedy, PaperGreedySettings,
};

struct Row {
    name: &'static str,
    cost: CoverCost,
    mean: f64,
    ms: f64,
}

/// The plainest valid cover, as a baseline: one shortest communication
/// path per requirement pair `{i, j}` (`j ∈ N_i`), a singleton for every
/// node without a pair, then every improving Pareto move (`prune`).
fn path_baseline(problem: &CoverProblem<'_>) -> cover_solver::Cover {
    let n = problem.nodes();
    let mut sets = Vec::new();
    let mut paired = vec![false; n];
    for (i, j) in problem.requirement_pairs() {
        let path = cover_graph::shortest_path(problem.communication(), i, j).unwrap();
        paired[i as usize] = true;
        paired[j as usize] = true;
        sets.push(path);
    }
    sets.extend(
        (0..n as u32)
            .filter(|&i| !paired[i as usize])
            .map(|i| vec![i]),
    );
    let mut cover = cover_solver::Cover::from_sets(n, sets).unwrap();
    prune(problem, &mut cover);
    cover
}

fn run_all(problem: &CoverProblem<'_>) -> Vec<Row> {
    let n = 2;
    let nodes = problem.nodes() as f64;
    let mut rows = Vec::new();
    let mut push = |name, cover: &cover_solver::Cover, ms| {
        assert!(validate(problem, cover).is_empty(), "{name} invalid");
        let cost = CoverCost::of(cover, problem.communication(), n);
        rows.push(Row {
            name,
            mean: cost.total as f64 / nodes,
            cost,
            ms,
        });
    };
    let t = Instant::now();
    let p1 = PaperGreedy::new(PaperGreedySettings {
        phase1_only: true,
        ..Default::default()
    })
    .solve(problem)
    .unwrap();
    push("paper phase 1", &p1.cover, t.elapsed().as_secs_f64() * 1e3);
    let t = Instant::now();
    let p = PaperGreedy::default().solve(problem).unwrap();
    push("paper", &p.cover, t.elapsed().as_secs_f64() * 1e3);
    let t = Instant::now();
    let mut pp = PaperGreedy::default().solve(problem).unwrap().cover;
    prune(problem, &mut pp);
    push("paper + prune", &pp, t.elapsed().as_secs_f64() * 1e3);
    let t = Instant::now();
    let b = path_baseline(problem);
    push(
        "path baseline (+ prune)",
        &b,
        t.elapsed().as_secs_f64() * 1e3,
    );
    for (name, objective) in [
        ("pair-merge (total)", CoverObjective::Total),
        ("pair-merge (max)", CoverObjective::Max),
        ("pair-merge (mix 0.8)", CoverObjective::Mix(0.8)),
    ] {
        let t = Instant::now();
        let s = PairMerge::with_objective(objective).solve(problem).unwrap();
        push(name, &s.cover, t.elapsed().as_secs_f64() * 1e3);
    }
    if problem.nodes() <= 40 {
        for (name, objective) in [
            ("optimum (total)", CoverObjective::Total),
            ("optimum (max)", CoverObjective::Max),
        ] {
            let t = Instant::now();
            let e = Exact {
                settings: ExactSettings {
                    objective,
                    time_limit: Some(std::time::Duration::from_secs(60)),
                    ..Default::default()
                },
            }
            .search(problem)
            .unwrap();
            let label = if e.optimal {
                name
            } else {
                match objective {
                    CoverObjective::Total => "best found in 60 s, not proven (total)",
                    _ => "best found in 60 s, not proven (max)",
                }
            };
            push(label, &e.cover, t.elapsed().as_secs_f64() * 1e3);
        }
    }
    rows
}

/// `--baseline`: the path baseline against pair-merge on the grids.
fn baseline_only() {
    println!("| grid | path baseline: total / worst | pair-merge (total): total / worst | pair-merge (mix 0.8): total / worst |");
    println!("|---|---|---|---|");
    for name in common::GRIDS {
        let (p, c) = common::load_grid(name);
        let problem = CoverProblem::new(&p, &c).unwrap();
        let cost = |cover: &cover_solver::Cover| CoverCost::of(cover, &c, 2);
        let b = cost(&path_baseline(&problem));
        let t = cost(&PairMerge::default().solve(&problem).unwrap().cover);
        let m = cost(
            &PairMerge::with_objective(CoverObjective::Mix(0.8))
                .solve(&problem)
                .unwrap()
                .cover,
        );
        println!(
            "| {name} | {} / {} | {} / {} | {} / {} |",
            b.total, b.max, t.total, t.max, m.total, m.max
        );
    }
}

fn main() {
    if std::env::args().any(|a| a == "--baseline") {
        return baseline_only();
    }
    println!("| grid | strategy | total states | max | mean | messages | time [ms] |");
    println!("|---|---|---|---|---|---|---|");
    for name in common::GRIDS {
        let (p, c) = common::load_grid(name);
        let problem = CoverProblem::new(&p, &c).unwrap();
        for r in run_all(&problem) {
            println!(
                "| {name} | {} | {} | {} | {:.2} | {} | {:.2} |",
                r.name, r.cost.total, r.cost.max, r.mean, r.cost.messages, r.ms
            );
        }
        let lb = lower_bounds(&problem);
        println!(
            "| {name} | lower bound |N_i ∪ {{i}}| / improved | {} / {} | {} / {} | | | |",
            2 * lb.basic_sum,
            2 * lb.improved_sum,
            2 * lb.basic_max,
            2 * lb.improved_max
        );
    }
    println!();
    println!("| N | S_pc | strategy | total states (mean of 10) | max | mean | messages |");
    println!("|---|---|---|---|---|---|---|");
    for &nn in &[200usize, 2000] {
        for &s in &[0.5, 0.7, 0.85, 1.0] {
            let mut acc: Vec<(&str, f64, f64, f64, f64)> = Vec::new();
            let mut lbs = (0.0, 0.0);
            for seed in 0..10u64 {
                let pl = random_grid(nn, 3.0, 500 + seed);
                let cl = rewire_communication(nn, &pl, s, 600 + seed);
                let p = PhysicalNetwork::from_edges(nn, &pl, false).unwrap();
                let c = CommNetwork::from_edges(nn, &cl).unwrap();
                let problem = CoverProblem::new(&p, &c).unwrap();
                for (k, r) in run_all(&problem).into_iter().enumerate() {
                    if acc.len() <= k {
                        acc.push((r.name, 0.0, 0.0, 0.0, 0.0));
                    }
                    acc[k].1 += r.cost.total as f64 / 10.0;
                    acc[k].2 += r.cost.max as f64 / 10.0;
                    acc[k].3 += r.mean / 10.0;
                    acc[k].4 += r.cost.messages as f64 / 10.0;
                }
                let lb = lower_bounds(&problem);
                lbs.0 += 2.0 * lb.improved_sum as f64 / 10.0;
                lbs.1 += 2.0 * lb.improved_max as f64 / 10.0;
            }
            for (name, t, m, me, msg) in acc {
                println!("| {nn} | {s:.2} | {name} | {t:.0} | {m:.1} | {me:.2} | {msg:.0} |");
            }
            println!(
                "| {nn} | {s:.2} | lower bound (improved) | {:.0} | {:.1} | {:.2} | |",
                lbs.0,
                lbs.1,
                lbs.0 / nn as f64
            );
        }
    }
}
