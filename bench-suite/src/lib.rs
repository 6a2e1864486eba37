//! Benchmarks and the scaling harness of the cover-based distributed
//! observer.
//!
//! * `cargo bench -p bench-suite` runs the criterion benchmarks (one group
//!   per problem, swept over sizes);
//! * `cargo run --release -p bench-suite --bin scaling -- cover` runs the
//!   scaling harness: the whole cover pipeline (parse, solve, validate,
//!   Pareto check, statistics, JSON) for N = 10^2 ... 10^5 with the growth
//!   exponent fitted on a log-log scale.
//!
//! The problem factories here are shared by the benchmarks and the harness.

use cover_graph::{
    node_count, random_grid, rewire_communication, CommNetwork, EdgeList, PhysicalNetwork,
};
use cover_solver::{pareto_check, validate, CoverProblem, CoverStats, CoverStrategy, PaperGreedy};

/// A seeded grid-like network pair as edge-list text (physical,
/// communication): mean degree 3, similarity `s`.
pub fn grid_texts(nodes: usize, s: f64, seed: u64) -> (String, String) {
    let p = random_grid(nodes, 3.0, seed);
    let c = rewire_communication(nodes, &p, s, seed + 1);
    let text = |l: &EdgeList| {
        let mut b = Vec::new();
        l.write_to(&mut b, &[]).expect("write to memory");
        String::from_utf8(b).expect("ascii")
    };
    (text(&p), text(&c))
}

/// A seeded grid-like network pair (see [`grid_texts`]).
pub fn grid_networks(nodes: usize, s: f64, seed: u64) -> (PhysicalNetwork, CommNetwork) {
    let p = random_grid(nodes, 3.0, seed);
    let c = rewire_communication(nodes, &p, s, seed + 1);
    (
        PhysicalNetwork::from_edges(nodes, &p, false).expect("generated ids are in range"),
        CommNetwork::from_edges(nodes, &c).expect("generator keeps the graph connected"),
    )
}

/// A shipped grid's edge-list texts (physical, communication).
///
/// # Panics
/// If the files are missing from `data/grids`.
pub fn shipped_grid_texts(name: &str) -> (String, String) {
    let d = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/grids");
    let r = |f: String| std::fs::read_to_string(d.join(f)).expect("shipped grid");
    (r(format!("{name}.csv")), r(format!("{name}.comm.csv")))
}

/// An undirected network pair from its edge-list texts (the node count
/// from the largest id).
///
/// # Panics
/// On invalid input (benchmark inputs are valid).
pub fn parse_networks(phys: &str, comm: &str) -> (PhysicalNetwork, CommNetwork) {
    let pl = EdgeList::parse(phys, "physical").expect("valid");
    let cl = EdgeList::parse(comm, "comm").expect("valid");
    let n = node_count(&[&pl, &cl], None).expect("valid");
    (
        PhysicalNetwork::from_edges(n, &pl, false).expect("valid"),
        CommNetwork::from_edges(n, &cl).expect("valid"),
    )
}

/// The whole `cbdo cover` pipeline on edge-list texts: parse, solve with
/// the paper's strategy, validate, Pareto check, statistics, serialise to
/// JSON. Returns the JSON length (so nothing is optimised away).
///
/// # Panics
/// On invalid input or an invalid cover (benchmark inputs are valid).
pub fn cover_pipeline(phys: &str, comm: &str) -> usize {
    let (p, c) = parse_networks(phys, comm);
    let n = p.nodes();
    let problem = CoverProblem::new(&p, &c).expect("valid");
    let sol = PaperGreedy::default().solve(&problem).expect("solves");
    assert!(validate(&problem, &sol.cover).is_empty());
    let moves = pareto_check(&problem, &sol.cover);
    let stats = CoverStats::new(&problem, &sol.cover, 2);
    let json = serde_json::json!({
        "nodes": n, "sets": sol.cover.sets(), "d": sol.cover.d_all(),
        "pareto_moves": moves, "stats": stats,
    });
    serde_json::to_vec(&json).expect("serialises").len()
}
