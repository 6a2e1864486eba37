//! `cbdo cover` and `cbdo generate` as a user runs them.

use std::path::Path;

mod common;

use common::{cbdo, grids};

fn tmp(name: &str) -> common::Scratch {
    common::tmp("test", name)
}

/// `cbdo cover ARGS` on a shipped grid, which must succeed: its output
/// (standard output, then standard error) and its JSON (written under a
/// scratch folder named `tag`).
fn cover_on(grid: &str, args: &[&str], tag: &str) -> (String, serde_json::Value) {
    let dir = tmp(tag);
    let out = dir.join("cover.json");
    let st = cbdo()
        .arg("cover")
        .args(args)
        .arg("--physical")
        .arg(grids().join(format!("{grid}.csv")))
        .arg("--comm")
        .arg(grids().join(format!("{grid}.comm.csv")))
        .arg("--json")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let json = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let text =
        String::from_utf8_lossy(&st.stdout).into_owned() + &String::from_utf8_lossy(&st.stderr);
    (text, json)
}

/// `cbdo cover ARGS` on case14, which must be refused as bad input (exit
/// code 2, no panic): its standard error.
fn cover_refused(args: &[&str]) -> String {
    let st = cbdo()
        .arg("cover")
        .args(args)
        .arg("--physical")
        .arg(grids().join("case14.csv"))
        .arg("--comm")
        .arg(grids().join("case14.comm.csv"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr).into_owned();
    assert_eq!(st.status.code(), Some(2), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    err
}

#[test]
fn cover_json_matches_reference_for_case118() {
    let (stdout, got) = cover_on("case118", &[], "c118");
    assert!(
        stdout.contains("max 64 / mean 17.64 / min 4; traditional 236"),
        "{stdout}"
    );
    assert!(stdout.contains("improving Pareto moves: 3"), "{stdout}");
    let want: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(grids().join("case118.cover.json")).unwrap())
            .unwrap();
    for key in [
        "nodes",
        "sets",
        "d",
        "valid",
        "pareto_moves",
        "merge_limit_hit",
    ] {
        assert_eq!(got[key], want[key], "key {key}");
    }
    assert_eq!(got["stats"]["max_dim"], want["stats"]["max_dim"]);
    assert!(
        (got["similarity"].as_f64().unwrap() - want["similarity"].as_f64().unwrap()).abs() < 1e-12
    );
}

#[test]
fn prune_leaves_no_moves() {
    let st = cbdo()
        .args(["cover", "--prune", "--physical"])
        .arg(grids().join("case300.csv"))
        .arg("--comm")
        .arg(grids().join("case300.comm.csv"))
        .output()
        .unwrap();
    assert!(st.status.success());
    let s = String::from_utf8_lossy(&st.stdout);
    assert!(s.contains("improving Pareto moves: 0"), "{s}");
    assert!(s.contains("prune: deleted"), "{s}");
}

#[test]
fn bad_input_gives_file_line_and_exit_code_2() {
    let d = tmp("bad");
    let bad = d.join("bad.csv");
    std::fs::write(&bad, "0,1\n# fine\n1 2 3\n").unwrap();
    let disc = d.join("disc.csv");
    std::fs::write(&disc, "0,1\n2,3\n").unwrap();
    let empty = d.join("empty.csv");
    std::fs::write(&empty, "# no edges\n").unwrap();
    // a stray large id: an error, not four billion nodes allocated
    let stray = d.join("stray.csv");
    std::fs::write(&stray, "0,1\n1,4000000000\n").unwrap();
    let cases: [(&Path, &Path, &str); 5] = [
        (&stray, &stray, "stray.csv: the communication network has 4000000001 nodes but only 2 edge(s)"),
        (&bad, &disc, "bad.csv:3: expected two node ids, found more: '1 2 3'"),
        (&empty, &empty, "no edges and no --nodes: the networks have no nodes"),
        (&disc, &disc, "not connected: it has 2 components (2 node(s) including node 0; 2 node(s) including node 2)"),
        (&disc, &d.join("missing.csv"), "missing.csv"),
    ];
    for (p, c, msg) in cases {
        let st = cbdo()
            .args(["cover", "--physical"])
            .arg(p)
            .arg("--comm")
            .arg(c)
            .output()
            .unwrap();
        assert_eq!(st.status.code(), Some(2));
        let e = String::from_utf8_lossy(&st.stderr);
        assert!(e.starts_with("error: ") && e.contains(msg), "{e}");
        assert!(!e.contains("panicked"), "{e}");
    }
}

#[test]
fn generate_refuses_or_warns_about_what_it_cannot_make() {
    let d = tmp("gen-bad");
    let prefix = d.join("net");
    let run = |args: &[&str]| {
        cbdo()
            .arg("generate")
            .args(args)
            .arg("--out-prefix")
            .arg(&prefix)
            .output()
            .unwrap()
    };
    for (args, msg) in [
        (
            &["--nodes", "5000000000"][..],
            "for '--nodes <N>': must be in [1, 10000000]",
        ),
        (
            &["--nodes", "50", "--mean-degree", "1"][..],
            "--mean-degree must be at least 2",
        ),
        (
            &["--nodes", "50", "--mean-degree", "NaN"][..],
            "for '--mean-degree <MEAN_DEGREE>': must be finite",
        ),
    ] {
        let st = run(args);
        assert_eq!(st.status.code(), Some(2), "{args:?}");
        let e = String::from_utf8_lossy(&st.stderr);
        assert!(e.contains(msg) && !e.contains("panicked"), "{e}");
    }
    // more than the generator reaches: written, with a warning and the
    // mean degree reached
    let st = run(&["--nodes", "5", "--mean-degree", "100"]);
    assert!(st.status.success());
    let e = String::from_utf8_lossy(&st.stderr);
    assert!(
        e.contains("warning: mean degree 2.80 instead of 100"),
        "{e}"
    );
    let o = String::from_utf8_lossy(&st.stdout);
    assert!(o.contains("mean degree 2.80"), "{o}");
}

#[test]
fn generate_then_cover() {
    let d = tmp("gen");
    let prefix = d.join("net");
    let st = cbdo()
        .args([
            "generate",
            "--nodes",
            "500",
            "--similarity",
            "0.7",
            "--seed",
            "3",
            "--out-prefix",
        ])
        .arg(&prefix)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let st = cbdo()
        .args(["cover", "--physical"])
        .arg(d.join("net.csv"))
        .arg("--comm")
        .arg(d.join("net.comm.csv"))
        .output()
        .unwrap();
    assert!(st.status.success());
    let s = String::from_utf8_lossy(&st.stdout);
    assert!(s.contains("500 nodes") && s.contains("valid: yes"), "{s}");
}

#[test]
fn strategies_rank_on_case14_and_exact_proves_its_optimum() {
    let total = |strategy: &str| -> u64 {
        let (stdout, j) = cover_on(
            "case14",
            &["--strategy", strategy],
            &format!("s14-{strategy}"),
        );
        assert_eq!(j["valid"], true);
        if strategy == "exact" {
            assert!(
                stdout.contains("optimal for the total objective (proven)"),
                "{stdout}"
            );
            assert_eq!(j["proven_optimal"], true);
        }
        j["stats"]["total_states"].as_u64().unwrap()
    };
    let (paper, pair, exact) = (total("paper"), total("pair-merge"), total("exact"));
    assert!(exact <= pair && pair <= paper, "{exact} {pair} {paper}");
    assert!(exact < paper);
}

#[test]
fn exact_refuses_networks_beyond_its_reach() {
    let st = cbdo()
        .args(["cover", "--strategy", "exact", "--physical"])
        .arg(grids().join("case118.csv"))
        .arg("--comm")
        .arg(grids().join("case118.comm.csv"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains("at most 64 nodes"), "{err}");
}

#[test]
fn bad_time_limits_are_input_errors_not_panics() {
    for bad in ["0", "-1", "nan", "inf", "1e300"] {
        let err = cover_refused(&["--strategy", "exact", "--time-limit", bad]);
        assert!(
            err.contains("--time-limit must be a positive number"),
            "{bad}: {err}"
        );
        // the value as given, in a line of reasonable length
        assert!(err.lines().all(|l| l.len() < 200), "{bad}: {err}");
    }
}

#[test]
fn mixed_objective_trades_total_for_the_worst_agent() {
    // (total states, worst agent) of pair-merge on case118 for an objective
    let run = |objective: &str| -> (u64, u64) {
        let (_, j) = cover_on(
            "case118",
            &["--strategy", "pair-merge", "--objective", objective],
            &format!("mix-{}", objective.replace(':', "-")),
        );
        assert_eq!(j["valid"], true);
        (
            j["stats"]["total_states"].as_u64().unwrap(),
            j["stats"]["max_dim"].as_u64().unwrap(),
        )
    };
    let (total, max, mix) = (run("total"), run("max"), run("mix:0.8"));
    // the mix lies between the two pure objectives on both axes
    assert!(
        total.0 <= mix.0 && mix.0 <= max.0,
        "{total:?} {mix:?} {max:?}"
    );
    assert!(
        max.1 <= mix.1 && mix.1 <= total.1,
        "{total:?} {mix:?} {max:?}"
    );
    assert!(mix != total && mix != max, "{total:?} {mix:?} {max:?}");
    for bad in ["mix:2", "mix:x", "mix:", "median"] {
        let err = cover_refused(&["--objective", bad]);
        assert!(err.contains("--objective"), "{bad}: {err}");
    }
}

#[test]
fn a_budget_per_agent_is_kept_or_reported() {
    let run = |objective: &str| -> (u64, u64, String) {
        let (out, j) = cover_on(
            "case118",
            &["--strategy", "pair-merge", "--objective", objective],
            &format!("budget-{}", objective.replace(':', "-")),
        );
        assert_eq!(j["valid"], true);
        (
            j["stats"]["total_states"].as_u64().unwrap(),
            j["stats"]["max_dim"].as_u64().unwrap(),
            out,
        )
    };
    let (max_total, max_worst, _) = run("max");
    // the worst-agent objective's own worst agent as the budget: kept, at no
    // more states than that objective spends
    let (total, worst, out) = run(&format!("budget:{max_worst}"));
    assert!(worst <= max_worst, "{out}");
    assert!(total <= max_total, "{total} > {max_total}");
    assert!(
        out.contains(&format!("budget {max_worst} states per agent: kept")),
        "{out}"
    );
    // below the proven lower bound: reported as impossible
    let (_, _, out) = run("budget:10");
    assert!(
        out.contains("NOT kept") && out.contains("no cover can keep it"),
        "{out}"
    );
    // budgets are for pair-merge, and whole positive numbers
    for (strategy, objective) in [
        ("paper", "budget:44"),
        ("pair-merge", "budget:0"),
        ("pair-merge", "budget:4.5"),
    ] {
        let err = cover_refused(&["--strategy", strategy, "--objective", objective]);
        assert!(err.contains("budget"), "{strategy} {objective}: {err}");
    }
}

#[test]
fn restarts_keep_the_budget_at_fewer_states_and_repeat_with_the_seed() {
    let run = |extra: &[&str], tag: &str| -> (u64, u64, serde_json::Value) {
        let mut args = vec!["--strategy", "pair-merge", "--objective", "budget:44"];
        args.extend_from_slice(extra);
        let (out, j) = cover_on("case118", &args, tag);
        assert_eq!(j["valid"], true, "{out}");
        assert!(out.contains("budget 44 states per agent: kept"), "{out}");
        (
            j["stats"]["total_states"].as_u64().unwrap(),
            j["stats"]["max_dim"].as_u64().unwrap(),
            j,
        )
    };
    let (one, _, j1) = run(&[], "restarts-0");
    assert_eq!(j1["strategy"], "pair-merge");
    let (many, worst, j) = run(&["--restarts", "8", "--seed", "3"], "restarts-8");
    assert_eq!(j["strategy"], "multi-start(pair-merge)");
    assert_eq!(
        (j["restarts"].as_u64(), j["seed"].as_u64()),
        (Some(8), Some(3))
    );
    assert!(j1.get("restarts").is_none() && j1.get("seed").is_none());
    assert!(many <= one && worst <= 44, "{many} / {worst} against {one}");
    let (_, _, again) = run(&["--restarts", "8", "--seed", "3"], "restarts-8-again");
    assert_eq!(j["sets"], again["sets"]);
    let err = cover_refused(&["--strategy", "exact", "--restarts", "2"]);
    assert!(err.contains("--restarts"), "{err}");
}
