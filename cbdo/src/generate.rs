//! `cbdo generate`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use cover_graph::{random_grid, rewire_communication, similarity, CommNetwork, PhysicalNetwork};

use super::output::Staging;
use super::CliError;

/// Generate a seeded grid-like network pair for experiments.
///
/// Writes PREFIX.csv (a connected physical network with the given mean
/// degree) and PREFIX.comm.csv (a communication network with as many
/// edges, a share of them rewired to nodes at physical distance 2 or 3 so
/// that the similarity S_pc is close to the target; never disconnected).
///
/// Example:
///
///   cbdo generate --nodes 10000 --similarity 0.85 --seed 1 --out-prefix net10k
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Number of nodes, in [1, 10^7].
    #[arg(long, value_name = "N", value_parser = super::ranges::nodes)]
    nodes: usize,
    /// Target network similarity S_pc, in [0, 1].
    #[arg(long, default_value_t = 0.85, value_parser = super::ranges::fraction, allow_negative_numbers = true)]
    similarity: f64,
    /// Mean degree of the physical network (at least 2; the generator
    /// reaches about 22 at most, and warns when it falls short).
    #[arg(long, default_value_t = 3.0, value_parser = super::ranges::bounded_positive, allow_negative_numbers = true)]
    mean_degree: f64,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output prefix: writes PREFIX.csv and PREFIX.comm.csv.
    #[arg(long, value_name = "PREFIX")]
    out_prefix: PathBuf,
}

pub fn run(a: GenerateArgs) -> Result<ExitCode, CliError> {
    if a.nodes < 2 {
        return Err(CliError::input("--nodes must be at least 2"));
    }
    if a.nodes > u32::MAX as usize {
        return Err(CliError::input(format!(
            "--nodes must be at most {} (node ids are 32-bit)",
            u32::MAX
        )));
    }
    if !(0.0..=1.0).contains(&a.similarity) {
        return Err(CliError::input("--similarity must be between 0 and 1"));
    }
    if !(a.mean_degree >= 2.0 && a.mean_degree.is_finite()) {
        return Err(CliError::input(
            "--mean-degree must be at least 2 (the network contains a spanning tree)",
        ));
    }
    let phys = random_grid(a.nodes, a.mean_degree, a.seed);
    let achieved = 2.0 * phys.edges.len() as f64 / a.nodes as f64;
    if achieved < 0.95 * a.mean_degree {
        eprintln!(
            "warning: mean degree {achieved:.2} instead of {}: the generator, which links a node \
             only to nodes at most {} ids away, reached no more on {} nodes",
            a.mean_degree,
            cover_graph::GRID_WINDOW,
            a.nodes
        );
    }
    let comm = rewire_communication(a.nodes, &phys, a.similarity, a.seed.wrapping_add(1));
    let p = PhysicalNetwork::from_edges(a.nodes, &phys, false).map_err(CliError::input)?;
    let c = CommNetwork::from_edges(a.nodes, &comm).map_err(CliError::input)?;
    let s = similarity(&p, &c);
    // appended, not replaced: --out-prefix dir/net.v2 gives dir/net.v2.csv
    let suffixed = |ext: &str| {
        let mut p = a.out_prefix.clone().into_os_string();
        p.push(ext);
        std::path::PathBuf::from(p)
    };
    let (pp, cp) = (suffixed(".csv"), suffixed(".comm.csv"));
    let mut files = Staging::files();
    let head = format!(
        "cbdo generate --nodes {} --similarity {} --mean-degree {} --seed {}",
        a.nodes, a.similarity, a.mean_degree, a.seed
    );
    phys.write(
        files.stage(pp.clone()),
        &[
            &head,
            &format!("physical: nodes={} edges={}", a.nodes, phys.edges.len()),
        ],
    )
    .map_err(|e| Staging::failed(&pp, e))?;
    comm.write(
        files.stage(cp.clone()),
        &[
            &head,
            &format!(
                "communication: nodes={} edges={} S_pc={s:.4}",
                a.nodes,
                comm.edges.len()
            ),
        ],
    )
    .map_err(|e| Staging::failed(&cp, e))?;
    files.commit()?;
    say!(
        "wrote {} ({} edges, mean degree {achieved:.2}) and {} ({} edges), S_pc = {s:.4}",
        pp.display(),
        phys.edges.len(),
        cp.display(),
        comm.edges.len()
    );
    Ok(ExitCode::SUCCESS)
}
