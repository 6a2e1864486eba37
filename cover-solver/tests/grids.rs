//! The paper's cover on the shipped power grids must equal the reference
//! cover of an independent implementation of MODEL.md §3 (`data/grids/*.cover.json`).

mod common;

use common::{data_dir, load_grid, GRIDS};
use cover_graph::similarity;
use cover_solver::{
    lower_bounds, pareto_check, prune, validate, Cover, CoverObjective, CoverProblem, CoverStats,
    CoverStrategy, MultiStart, MultiStartSettings, PairMerge, PaperGreedy,
};
use serde_json::Value;

fn reference(name: &str) -> Value {
    let text = std::fs::read_to_string(data_dir().join(format!("{name}.cover.json"))).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn as_sets(v: &Value) -> Vec<Vec<u32>> {
    serde_json::from_value(v.clone()).unwrap()
}

#[test]
fn paper_cover_matches_reference_on_every_grid() {
    for name in GRIDS {
        matches_reference(name);
    }
}

/// The 25,000-bus synthetic grid (`data/grids/ACTIVSg25k*`): the same
/// comparison, apart from the other grids because the further tests that
/// loop over them (exact covers, restarts) are not made for its size.
#[test]
fn paper_cover_matches_reference_on_activsg25k() {
    matches_reference("ACTIVSg25k");
}

/// Phase 1, the merge log, the sets, `D`, validity, the Pareto moves, the
/// merge-limit hits, the similarity and the statistics against the
/// reference cover of `name`.
fn matches_reference(name: &str) {
    {
        let (p, c) = load_grid(name);
        let problem = CoverProblem::new(&p, &c).unwrap();
        let sol = PaperGreedy::default().solve(&problem).unwrap();
        let r = reference(name);
        assert_eq!(
            sol.info.phase1_sets.as_ref().unwrap(),
            &as_sets(&r["phase1_sets"]),
            "{name}: phase 1 differs"
        );
        let log: Vec<Value> = sol
            .info
            .merges
            .iter()
            .map(|m| serde_json::to_value(m).unwrap())
            .collect();
        assert_eq!(
            &Value::Array(log),
            &r["merge_log"],
            "{name}: merge log differs"
        );
        assert_eq!(
            sol.cover.sets(),
            as_sets(&r["sets"]).as_slice(),
            "{name}: sets differ"
        );
        let d: Vec<usize> = serde_json::from_value(r["d"].clone()).unwrap();
        assert_eq!(sol.cover.d_all(), d.as_slice(), "{name}: d differs");
        assert!(validate(&problem, &sol.cover).is_empty(), "{name}: invalid");
        let moves = serde_json::to_value(pareto_check(&problem, &sol.cover)).unwrap();
        // the same moves; the reference lists every node deletion before the
        // set deletions, ours set by set (`pareto_check`'s documented order)
        let sorted = |v: &Value| {
            let mut m: Vec<String> = v.as_array().unwrap().iter().map(Value::to_string).collect();
            m.sort();
            m
        };
        assert_eq!(
            sorted(&moves),
            sorted(&r["pareto_moves"]),
            "{name}: Pareto moves differ"
        );
        let hits: Vec<u32> = serde_json::from_value(r["merge_limit_hit"].clone()).unwrap();
        assert_eq!(sol.info.merge_limit_hit, hits);
        let sim = r["similarity"].as_f64().unwrap();
        assert!(
            (similarity(&p, &c) - sim).abs() < 1e-12,
            "{name}: similarity"
        );
        let stats = CoverStats::new(&problem, &sol.cover, 2);
        let rs = &r["stats"];
        assert_eq!(
            stats.max_dim as u64,
            rs["max_dim"].as_u64().unwrap(),
            "{name}"
        );
        assert_eq!(
            stats.min_dim as u64,
            rs["min_dim"].as_u64().unwrap(),
            "{name}"
        );
        assert!(
            (stats.mean_dim - rs["mean_dim"].as_f64().unwrap()).abs() < 1e-9,
            "{name}"
        );
        assert_eq!(
            stats.lower_bound_sum as u64,
            rs["lower_bound_sum"].as_u64().unwrap()
        );
        assert_eq!(
            stats.nodes_at_lower_bound as u64,
            rs["nodes_at_lower_bound"].as_u64().unwrap()
        );
        assert!((stats.max_reduction_pct - rs["max_reduction_pct"].as_f64().unwrap()).abs() < 1e-9);
        assert_eq!(
            sol.info.singletons_added as u64,
            rs["singletons_added"].as_u64().unwrap()
        );
        // the whole job (its checks by chunks on the thread pool) reports
        // the same cover, moves and message count
        let job = cover_solver::CoverJob::default()
            .run(&problem, &|_| {})
            .unwrap();
        assert_eq!(job.sets, sol.cover.sets(), "{name}: job's sets");
        assert!(job.valid, "{name}: job's validity");
        assert_eq!(serde_json::to_value(&job.pareto_moves).unwrap(), moves);
        assert_eq!(
            job.messages,
            cover_solver::CoverCost::of(&sol.cover, &c, 2).messages,
            "{name}: messages"
        );
        println!(
            "{name:>15}: N={:5} sets={:4} n*D max/mean/min = {}/{:.2}/{} (traditional {}), lower-bound sum {} vs {} (gap {:.0} %), Pareto moves {}",
            problem.nodes(), stats.sets_count, stats.max_dim, stats.mean_dim, stats.min_dim,
            stats.traditional_dim, stats.lower_bound_sum, stats.sum_d, stats.lower_bound_gap_pct,
            moves.as_array().unwrap().len()
        );
    }
}

#[test]
fn prune_removes_every_move_on_the_grids() {
    for name in GRIDS {
        let (p, c) = load_grid(name);
        let problem = CoverProblem::new(&p, &c).unwrap();
        let mut cover = PaperGreedy::default().solve(&problem).unwrap().cover;
        let before = cover.d_all().to_vec();
        let had = pareto_check(&problem, &cover).len();
        let rep = prune(&problem, &mut cover);
        assert!(validate(&problem, &cover).is_empty(), "{name}");
        assert!(pareto_check(&problem, &cover).is_empty(), "{name}");
        assert!(
            cover.d_all().iter().zip(&before).all(|(a, b)| a <= b),
            "{name}: prune raised a D"
        );
        if had > 0 {
            assert!(rep.nodes_deleted + rep.sets_deleted > 0, "{name}");
            assert!(cover.total() < before.iter().sum::<usize>(), "{name}");
        }
    }
}

/// `f(name, problem, the paper's cover)` on every grid from case118 up.
fn each_larger_grid(mut f: impl FnMut(&str, &CoverProblem<'_>, &Cover)) {
    for name in ["case118", "case300", "case1354pegase"] {
        let (p, c) = load_grid(name);
        let problem = CoverProblem::new(&p, &c).unwrap();
        let paper = PaperGreedy::default().solve(&problem).unwrap().cover;
        f(name, &problem, &paper);
    }
}

/// The largest `D(P_i)`.
fn max(c: &Cover) -> usize {
    c.d_all().iter().copied().max().unwrap()
}

/// `ours` is valid, with total states at least 20 % and the worst agent
/// at least 30 % below the paper's cover.
fn assert_both_targets(name: &str, problem: &CoverProblem<'_>, paper: &Cover, ours: &Cover) {
    assert!(validate(problem, ours).is_empty());
    let (tp, to, mp, mo) = (paper.total(), ours.total(), max(paper), max(ours));
    assert!(
        (to as f64) <= 0.8 * tp as f64 && (mo as f64) <= 0.7 * mp as f64,
        "{name}: {to} / {mo} against the paper's {tp} / {mp}"
    );
    println!(
        "{name}: {to} / {mo} against the paper's {tp} / {mp} ({:+.1} % / {:+.1} %)",
        100.0 * (to as f64 / tp as f64 - 1.0),
        100.0 * (mo as f64 / mp as f64 - 1.0),
    );
}

#[test]
fn pair_merge_beats_the_paper_on_the_larger_grids() {
    // the targets: total states at least 20 % below the paper's (total
    // objective), worst agent at least 30 % below (worst-agent objective)
    each_larger_grid(|name, problem, paper| {
        let ours = PairMerge::default().solve(problem).unwrap().cover;
        let worst = PairMerge::with_objective(CoverObjective::Max)
            .solve(problem)
            .unwrap()
            .cover;
        assert!(validate(problem, &ours).is_empty());
        assert!(validate(problem, &worst).is_empty());
        let (tp, to) = (paper.total(), ours.total());
        assert!(
            (to as f64) <= 0.8 * tp as f64,
            "{name}: total {to} vs paper {tp}"
        );
        let (mp, mo) = (max(paper), max(&worst));
        assert!(
            (mo as f64) <= 0.7 * mp as f64,
            "{name}: worst {mo} vs paper {mp}"
        );
        let lb = lower_bounds(problem);
        assert!(lb.improved_sum <= to && lb.improved_sum >= lb.basic_sum);
        assert!(lb.improved_max <= mo);
        println!(
            "{name}: total {to} vs paper {tp} ({:+.1} %), worst {mo} vs {mp} ({:+.1} %), improved bound {} / {}",
            100.0 * (to as f64 / tp as f64 - 1.0),
            100.0 * (mo as f64 / mp as f64 - 1.0),
            lb.improved_sum,
            lb.improved_max
        );
    });
}

#[test]
fn the_mixed_objective_meets_both_targets_from_one_start() {
    // one cover, one start (its run time is benchmarked, not timed here):
    // the total at least 20 % and the worst agent at least 30 % below the
    // paper's, with mix 0.8
    each_larger_grid(|name, problem, paper| {
        let ours = PairMerge::with_objective(CoverObjective::Mix(0.8))
            .solve(problem)
            .unwrap()
            .cover;
        assert_both_targets(name, problem, paper, &ours);
    });
}

#[test]
fn one_cover_meets_both_targets_on_every_larger_grid() {
    // one cover with total states at least 20 % and the worst agent at
    // least 30 % below the paper's: pair-merge with a budget of 70 % of the
    // paper's worst agent, from 33 starts (seed 0)
    each_larger_grid(|name, problem, paper| {
        let budget = CoverObjective::Budget(max(paper) * 7 / 10);
        let inner = PairMerge::with_objective(budget);
        let settings = MultiStartSettings {
            restarts: 32,
            seed: 0,
            objective: budget,
        };
        let ours = MultiStart::new(inner, settings)
            .solve(problem)
            .unwrap()
            .cover;
        assert_both_targets(name, problem, paper, &ours);
    });
}
