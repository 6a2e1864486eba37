//! Gap of every strategy to the optimum on small networks: the exact
//! solver on random networks (N = 8 … 30, S_pc ∈ {0.5, 0.7, 0.85, 1.0},
//! 10 seeds each) and on the small shipped grids, for the total and the
//! worst agent; every search has a 20 s budget. Run with
//! `cargo run --release -p cover-solver --example exact_gap [-- 8,12,16]`.

#[path = "../tests/common/mod.rs"]
mod common;

use cover_graph::{random_grid, rewire_communication, CommNetwork, PhysicalNetwork};
use cover_solver::{
    lower_bounds, prune, CoverCost, CoverObjective, CoverProblem, CoverStrategy, Exact,
    ExactSettings, PairMerge, PaperGreedy, PaperGreedySettings,
};

/// The exact solver with a 20 s budget per search.
fn exact(objective: CoverObjective) -> Exact {
    Exact {
        settings: ExactSettings {
            objective,
            time_limit: Some(std::time::Duration::from_secs(20)),
            ..Default::default()
        },
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// (total, max) of paper phase 1, paper, paper + prune and pair-merge with
/// the total, max and mixed objectives, in units of n = 1.
fn strategies(problem: &CoverProblem<'_>) -> Vec<(&'static str, f64, f64)> {
    let comm = problem.communication();
    let c = |cover: &cover_solver::Cover| {
        let k = CoverCost::of(cover, comm, 1);
        (k.total as f64, k.max as f64)
    };
    let p1 = PaperGreedy::new(PaperGreedySettings {
        phase1_only: true,
        ..Default::default()
    })
    .solve(problem)
    .unwrap()
    .cover;
    let p = PaperGreedy::default().solve(problem).unwrap().cover;
    let mut pp = p.clone();
    prune(problem, &mut pp);
    let pm = PairMerge::default().solve(problem).unwrap().cover;
    let pmx = PairMerge::with_objective(CoverObjective::Max)
        .solve(problem)
        .unwrap()
        .cover;
    let pmm = PairMerge::with_objective(CoverObjective::Mix(0.8))
        .solve(problem)
        .unwrap()
        .cover;
    [
        ("paper phase 1", c(&p1)),
        ("paper", c(&p)),
        ("paper + prune", c(&pp)),
        ("pair-merge", c(&pm)),
        ("pair-merge (max)", c(&pmx)),
        ("pair-merge (mix 0.8)", c(&pmm)),
    ]
    .into_iter()
    .map(|(n, (t, m))| (n, t, m))
    .collect()
}

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .nth(1)
        .map(|a| a.split(',').map(|x| x.parse().expect("sizes")).collect())
        .unwrap_or_else(|| vec![8, 12, 16, 20, 25, 30]);
    println!("median gap to the optimum (%, total | worst agent), 10 random networks per row,");
    println!("mean degree 3; 'proven' counts searches that finished within their limits\n");
    println!(
        "| N | S_pc | paper phase 1 | paper | paper + prune | pair-merge (total) | pair-merge (max) | pair-merge (mix 0.8) | bound | proven | exact time [ms] (median / max) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for &nn in &sizes {
        for &s in &[0.5, 0.7, 0.85, 1.0] {
            let mut gaps: Vec<(Vec<f64>, Vec<f64>)> = vec![(vec![], vec![]); 7];
            let mut times = vec![];
            let mut proven = 0;
            for seed in 0..10u64 {
                let pl = random_grid(nn, 3.0, 900 + seed);
                let cl = rewire_communication(nn, &pl, s, 950 + seed);
                let p = PhysicalNetwork::from_edges(nn, &pl, false).unwrap();
                let c = CommNetwork::from_edges(nn, &cl).unwrap();
                let problem = CoverProblem::new(&p, &c).unwrap();
                let et = exact(CoverObjective::Total).search(&problem).unwrap();
                let em = exact(CoverObjective::Max).search(&problem).unwrap();
                times.push((et.seconds + em.seconds) * 1e3);
                if !(et.optimal && em.optimal) {
                    continue;
                }
                proven += 1;
                for (k, (_, t, m)) in strategies(&problem).into_iter().enumerate() {
                    gaps[k].0.push(100.0 * (t / et.value - 1.0));
                    gaps[k].1.push(100.0 * (m / em.value - 1.0));
                }
                let lb = lower_bounds(&problem);
                gaps[6]
                    .0
                    .push(100.0 * (lb.improved_sum as f64 / et.value - 1.0));
                gaps[6]
                    .1
                    .push(100.0 * (lb.improved_max as f64 / em.value - 1.0));
            }
            let cells: Vec<String> = gaps
                .iter_mut()
                .map(|(t, m)| format!("{:.1} \\| {:.1}", median(t), median(m)))
                .collect();
            let tmax = times.iter().copied().fold(0.0, f64::max);
            println!(
                "| {nn} | {s:.2} | {} | {proven}/10 | {:.1} / {:.1} |",
                cells.join(" | "),
                median(&mut times),
                tmax
            );
        }
    }
    println!();
    println!("| grid | objective | optimum | paper | pair-merge | proven | candidates | B&B nodes | time [s] |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for name in &common::GRIDS[..4] {
        let (p, c) = common::load_grid(name);
        let problem = CoverProblem::new(&p, &c).unwrap();
        let st = strategies(&problem);
        for (obj, label) in [
            (CoverObjective::Total, "total"),
            (CoverObjective::Max, "max"),
        ] {
            match exact(obj).search(&problem) {
                Ok(e) => {
                    let pick = |k: usize| if label == "total" { st[k].1 } else { st[k].2 };
                    println!(
                        "| {name} | {label} | {} | {} | {} | {} | {} | {} | {:.2} |",
                        2.0 * e.value,
                        2.0 * pick(1),
                        2.0 * pick(if label == "total" { 3 } else { 4 }),
                        e.optimal,
                        e.candidates,
                        e.nodes_explored,
                        e.seconds
                    );
                }
                Err(err) => println!("| {name} | {label} | {err} | | | | | | |"),
            }
        }
    }
}
