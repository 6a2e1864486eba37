//! `cbdo draw`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;
use closed_loop::netplot::{network, NetworkView};
use cover_graph::layout::{layout, LayoutSettings};
use cover_graph::{CommNetwork, PhysicalNetwork};
use cover_solver::{CoverJob, CoverProblem};

use super::output::Staging;
use super::CliError;

/// An undirected edge `(u, v)`, `u < v`.
type Edge = (u32, u32);

/// Whole-network drawings stay readable up to this many nodes.
pub const DRAW_WHOLE_MAX: usize = closed_loop::design_file::DRAWING_NODES_MAX;

/// Draw the physical and communication networks and the cover sets.
///
/// Both networks share one force-directed layout (deterministic for
/// --seed): edges in both networks are dark, physical-only edges blue,
/// communication-only edges dashed orange; every cover set is a coloured
/// hull around its nodes. The cover is read from --cover (the JSON of
/// `cbdo cover --json`, or any JSON object with "sets") or computed with
/// --strategy.
///
/// --agent I draws one agent's view, the paper's node-13 figure for any
/// node of any grid: agent I (red), its physical neighbours (dark), its
/// cover sets and the communication paths inside them, with D(P_I) against
/// the traditional N in the title. It shows the nodes of its sets, or with
/// --hops K every node within K hops of I in either network (the rest of
/// its sets cut off there). Whole networks are drawn up to 2,000 nodes;
/// beyond that use --agent.
///
/// Examples:
///
///   cbdo draw --physical data/grids/case118.csv --comm data/grids/case118.comm.csv --out case118.svg
///
///   cbdo draw --physical data/grids/case118.csv --comm data/grids/case118.comm.csv --agent 13 --out agent13.png
#[derive(Debug, Args)]
pub struct DrawArgs {
    /// Physical network edge list.
    #[arg(long, value_name = "FILE")]
    physical: PathBuf,
    /// Communication network edge list.
    #[arg(long, value_name = "FILE")]
    comm: PathBuf,
    /// Read physical edges `s,t` as directed.
    #[arg(long)]
    directed: bool,
    /// Node count (default: the largest id in either file + 1).
    #[arg(long, value_name = "N")]
    nodes: Option<usize>,
    /// A cover to draw (JSON with "sets"); default: computed by --strategy.
    #[arg(long, value_name = "COVER.json")]
    cover: Option<PathBuf>,
    /// Cover strategy when no --cover is given: paper or pair-merge.
    #[arg(long, default_value = "paper", value_parser = ["paper", "pair-merge"])]
    strategy: String,
    /// Draw agent I's view.
    #[arg(long, value_name = "I")]
    agent: Option<u32>,
    /// With --agent: every node within K hops of the agent, in [1, 50].
    #[arg(long, value_name = "K", requires = "agent", value_parser = clap::value_parser!(u32).range(1..=50))]
    hops: Option<u32>,
    /// State dimension n of each node, for the title's n·D(P_I), in [1, 1000].
    #[arg(long = "n", value_name = "DIM", default_value_t = 2, value_parser = super::ranges::dimension)]
    n: usize,
    /// Seed of the layout.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output file: .svg, or .png.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// The cover's sets: read from `path` or computed.
fn cover_sets(
    a: &DrawArgs,
    phys: &PhysicalNetwork,
    comm: &CommNetwork,
) -> Result<Vec<Vec<u32>>, CliError> {
    let Some(path) = &a.cover else {
        let problem = CoverProblem::new(phys, comm).map_err(CliError::input)?;
        let job = CoverJob {
            strategy: a.strategy.parse().map_err(CliError::input)?,
            ..Default::default()
        };
        return Ok(job.run(&problem, &|_| {}).map_err(CliError::input)?.sets);
    };
    let where_ = path.display();
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError::input(format!("{where_}: {e}")))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| CliError::input(format!("{where_}: not JSON: {e}")))?;
    let sets: Vec<Vec<u32>> = v
        .get("sets")
        .cloned()
        .ok_or_else(|| CliError::input(format!("{where_}: no key \"sets\"")))
        .and_then(|s| {
            serde_json::from_value(s).map_err(|e| {
                CliError::input(format!("{where_}: \"sets\" must be lists of node ids: {e}"))
            })
        })?;
    let nodes = phys.nodes();
    for (k, s) in sets.iter().enumerate() {
        if let Some(&bad) = s.iter().find(|&&i| i as usize >= nodes) {
            return Err(CliError::input(format!(
                "{where_}: set {k} has node {bad}, but the networks have {nodes} nodes"
            )));
        }
    }
    Ok(sets)
}

/// Nodes within `hops` of `from` over both networks.
fn ball(phys: &PhysicalNetwork, comm: &CommNetwork, from: u32, hops: u32) -> Vec<bool> {
    let mut seen = vec![false; phys.nodes()];
    seen[from as usize] = true;
    let mut frontier = vec![from];
    for _ in 0..hops {
        let mut next = Vec::new();
        for &u in &frontier {
            for &v in phys
                .neighbors(u as usize)
                .iter()
                .chain(comm.neighbors(u as usize))
            {
                if !seen[v as usize] {
                    seen[v as usize] = true;
                    next.push(v);
                }
            }
        }
        frontier = next;
    }
    seen
}

/// Positions for the shown nodes: a layout of their subgraph alone.
pub(crate) fn positions(shown: &[bool], edges: &[(u32, u32)], seed: u64) -> Vec<(f64, f64)> {
    let ids: Vec<u32> = (0..shown.len() as u32)
        .filter(|&i| shown[i as usize])
        .collect();
    let mut local = vec![u32::MAX; shown.len()];
    for (k, &i) in ids.iter().enumerate() {
        local[i as usize] = k as u32;
    }
    let sub: Vec<(u32, u32)> = edges
        .iter()
        .filter(|&&(u, v)| shown[u as usize] && shown[v as usize])
        .map(|&(u, v)| (local[u as usize], local[v as usize]))
        .collect();
    let p = layout(
        ids.len(),
        &sub,
        &LayoutSettings {
            seed,
            ..Default::default()
        },
    );
    let mut out = vec![(0.0, 0.0); shown.len()];
    for (k, &i) in ids.iter().enumerate() {
        out[i as usize] = p[k];
    }
    out
}

pub fn run(a: DrawArgs) -> Result<ExitCode, CliError> {
    let (phys, comm) = super::read_networks(&a.physical, &a.comm, a.nodes, a.directed)?;
    let n_nodes = phys.nodes();
    if !matches!(
        a.out.extension().and_then(|e| e.to_str()),
        Some("svg" | "png")
    ) {
        return Err(CliError::input(format!(
            "--out {}: the drawing is written as .svg or .png",
            a.out.display()
        )));
    }
    if let Some(i) = a.agent.filter(|&i| i as usize >= n_nodes) {
        return Err(CliError::input(format!(
            "--agent {i}: the networks have {n_nodes} nodes (ids 0..{})",
            n_nodes - 1
        )));
    }
    if a.agent.is_none() && n_nodes > DRAW_WHOLE_MAX {
        return Err(CliError::input(format!(
            "the networks have {n_nodes} nodes: whole drawings are readable up to {DRAW_WHOLE_MAX}; \
             draw one agent's view with --agent I (and --hops K)"
        )));
    }
    let sets = cover_sets(&a, &phys, &comm)?;
    let (pe, ce) = (phys.undirected_edges(), comm.edges());
    let both: Vec<(u32, u32)> = pe.iter().chain(&ce).copied().collect();
    let name = a
        .physical
        .file_stem()
        .map_or(String::new(), |s| s.to_string_lossy().into_owned());
    match a.agent {
        None => {
            let shown = vec![true; n_nodes];
            let pos = positions(&shown, &both, a.seed);
            let all: Vec<(usize, &[u32])> =
                sets.iter().enumerate().map(|(k, s)| (k, &s[..])).collect();
            let title = format!(
                "{name}: {n_nodes} nodes, {} physical and {} communication edges, S_pc = {:.3}; {} cover sets",
                pe.len(),
                ce.len(),
                cover_graph::similarity(&phys, &comm),
                sets.len()
            );
            let view = NetworkView {
                positions: &pos,
                shown: &shown,
                physical: &pe,
                comm: &ce,
                sets: &all,
                agent: None,
                title,
            };
            write(&a.out, &view)?;
            say!(
                "wrote {}: {n_nodes} nodes, {} cover sets",
                a.out.display(),
                sets.len()
            );
        }
        Some(i) => agent_view(&a, i, &phys, &comm, &sets, (&pe, &ce, &both))?,
    }
    Ok(ExitCode::SUCCESS)
}

/// `--agent I`.
fn agent_view(
    a: &DrawArgs,
    i: u32,
    phys: &PhysicalNetwork,
    comm: &CommNetwork,
    sets: &[Vec<u32>],
    (pe, ce, both): (&[Edge], &[Edge], &[Edge]),
) -> Result<(), CliError> {
    let n_nodes = phys.nodes();
    let mine: Vec<(usize, &[u32])> = sets
        .iter()
        .enumerate()
        .filter(|(_, s)| s.contains(&i))
        .map(|(k, s)| (k, &s[..]))
        .collect();
    let mut in_sets = vec![false; n_nodes];
    for (_, s) in &mine {
        for &v in *s {
            in_sets[v as usize] = true;
        }
    }
    // MODEL.md §2: D(P_i) counts every set's nodes (with multiplicity)
    let d: usize = mine.iter().map(|(_, s)| s.len()).sum();
    in_sets[i as usize] = true;
    let neighbours: Vec<u32> = phys.neighbors(i as usize).to_vec();
    let shown = match a.hops {
        Some(k) => ball(phys, comm, i, k),
        None => {
            let mut s = in_sets.clone();
            for &v in &neighbours {
                s[v as usize] = true;
            }
            s
        }
    };
    let pos = positions(&shown, both, a.seed);
    let title = format!(
        "agent {i}: D(P_{i}) = {d} estimated nodes ({} states with n = {}) against the traditional N = {n_nodes}; {} cover set(s)",
        a.n * d,
        a.n,
        mine.len()
    );
    let view = NetworkView {
        positions: &pos,
        shown: &shown,
        physical: pe,
        comm: ce,
        sets: &mine,
        agent: Some((i, &neighbours)),
        title,
    };
    write(&a.out, &view)?;
    say!(
        "wrote {}: agent {i}, {} cover set(s), D(P_{i}) = {d} (traditional {n_nodes}), {} nodes drawn",
        a.out.display(),
        mine.len(),
        shown.iter().filter(|&&b| b).count()
    );
    Ok(())
}

/// Writes the drawing whole or not at all.
fn write(out: &Path, view: &NetworkView<'_>) -> Result<(), CliError> {
    let mut files = Staging::files();
    let tmp = files.stage(out.to_path_buf());
    network(&tmp, view).map_err(|e| Staging::failed(out, e.message))?;
    files.commit()
}
