//! Physical and communication networks.

use crate::{ComponentInfo, EdgeList, GraphError};

/// Above this many nodes, a communication network with fewer than
/// `nodes - 1` edges is refused before anything of the node count's size is
/// allocated ([`GraphError::TooFewEdges`]).
const LARGE_NETWORK: usize = 1 << 20;

/// Compressed sparse rows: the sorted, de-duplicated neighbour list of every
/// node, without self-loops.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Adjacency {
    offsets: Vec<usize>,
    targets: Vec<u32>,
}

impl Adjacency {
    /// Builds rows from `(row, entry)` pairs; repeats and `row == entry`
    /// are dropped. Every id must be below `nodes`.
    pub(crate) fn from_pairs(
        nodes: usize,
        pairs: impl Iterator<Item = (u32, u32)> + Clone,
    ) -> Self {
        // one array of node count's size, not three: `ends[r + 1]` counts
        // row r's entries, its prefix sums give the rows' starts, filling
        // moves each start to its row's end, and compacting writes the
        // rows' new ends there (a fresh page costs more to touch than the
        // work done on it)
        let mut ends = vec![0usize; nodes + 1];
        for (r, e) in pairs.clone() {
            if r != e {
                ends[r as usize + 1] += 1;
            }
        }
        for i in 0..nodes {
            ends[i + 1] += ends[i];
        }
        let mut targets = vec![0u32; ends[nodes]];
        for (r, e) in pairs {
            if r != e {
                targets[ends[r as usize]] = e;
                ends[r as usize] += 1;
            }
        }
        // row i is now `targets[ends[i - 1]..ends[i]]` (from 0 for i = 0):
        // sort and de-duplicate each, compacting in place, its new end in
        // `ends[i]`; then shift the ends up by one to make the offsets
        let (mut start, mut write) = (0, 0);
        for i in 0..nodes {
            let end = ends[i];
            targets[start..end].sort_unstable();
            let mut last = u32::MAX;
            for k in start..end {
                let v = targets[k];
                if v != last {
                    targets[write] = v;
                    write += 1;
                    last = v;
                }
            }
            start = end;
            ends[i] = write;
        }
        ends.rotate_right(1);
        ends[0] = 0;
        targets.truncate(write);
        targets.shrink_to_fit();
        Adjacency {
            offsets: ends,
            targets,
        }
    }

    /// Number of rows (nodes).
    pub fn nodes(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Row `i`: sorted, distinct, never containing `i`.
    #[inline]
    pub fn row(&self, i: usize) -> &[u32] {
        &self.targets[self.offsets[i]..self.offsets[i + 1]]
    }

    /// Total number of entries.
    pub fn entries(&self) -> usize {
        self.targets.len()
    }
}

fn check_range(list: &EdgeList, nodes: usize) -> Result<(), GraphError> {
    if let Some(m) = list.max_id() {
        if m as usize >= nodes {
            return Err(GraphError::NodeOutOfRange {
                id: u64::from(m),
                nodes,
            });
        }
    }
    Ok(())
}

/// The physical network: `N_i`, the nodes whose state enters node `i`'s
/// dynamics (MODEL.md §1). Self-loops are ignored, repeated edges merged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PhysicalNetwork {
    inn: Adjacency,
    directed: bool,
}

impl PhysicalNetwork {
    /// Builds the network from an edge list. Undirected: `s,t` puts each in
    /// the other's `N`. Directed: `s,t` means `s`'s state enters `t`'s
    /// dynamics (`s ∈ N_t`).
    ///
    /// # Errors
    /// [`GraphError::NodeOutOfRange`] if an id is not below `nodes`.
    ///
    /// # Example
    /// ```
    /// use cover_graph::{EdgeList, PhysicalNetwork};
    /// let l = EdgeList { edges: vec![(0, 1), (1, 2)] };
    /// let p = PhysicalNetwork::from_edges(3, &l, true).unwrap();
    /// assert_eq!(p.neighbors(1), &[0]);   // 0 enters 1
    /// assert_eq!(p.neighbors(0), &[] as &[u32]);
    /// ```
    pub fn from_edges(nodes: usize, list: &EdgeList, directed: bool) -> Result<Self, GraphError> {
        check_range(list, nodes)?;
        let e = &list.edges;
        let inn = if directed {
            Adjacency::from_pairs(nodes, e.iter().map(|&(s, t)| (t, s)))
        } else {
            Adjacency::from_pairs(nodes, e.iter().flat_map(|&(s, t)| [(s, t), (t, s)]))
        };
        Ok(PhysicalNetwork { inn, directed })
    }

    /// Builds the (directed) network from the block sparsity of a system
    /// matrix: `blocks` lists the `(i, j)` with `A_ij != 0`, so `j ∈ N_i`.
    /// Diagonal blocks are ignored.
    ///
    /// # Errors
    /// [`GraphError::NodeOutOfRange`] if an index is not below `nodes`.
    pub fn from_block_sparsity(
        nodes: usize,
        blocks: impl IntoIterator<Item = (usize, usize)>,
    ) -> Result<Self, GraphError> {
        let mut edges = Vec::new();
        for (i, j) in blocks {
            let m = i.max(j);
            if m >= nodes {
                return Err(GraphError::NodeOutOfRange {
                    id: m as u64,
                    nodes,
                });
            }
            edges.push((j as u32, i as u32));
        }
        Self::from_edges(nodes, &EdgeList { edges }, true)
    }

    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        self.inn.nodes()
    }

    /// Whether the network was built as directed.
    pub fn is_directed(&self) -> bool {
        self.directed
    }

    /// `N_i`, sorted.
    #[inline]
    pub fn neighbors(&self, i: usize) -> &[u32] {
        self.inn.row(i)
    }

    /// The rows `N_i` as an [`Adjacency`].
    pub fn adjacency(&self) -> &Adjacency {
        &self.inn
    }

    /// Number of distinct edges (directed pairs if directed, unordered pairs
    /// otherwise).
    pub fn edge_count(&self) -> usize {
        if self.directed {
            self.inn.entries()
        } else {
            self.inn.entries() / 2
        }
    }

    /// The distinct undirected pairs `(u, v)`, `u < v`, sorted; a directed
    /// edge counts as its undirected pair.
    pub fn undirected_edges(&self) -> Vec<(u32, u32)> {
        // each pair packed as one u64 (`min << 32 | max`, the same order as
        // the pairs): a sort of integers, four times fewer instructions
        // than one of tuples on a 25,000-node grid
        let mut v: Vec<u64> = (0..self.nodes())
            .flat_map(|i| {
                self.neighbors(i).iter().map(move |&j| {
                    let (a, b) = ((i as u32).min(j), (i as u32).max(j));
                    (u64::from(a) << 32) | u64::from(b)
                })
            })
            .collect();
        v.sort_unstable();
        v.dedup();
        v.into_iter()
            .map(|k| ((k >> 32) as u32, k as u32))
            .collect()
    }
}

/// The communication network: undirected, simple, connected (MODEL.md §1,
/// Assumption 2). `C_i` = [`CommNetwork::neighbors`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CommNetwork {
    adj: Adjacency,
}

impl CommNetwork {
    /// Builds and checks the network. A repeated edge line is the same edge.
    ///
    /// # Errors
    /// [`GraphError::SelfLoop`] naming the nodes with a self-loop,
    /// [`GraphError::Disconnected`] with every component's size and lowest
    /// node, [`GraphError::NodeOutOfRange`]; [`GraphError::TooFewEdges`]
    /// instead of `Disconnected` when there are more than a million nodes
    /// and fewer than `nodes - 1` edges (checked before anything of the
    /// node count's size is made).
    ///
    /// # Example
    /// ```
    /// use cover_graph::{CommNetwork, EdgeList, GraphError};
    /// let ok = CommNetwork::from_edges(3, &EdgeList { edges: vec![(0, 1), (2, 1)] }).unwrap();
    /// assert_eq!(ok.neighbors(1), &[0, 2]);
    /// let e = CommNetwork::from_edges(4, &EdgeList { edges: vec![(0, 1), (2, 3)] }).unwrap_err();
    /// assert!(matches!(e, GraphError::Disconnected { .. }));
    /// ```
    pub fn from_edges(nodes: usize, list: &EdgeList) -> Result<Self, GraphError> {
        check_range(list, nodes)?;
        // too few edges to connect the nodes: below a million nodes the
        // components are found and reported, above it (a stray large id)
        // that report would be as large as the node count
        if nodes > list.edges.len() + 1 && nodes > LARGE_NETWORK {
            return Err(GraphError::TooFewEdges {
                nodes,
                edges: list.edges.len(),
            });
        }
        let mut loops: Vec<u32> = list
            .edges
            .iter()
            .filter(|e| e.0 == e.1)
            .map(|e| e.0)
            .collect();
        if !loops.is_empty() {
            loops.sort_unstable();
            loops.dedup();
            return Err(GraphError::SelfLoop { nodes: loops });
        }
        let adj = Adjacency::from_pairs(
            nodes,
            list.edges.iter().flat_map(|&(s, t)| [(s, t), (t, s)]),
        );
        let comps = components(&adj);
        if comps.len() > 1 {
            return Err(GraphError::Disconnected { components: comps });
        }
        Ok(CommNetwork { adj })
    }

    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        self.adj.nodes()
    }

    /// `C_i`, sorted.
    #[inline]
    pub fn neighbors(&self, i: usize) -> &[u32] {
        self.adj.row(i)
    }

    /// The rows `C_i` as an [`Adjacency`].
    pub fn adjacency(&self) -> &Adjacency {
        &self.adj
    }

    /// Number of distinct undirected edges.
    pub fn edge_count(&self) -> usize {
        self.adj.entries() / 2
    }

    /// The edges `(u, v)`, `u < v`, sorted.
    pub fn edges(&self) -> Vec<(u32, u32)> {
        (0..self.nodes())
            .flat_map(|i| {
                self.neighbors(i)
                    .iter()
                    .filter(move |&&j| j > i as u32)
                    .map(move |&j| (i as u32, j))
            })
            .collect()
    }
}

/// Connected components of an undirected adjacency, largest first, ties by
/// lowest node.
pub(crate) fn components(adj: &Adjacency) -> Vec<ComponentInfo> {
    let n = adj.nodes();
    let mut seen = vec![false; n];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for s in 0..n {
        if seen[s] {
            continue;
        }
        seen[s] = true;
        stack.push(s as u32);
        let mut size = 0;
        while let Some(u) = stack.pop() {
            size += 1;
            for &v in adj.row(u as usize) {
                if !seen[v as usize] {
                    seen[v as usize] = true;
                    stack.push(v);
                }
            }
        }
        out.push(ComponentInfo {
            size,
            representative: s as u32,
        });
    }
    out.sort_by(|a, b| {
        b.size
            .cmp(&a.size)
            .then(a.representative.cmp(&b.representative))
    });
    out
}

/// Network similarity `S_pc = 2 |E_c ∩ E_p| / (|E_c| + |E_p|)` over
/// undirected edge sets (MODEL.md §1); `1` when both are empty.
///
/// # Example
/// ```
/// use cover_graph::{similarity, CommNetwork, EdgeList, PhysicalNetwork};
/// let p = PhysicalNetwork::from_edges(3, &EdgeList { edges: vec![(0, 1), (1, 2)] }, false).unwrap();
/// let c = CommNetwork::from_edges(3, &EdgeList { edges: vec![(0, 1), (0, 2)] }).unwrap();
/// assert!((similarity(&p, &c) - 0.5).abs() < 1e-15);
/// ```
pub fn similarity(phys: &PhysicalNetwork, comm: &CommNetwork) -> f64 {
    if !phys.is_directed() {
        return similarity_of_rows(phys, comm);
    }
    let (ep, ec) = (phys.undirected_edges(), comm.edges());
    share_of_common(common_sorted(&ep, &ec), ep.len() + ec.len())
}

/// How many elements two ascending, distinct lists share.
fn common_sorted<T: Ord>(a: &[T], b: &[T]) -> usize {
    let (mut i, mut j, mut common) = (0, 0, 0usize);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                common += 1;
                i += 1;
                j += 1;
            }
        }
    }
    common
}

/// `2 common / total`, 1 for two empty edge sets.
fn share_of_common(common: usize, total: usize) -> f64 {
    if total == 0 {
        return 1.0;
    }
    2.0 * common as f64 / total as f64
}

/// [`similarity`] of an undirected physical network: both networks' rows
/// are sorted, distinct and symmetric, so each edge `(i, j)`, `i < j`, is
/// row `i`'s part above `i`, and the common edges are a merge of the two
/// rows' parts (no edge list built, nothing sorted).
fn similarity_of_rows(phys: &PhysicalNetwork, comm: &CommNetwork) -> f64 {
    let (mut np, mut nc, mut common) = (0usize, 0usize, 0usize);
    for i in 0..phys.nodes() {
        let above = |row: &[u32]| row.partition_point(|&j| j as usize <= i);
        let (rp, rc) = (phys.neighbors(i), comm.neighbors(i));
        let (rp, rc) = (&rp[above(rp)..], &rc[above(rc)..]);
        np += rp.len();
        nc += rc.len();
        common += common_sorted(rp, rc);
    }
    share_of_common(common, np + nc)
}

/// The node count for a pair of edge lists: the largest id in either + 1,
/// or `requested` if given (which must be large enough).
///
/// # Errors
/// [`GraphError::TooFewNodes`] if `requested` is too small.
pub fn node_count(lists: &[&EdgeList], requested: Option<usize>) -> Result<usize, GraphError> {
    let max = lists.iter().filter_map(|l| l.max_id()).max();
    match (requested, max) {
        (Some(r), Some(m)) if r <= m as usize => Err(GraphError::TooFewNodes {
            requested: r,
            max_id: m,
        }),
        (Some(r), _) => Ok(r),
        (None, Some(m)) => Ok(m as usize + 1),
        (None, None) => Ok(0),
    }
}

/// A physical and a communication network built together from two edge
/// lists ([`network_pair`]), with what a user should be told about them.
#[derive(Debug, Clone)]
pub struct NetworkPair {
    /// The physical network.
    pub physical: PhysicalNetwork,
    /// The communication network.
    pub comm: CommNetwork,
    /// Warnings (e.g. a physical network without edges).
    pub warnings: Vec<String>,
}

/// One edge list and the name its errors carry (its file, say).
#[derive(Debug, Clone, Copy)]
pub struct NamedList<'a> {
    /// The edges.
    pub list: &'a EdgeList,
    /// The origin named in messages.
    pub origin: &'a str,
}

/// Builds the two networks of MODEL.md §1 over a common node count: the
/// largest id of either list + 1, or `nodes`. Every error names the list
/// it comes from.
///
/// # Errors
/// [`GraphError::InList`] for an id beyond `nodes` or a list that does not
/// make a network (a disconnected communication network, say);
/// [`GraphError::TooFewNodes`]; [`GraphError::InList`] naming both lists if
/// there are no nodes at all.
pub fn network_pair(
    physical: NamedList<'_>,
    comm: NamedList<'_>,
    nodes: Option<usize>,
    directed: bool,
) -> Result<NetworkPair, GraphError> {
    let (pl, cl) = (physical.list, comm.list);
    let in_list = |origin: &str, message: String| GraphError::InList {
        origin: origin.to_string(),
        message,
    };
    if let Some(r) = nodes {
        for l in [physical, comm] {
            if let Some(m) = l.list.max_id().filter(|&m| m as usize >= r) {
                let max = r.saturating_sub(1);
                return Err(in_list(
                    l.origin,
                    format!("node id {m} is beyond --nodes {r} (ids are 0-based: at most {max})"),
                ));
            }
        }
    }
    let n = node_count(&[pl, cl], nodes)?;
    if n == 0 {
        let both = format!("{} and {}", physical.origin, comm.origin);
        let msg = "no edges and no --nodes: the networks have no nodes";
        return Err(in_list(&both, msg.to_string()));
    }
    let mut warnings = Vec::new();
    if pl.edges.is_empty() {
        warnings.push(format!(
            "{}: no edges: the physical network has no couplings (every node alone)",
            physical.origin
        ));
    }
    let implied = node_count(&[pl, cl], None).unwrap_or(0);
    let build_comm = || {
        CommNetwork::from_edges(n, cl).map_err(|e| {
            let why = if n > implied {
                format!(
                    " (--nodes {n} adds nodes {implied}..{} that no edge reaches)",
                    n - 1
                )
            } else {
                String::new()
            };
            in_list(comm.origin, format!("{e}{why}"))
        })
    };
    let build_phys = || {
        PhysicalNetwork::from_edges(n, pl, directed)
            .map_err(|e| in_list(physical.origin, e.to_string()))
    };
    // a connected communication network has at least `n - 1` edges: when
    // its list is that long, both networks are built side by side. Else
    // (a stray large id, a large --nodes) the communication network first,
    // which refuses a count its edges cannot connect before the physical
    // one allocates it
    let (comm_net, phys) = if n > cl.edges.len().saturating_add(1) {
        let c = build_comm()?;
        (c, build_phys()?)
    } else {
        let (c, p) = rayon::join(build_comm, build_phys);
        (c?, p?)
    };
    Ok(NetworkPair {
        physical: phys,
        comm: comm_net,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn too_few_edges_for_a_huge_node_count_is_refused_before_allocating() {
        let l = EdgeList {
            edges: vec![(0, 1), (1, 4_000_000_000)],
        };
        let e = CommNetwork::from_edges(4_000_000_001, &l).unwrap_err();
        assert!(
            matches!(
                e,
                GraphError::TooFewEdges {
                    nodes: 4_000_000_001,
                    edges: 2
                }
            ),
            "{e}"
        );
        // below a million nodes the components are reported
        let e = CommNetwork::from_edges(10, &l_small()).unwrap_err();
        assert!(matches!(e, GraphError::Disconnected { .. }), "{e}");
        // enough edges: connected
        assert!(CommNetwork::from_edges(3, &l_small()).is_ok());
    }

    fn l_small() -> EdgeList {
        EdgeList {
            edges: vec![(0, 1), (1, 2)],
        }
    }
}
