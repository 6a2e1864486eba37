//! Read a network pair, compare the networks and lay them out.
//!
//! `cargo run -p cover-graph --example networks [PHYSICAL.csv COMM.csv]`
//! (default: the shipped case118 grid).

use cover_graph::layout::{layout, LayoutSettings};
use cover_graph::{network_pair, similarity, EdgeList, NamedList};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/grids/");
    let (pp, cp) = match args.as_slice() {
        [p, c] => (p.clone(), c.clone()),
        _ => (
            format!("{root}case118.csv"),
            format!("{root}case118.comm.csv"),
        ),
    };
    let (pl, cl) = (EdgeList::read(&pp)?, EdgeList::read(&cp)?);
    let pair = network_pair(
        NamedList {
            list: &pl,
            origin: &pp,
        },
        NamedList {
            list: &cl,
            origin: &cp,
        },
        None,
        false,
    )?;
    let (phys, comm) = (&pair.physical, &pair.comm);
    println!(
        "{} nodes; physical {} edges, communication {} edges; S_pc = {:.4}",
        phys.nodes(),
        phys.edge_count(),
        comm.edge_count(),
        similarity(phys, comm)
    );
    // the longest detour: a physical edge whose ends are far apart in the
    // communication network
    let (mut worst, mut at) = (0, (0, 0));
    for (u, v) in phys.undirected_edges() {
        let hops = cover_graph::shortest_path(comm, u, v).map_or(0, |p| p.len() - 1);
        if hops > worst {
            (worst, at) = (hops, (u, v));
        }
    }
    println!(
        "longest detour: physical edge {:?} is {worst} communication hops apart",
        at
    );
    let both: Vec<(u32, u32)> = phys
        .undirected_edges()
        .into_iter()
        .chain(comm.edges())
        .collect();
    let pos = layout(phys.nodes(), &both, &LayoutSettings::default());
    println!(
        "layout: node 0 at ({:.3}, {:.3}) of the unit square",
        pos[0].0, pos[0].1
    );
    Ok(())
}
