//! `cbdo draw`: the SVG's structure (every node and set drawn once, every
//! edge told apart, the legend), the agent view against the cover's own
//! numbers, determinism, PNG output and refusals.

use std::collections::BTreeSet;
use std::path::PathBuf;

mod common;

use common::{cbdo, grids};

fn tmp(name: &str) -> common::Scratch {
    common::tmp("draw", name)
}

fn grid_args(grid: &str) -> Vec<String> {
    vec![
        "--physical".into(),
        grids().join(format!("{grid}.csv")).display().to_string(),
        "--comm".into(),
        grids()
            .join(format!("{grid}.comm.csv"))
            .display()
            .to_string(),
    ]
}

/// Runs `cbdo draw` on a grid; the file's content.
fn draw(grid: &str, extra: &[&str], out: &PathBuf) -> String {
    let st = cbdo()
        .arg("draw")
        .args(grid_args(grid))
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    std::fs::read_to_string(out).unwrap_or_default()
}

/// The cover of `cbdo cover --json` on a grid.
fn cover_json(grid: &str, dir: &std::path::Path) -> (PathBuf, serde_json::Value) {
    let path = dir.join("cover.json");
    let st = cbdo()
        .arg("cover")
        .args(grid_args(grid))
        .arg("--json")
        .arg(&path)
        .output()
        .unwrap();
    assert!(st.status.success());
    let v = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    (path, v)
}

/// The values of `attr="..."` on elements of class `class`.
fn ids(svg: &str, class: &str, attr: &str) -> Vec<u32> {
    let tag = format!("class=\"{class}\" {attr}=\"");
    svg.match_indices(&tag)
        .map(|(i, _)| {
            let rest = &svg[i + tag.len()..];
            rest[..rest.find('"').unwrap()].parse().unwrap()
        })
        .collect()
}

fn edges(grid: &str, suffix: &str) -> BTreeSet<(u32, u32)> {
    std::fs::read_to_string(grids().join(format!("{grid}{suffix}")))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let mut it = l.split(',').map(|x| x.trim().parse::<u32>().unwrap());
            let (a, b) = (it.next().unwrap(), it.next().unwrap());
            (a.min(b), a.max(b))
        })
        .collect()
}

#[test]
fn the_whole_drawing_has_every_node_set_and_edge_once_and_a_legend() {
    let d = tmp("whole");
    let (cover_path, cover) = cover_json("case30", &d);
    let svg = draw(
        "case30",
        &["--cover", cover_path.to_str().unwrap()],
        &d.join("case30.svg"),
    );
    let nodes = ids(&svg, "node", "data-node");
    assert_eq!(nodes, (0..30).collect::<Vec<_>>());
    let sets = ids(&svg, "set", "data-set");
    let n_sets = cover["sets"].as_array().unwrap().len();
    assert_eq!(sets, (0..n_sets as u32).collect::<Vec<_>>());
    let (p, c) = (edges("case30", ".csv"), edges("case30", ".comm.csv"));
    let count = |cls: &str| svg.matches(&format!("<line class=\"{cls}\"")).count();
    assert_eq!(count("edge shared"), p.intersection(&c).count());
    assert_eq!(count("edge physical"), p.difference(&c).count());
    assert_eq!(count("edge comm"), c.difference(&p).count());
    assert!(count("edge comm") > 0 && count("edge physical") > 0);
    for entry in [
        "physical and communication edge",
        "physical edge only",
        "communication edge only",
        "cover sets",
    ] {
        assert!(svg.contains(entry), "legend entry {entry}");
    }
    assert!(svg.contains("S_pc = 0.8"));
}

#[test]
fn the_agent_view_draws_its_sets_and_neighbours_and_its_dimension() {
    let d = tmp("agent");
    let (cover_path, cover) = cover_json("case118", &d);
    let svg = draw(
        "case118",
        &["--cover", cover_path.to_str().unwrap(), "--agent", "13"],
        &d.join("a13.svg"),
    );
    let sets: Vec<&Vec<serde_json::Value>> = cover["sets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_array().unwrap())
        .collect();
    let mine: Vec<u32> = (0..sets.len() as u32)
        .filter(|&k| sets[k as usize].iter().any(|v| v == 13))
        .collect();
    assert_eq!(ids(&svg, "set", "data-set"), mine);
    let members: BTreeSet<u32> = mine
        .iter()
        .flat_map(|&k| sets[k as usize].iter().map(|v| v.as_u64().unwrap() as u32))
        .collect();
    let drawn: BTreeSet<u32> = ids(&svg, "node", "data-node").into_iter().collect();
    assert_eq!(drawn, members);
    // D(P_13) as `cbdo cover` counts it, against N
    let d13 = cover["d"][13].as_u64().unwrap();
    assert!(svg.contains(&format!("D(P_13) = {d13} estimated")), "{d13}");
    assert!(svg.contains("traditional N = 118"));
    assert!(svg.contains("agent 13") && svg.contains("its physical neighbours"));
    // with --hops 1: the agent and its neighbours in either network only
    let svg1 = draw(
        "case118",
        &["--agent", "13", "--hops", "1"],
        &d.join("a13h1.svg"),
    );
    let (p, c) = (edges("case118", ".csv"), edges("case118", ".comm.csv"));
    let mut ball: BTreeSet<u32> = p
        .iter()
        .chain(&c)
        .filter(|&&(a, b)| a == 13 || b == 13)
        .map(|&(a, b)| if a == 13 { b } else { a })
        .collect();
    ball.insert(13);
    let drawn1: BTreeSet<u32> = ids(&svg1, "node", "data-node").into_iter().collect();
    assert_eq!(drawn1, ball);
}

#[test]
fn the_layout_is_deterministic_for_a_seed() {
    let d = tmp("seed");
    let a = draw("case39", &["--seed", "4"], &d.join("a.svg"));
    let b = draw("case39", &["--seed", "4"], &d.join("b.svg"));
    let c = draw("case39", &["--seed", "5"], &d.join("c.svg"));
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn a_png_is_written_and_is_not_blank() {
    let d = tmp("png");
    let out = d.join("case14.png");
    draw("case14", &["--strategy", "pair-merge"], &out);
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(bytes.len() > 10_000, "{} bytes", bytes.len());
}

#[test]
fn bad_requests_are_refused_with_a_reason() {
    let d = tmp("bad");
    let refuse = |extra: &[&str], out: &str, want: &str| {
        let st = cbdo()
            .arg("draw")
            .args(grid_args("case14"))
            .args(extra)
            .arg("--out")
            .arg(d.join(out))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&st.stderr);
        assert_eq!(st.status.code(), Some(2), "{err}");
        assert!(err.contains(want), "{err}");
        assert!(!d.join(out).exists());
    };
    refuse(
        &["--agent", "14"],
        "a.svg",
        "--agent 14: the networks have 14 nodes",
    );
    refuse(&[], "a.pdf", "written as .svg or .png");
    let bad = d.join("bad.json");
    std::fs::write(&bad, r#"{"sets": [[0, 1], [2, 99]]}"#).unwrap();
    refuse(
        &["--cover", bad.to_str().unwrap()],
        "b.svg",
        "set 1 has node 99",
    );
    std::fs::write(&bad, r#"{"cover": []}"#).unwrap();
    refuse(
        &["--cover", bad.to_str().unwrap()],
        "c.svg",
        "no key \"sets\"",
    );
    // beyond 2,000 nodes only agent views
    let big = d.join("big.csv");
    let text: String = (0..2500).map(|i| format!("{i},{}\n", i + 1)).collect();
    std::fs::write(&big, text).unwrap();
    let st = cbdo()
        .args(["draw", "--physical"])
        .arg(&big)
        .arg("--comm")
        .arg(&big)
        .arg("--out")
        .arg(d.join("big.svg"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(
        err.contains("2501 nodes") && err.contains("--agent I"),
        "{err}"
    );
}
