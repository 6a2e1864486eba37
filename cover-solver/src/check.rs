//! Validity (MODEL.md §2), local Pareto-optimality and pruning.

use cover_graph::{cut_nodes, sorted_set_connected, CutScratch, PhysicalNetwork};
use serde::Serialize;

use crate::cover::{in_chunks, intersects, is_subset};
use crate::{Cover, CoverProblem};

/// One way in which a cover is not valid.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "violation", rename_all = "snake_case")]
pub enum Violation {
    /// Condition 1: the node is in no cover set.
    Uncovered {
        /// The node.
        node: u32,
    },
    /// Condition 2: the set does not induce a connected subgraph of the
    /// communication network.
    Disconnected {
        /// The set's id.
        set: usize,
    },
    /// Condition 3: a physical neighbour `j ∈ N_i` is in none of `i`'s sets.
    MissingNeighbor {
        /// The node `i`.
        node: u32,
        /// The neighbour `j` missing from `O(P_i)`.
        neighbor: u32,
    },
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Violation::Uncovered { node } => write!(f, "node {node} is in no cover set"),
            Violation::Disconnected { set } => {
                write!(f, "cover set {set} is not connected in the communication network")
            }
            Violation::MissingNeighbor { node, neighbor } => write!(
                f,
                "node {node} needs its physical neighbour {neighbor}, which none of its sets contains"
            ),
        }
    }
}

/// Every violation of MODEL.md §2's validity conditions, in the order:
/// uncovered nodes, disconnected sets, missing neighbours (each ascending).
/// An empty list means the cover is valid.
///
/// # Complexity
/// `O(sum_i D(P_i) + sum of degrees)`.
///
/// # Example
/// ```
/// use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
/// use cover_solver::{validate, Cover, CoverProblem, Violation};
/// let e = EdgeList { edges: vec![(0, 1), (1, 2)] };
/// let (p, c) = (PhysicalNetwork::from_edges(3, &e, false).unwrap(), CommNetwork::from_edges(3, &e).unwrap());
/// let pr = CoverProblem::new(&p, &c).unwrap();
/// assert!(validate(&pr, &Cover::from_sets(3, vec![vec![0, 1], vec![1, 2]]).unwrap()).is_empty());
/// let bad = Cover::from_sets(3, vec![vec![0, 2], vec![1]]).unwrap();
/// assert!(validate(&pr, &bad).contains(&Violation::Disconnected { set: 0 }));
/// ```
pub fn validate(problem: &CoverProblem<'_>, cover: &Cover) -> Vec<Violation> {
    let (phys, comm) = (problem.physical(), problem.communication());
    let n = problem.nodes();
    let mut out = Vec::new();
    if cover.nodes() != n {
        // a cover of the wrong size: every node beyond it is uncovered
        for i in cover.nodes()..n {
            out.push(Violation::Uncovered { node: i as u32 });
        }
    }
    let n_check = n.min(cover.nodes());
    for i in 0..n_check {
        if cover.memberships(i).is_empty() {
            out.push(Violation::Uncovered { node: i as u32 });
        }
    }
    // conditions 2 and 3 by chunks on the thread pool (the violations
    // joined in order), so that they share the threads with the other
    // checks evenly
    let sets = cover.sets();
    let disconnected = in_chunks(sets.len(), VALIDATE_CHUNK, Vec::new, |work, ids, out| {
        for p in ids {
            // sorted and distinct, as every set of a cover: an id beyond
            // the network would be the last
            let s = &sets[p];
            if s.last().is_some_and(|&v| v as usize >= n)
                || !sorted_set_connected(comm, s, None, work)
            {
                out.push(Violation::Disconnected { set: p });
            }
        }
    });
    // condition 3: `j ∈ O(P_i)` exactly when some set holds both, i.e.
    // `P_i ∩ P_j ≠ ∅` (a few set ids each: one pass over the physical
    // edges, not over every member of every set of every node)
    let missing = in_chunks(
        n_check,
        VALIDATE_CHUNK,
        || (),
        |_, nodes, out| {
            for i in nodes {
                let mine = cover.memberships(i);
                for &j in phys.neighbors(i) {
                    if (j as usize) >= n_check || !intersects(mine, cover.memberships(j as usize)) {
                        out.push(Violation::MissingNeighbor {
                            node: i as u32,
                            neighbor: j,
                        });
                    }
                }
            }
        },
    );
    out.extend(disconnected);
    out.extend(missing);
    out
}

/// Sets or nodes per task of [`validate`].
const VALIDATE_CHUNK: usize = 2048;

/// An improving move of MODEL.md §2: it lowers some `D(P_i)`, raises none
/// and keeps the cover valid.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "move", rename_all = "snake_case")]
pub enum ParetoMove {
    /// (a) delete `node` from cover set `set`.
    DeleteNode {
        /// The set's id.
        set: usize,
        /// The node.
        node: u32,
    },
    /// (b) delete cover set `set`, which is a subset of (or equal to) set
    /// `superset` (the lowest such id).
    DeleteSet {
        /// The set's id.
        set: usize,
        /// The lowest-id other set that contains it.
        superset: usize,
    },
}

/// Whether deleting node `v` from set `p` keeps the cover valid (it always
/// lowers `D` of every member of `p` and raises none). Needs `|O_p| >= 2`.
/// `connected_without` says whether the set stays connected without `v`
/// (asked last, only when everything else allows the deletion).
fn can_delete_node(
    phys: &PhysicalNetwork,
    cover: &Cover,
    p: usize,
    v: u32,
    connected_without: impl FnOnce() -> bool,
) -> bool {
    let s = cover.set(p);
    let vu = v as usize;
    // v must stay covered
    if cover.memberships(vu).len() < 2 {
        return false;
    }
    // v's neighbours that it saw only through p
    for &j in phys.neighbors(vu) {
        if s.binary_search(&j).is_ok() && !cover.share_two_sets(vu, j as usize) {
            return false;
        }
    }
    // members of p that need v and see it only through p (undirected,
    // `v ∈ N_k` is `k ∈ N_v`: the loop above has checked them)
    if phys.is_directed() {
        for &k in s {
            if k != v
                && phys.neighbors(k as usize).binary_search(&v).is_ok()
                && !cover.share_two_sets(k as usize, vu)
            {
                return false;
            }
        }
    }
    connected_without()
}

/// The lowest-id other non-empty set that contains set `p`, if any.
fn superset_of(cover: &Cover, p: usize) -> Option<usize> {
    let s = cover.set(p);
    let &first = s.first()?;
    cover
        .memberships(first as usize)
        .iter()
        .map(|&q| q as usize)
        .find(|&q| q != p && is_subset(s, cover.set(q)))
}

/// Every improving move of kinds (a) and (b) on `cover`, which must be
/// valid: for each set in id order, its node deletions (ascending node,
/// only for sets of at least 2 nodes), then its deletion if it is contained
/// in another set. Each move is judged on `cover` as it is (applying one may
/// invalidate another: [`prune`] applies them one at a time).
///
/// # Complexity
/// `O(sum_p |O_p| (|O_p| + degrees) log)`, i.e. about the total observer
/// dimension.
pub fn pareto_check(problem: &CoverProblem<'_>, cover: &Cover) -> Vec<ParetoMove> {
    // the sets are checked independently: by chunks on the thread pool,
    // each with its own work space, the chunks' moves joined in set order
    in_chunks(
        cover.sets().len(),
        PARETO_CHUNK,
        || (Vec::new(), CutScratch::default()),
        |work, sets, out| {
            for p in sets {
                moves_of_set(problem, cover, p, work, out);
            }
        },
    )
}

/// Sets per task of [`pareto_check`].
const PARETO_CHUNK: usize = 512;

/// The improving moves on set `p`: its node deletions in the set's order,
/// then its deletion if another set contains it.
fn moves_of_set(
    problem: &CoverProblem<'_>,
    cover: &Cover,
    p: usize,
    work: &mut (Vec<u32>, CutScratch),
    out: &mut Vec<ParetoMove>,
) {
    let (phys, comm) = (problem.physical(), problem.communication());
    let s = cover.set(p);
    if s.len() >= 2 {
        // the set's cut nodes, found when a second node asks (most fail
        // the membership tests first; one search answers for all nodes)
        let (mut asked, mut cuts) = (0, None);
        for (k, &v) in s.iter().enumerate() {
            let connected_without = || {
                asked += 1;
                if s.len() <= 3 || asked == 1 {
                    return sorted_set_connected(comm, s, Some(v), &mut work.0);
                }
                match *cuts.get_or_insert_with(|| cut_nodes(comm, s, &mut work.1)) {
                    true => !work.1.is_cut(k),
                    false => sorted_set_connected(comm, s, Some(v), &mut work.0),
                }
            };
            if can_delete_node(phys, cover, p, v, connected_without) {
                out.push(ParetoMove::DeleteNode { set: p, node: v });
            }
        }
    }
    if let Some(q) = superset_of(cover, p) {
        out.push(ParetoMove::DeleteSet {
            set: p,
            superset: q,
        });
    }
}

/// What [`prune`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PruneReport {
    /// Sets deleted (move (b)).
    pub sets_deleted: usize,
    /// Node deletions applied (move (a)).
    pub nodes_deleted: usize,
    /// Passes over the cover.
    pub passes: usize,
}

/// Applies improving moves until none is left: in each pass, every set
/// contained in another is deleted, then node deletions are tried set by
/// set (ascending ids, nodes descending by `D(P_v)`, ties by id) and applied
/// at once when valid. Passes repeat until one changes nothing; empty sets
/// are then dropped (ids renumbered in order). The result is valid (if the
/// input was), has no improving move, and no `D(P_i)` is higher than
/// before.
pub fn prune(problem: &CoverProblem<'_>, cover: &mut Cover) -> PruneReport {
    prune_near(problem, cover, None, None)
}

/// [`prune`], with two options:
/// * `touched`: the cover was pruned and has since changed only at the
///   nodes it marks (every node of a set added, removed or changed): only
///   the sets holding such a node are checked at first, the others would
///   find nothing. The same result as [`prune`], sooner.
/// * `mark`: the nodes of every set the prune changes are marked there.
pub(crate) fn prune_near(
    problem: &CoverProblem<'_>,
    cover: &mut Cover,
    touched: Option<&[bool]>,
    mut mark: Option<&mut [bool]>,
) -> PruneReport {
    let (phys, comm) = (problem.physical(), problem.communication());
    let mut work = Vec::new();
    let mut report = PruneReport::default();
    let mut nodes: Vec<u32> = Vec::new();
    // Both checks of a set read only the sets that share a node with it, so
    // a set is checked again only if one of those changed since its last
    // check (of that kind): the other checks would find what they found
    // before, nothing. `(superset check due, node check due)` per set.
    let mut due: Vec<(bool, bool)> = match touched {
        None => vec![(true, true); cover.sets().len()],
        Some(t) => cover
            .sets()
            .iter()
            .map(|s| {
                let d = s.iter().any(|&v| t[v as usize]);
                (d, d)
            })
            .collect(),
    };
    // a change of a set: every set sharing a node with it is due, and its
    // nodes are marked
    let mut touch = |cover: &Cover, due: &mut [(bool, bool)], set: &[u32]| {
        for &v in set {
            for &q in cover.memberships(v as usize) {
                due[q as usize] = (true, true);
            }
            if let Some(m) = mark.as_deref_mut() {
                m[v as usize] = true;
            }
        }
    };
    loop {
        report.passes += 1;
        let mut changed = false;
        for p in 0..cover.sets().len() {
            if !std::mem::replace(&mut due[p].0, false) {
                continue;
            }
            if superset_of(cover, p).is_some() {
                touch(cover, &mut due, cover.set(p));
                cover.replace_set(p, Vec::new());
                report.sets_deleted += 1;
                changed = true;
            }
        }
        for p in 0..cover.sets().len() {
            if !std::mem::replace(&mut due[p].1, false) || cover.set(p).len() < 2 {
                continue;
            }
            nodes.clear();
            nodes.extend_from_slice(cover.set(p));
            nodes.sort_by_key(|&v| (std::cmp::Reverse(cover.d(v as usize)), v));
            for &v in &nodes {
                let connected_without =
                    || sorted_set_connected(comm, cover.set(p), Some(v), &mut work);
                if cover.set(p).len() >= 2 && can_delete_node(phys, cover, p, v, connected_without)
                {
                    touch(cover, &mut due, cover.set(p));
                    cover.remove_node(p, v);
                    report.nodes_deleted += 1;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    cover.compact();
    report
}
