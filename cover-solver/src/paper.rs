//! The paper's coverage algorithm, made deterministic by MODEL.md §3.

use cover_graph::{path_union, BfsScratch};
use serde::Serialize;

use crate::cover::{intersect_into, intersects};
use crate::{Cover, CoverError, CoverProblem, CoverSolution, CoverStrategy, SolveInfo};

/// Settings of [`PaperGreedy`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PaperGreedySettings {
    /// Limit on `|M_i|`, the merge candidates of one node (default 4096).
    /// The first `merge_limit` qualifying subsets in DFS pre-order are kept;
    /// the hit is reported only when a further qualifying subset exists.
    pub merge_limit: usize,
    /// Stop after phase 1 and the singleton fill-in (no merging).
    pub phase1_only: bool,
    /// Keep a copy of the cover after phase 1 in
    /// [`SolveInfo::phase1_sets`] (default `true`). The copy is one
    /// allocation per set (a twentieth of the solve on a 25,000-node
    /// grid): a caller that does not read it can skip it.
    pub record_phase1: bool,
}

impl Default for PaperGreedySettings {
    fn default() -> Self {
        PaperGreedySettings {
            merge_limit: 4096,
            phase1_only: false,
            record_phase1: true,
        }
    }
}

/// One merge applied in phase 2.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct MergeRecord {
    /// The node `i` whose `M_i` held the subset.
    pub node: u32,
    /// The subset `J`, in phase-1 set ids, ascending.
    #[serde(rename = "J")]
    pub subset: Vec<u32>,
    /// The set id that became the union `U`.
    pub into: u32,
    /// `D* = |U|`.
    pub size: usize,
}

/// The paper's greedy cover (MODEL.md §3): phase 1 builds, for each node in
/// the order `(|C_i|, -|N_i|, i)`, one set from the BFS paths to the
/// physical neighbours it does not yet see; uncovered nodes get singletons;
/// phase 2 merges sets around each node (order `(-|C_i|, -|N_i|, i)`) when
/// conditions `c1` and `c2` hold.
///
/// # Complexity
/// Phase 1: one early-stopping BFS per node that needs a set, plus
/// `O(sum_i D(P_i))` for the membership tests. Phase 2: per node, at most
/// `merge_limit + |P_i|` intersections. No `N × N` storage.
///
/// # Example
/// ```
/// use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
/// use cover_solver::{CoverProblem, CoverStrategy, PaperGreedy};
/// // two triangles joined by an edge (the paper's first example, 0-based)
/// let e = EdgeList::parse("0,1\n1,2\n0,2\n3,4\n4,5\n3,5\n2,3\n", "x").unwrap();
/// let p = PhysicalNetwork::from_edges(6, &e, false).unwrap();
/// let c = CommNetwork::from_edges(6, &e).unwrap();
/// let sol = PaperGreedy::default().solve(&CoverProblem::new(&p, &c).unwrap()).unwrap();
/// assert_eq!(sol.cover.sets(), &[vec![0, 1, 2], vec![3, 4, 5], vec![2, 3]]);
/// ```
#[derive(Debug, Clone, Default)]
pub struct PaperGreedy {
    /// The settings.
    pub settings: PaperGreedySettings,
}

impl PaperGreedy {
    /// The strategy with the given settings.
    pub fn new(settings: PaperGreedySettings) -> Self {
        PaperGreedy { settings }
    }
}

impl CoverStrategy for PaperGreedy {
    fn name(&self) -> &str {
        if self.settings.phase1_only {
            "paper-phase1"
        } else {
            "paper"
        }
    }

    fn solve(&self, problem: &CoverProblem<'_>) -> Result<CoverSolution, CoverError> {
        let mut info = SolveInfo::new(self.name());
        let mut cover = phase1(problem, &mut info);
        if self.settings.record_phase1 {
            info.phase1_sets = Some(cover.sets().to_vec());
        }
        if !self.settings.phase1_only {
            phase2(problem, &mut cover, self.settings.merge_limit, &mut info);
        }
        info.merge_limit = self.settings.merge_limit;
        cover.compact();
        Ok(CoverSolution { cover, info })
    }
}

/// The nodes `0..n` in ascending order of `(key(i), i)` (keys are degrees
/// or their complements: small integers). Two stable counting sorts, by
/// the second key and then by the first, give that order in `O(n)`; a
/// comparison sort by a key closure computes two keys per comparison,
/// which made these two orders a third of the solve on a 25,000-node grid.
fn order_by_degrees(n: usize, key: impl Fn(usize) -> (usize, usize)) -> Vec<u32> {
    let keys: Vec<(usize, usize)> = (0..n).map(key).collect();
    let by_second = counting_sort((0..n as u32).collect(), |i| keys[i].1);
    counting_sort(by_second, |i| keys[i].0)
}

/// `items` stably sorted by `key`.
fn counting_sort(items: Vec<u32>, key: impl Fn(usize) -> usize) -> Vec<u32> {
    let bound = items
        .iter()
        .map(|&i| key(i as usize))
        .max()
        .map_or(0, |m| m + 1);
    let mut start = vec![0usize; bound + 1];
    for &i in &items {
        start[key(i as usize) + 1] += 1;
    }
    for k in 0..bound {
        start[k + 1] += start[k];
    }
    let mut out = vec![0u32; items.len()];
    for &i in &items {
        let k = key(i as usize);
        out[start[k]] = i;
        start[k] += 1;
    }
    out
}

/// Phase 1 and the singleton fill-in.
pub(crate) fn phase1(problem: &CoverProblem<'_>, info: &mut SolveInfo) -> Cover {
    let (phys, comm) = (problem.physical(), problem.communication());
    let n = problem.nodes();
    // ascending communication degree, then descending physical degree
    let order = order_by_degrees(n, |i| {
        (comm.neighbors(i).len(), n - phys.neighbors(i).len().min(n))
    });
    let mut cover = Cover::empty(n);
    let mut scratch = BfsScratch::new(n);
    let mut missing = Vec::new();
    let mut path = Vec::new();
    for &i in &order {
        let iu = i as usize;
        // `j` is missing when no set holds both: `P_i ∩ P_j = ∅` (a few
        // set ids each, rather than marking every node of `i`'s sets)
        let mine = cover.memberships(iu);
        missing.clear();
        missing.extend(
            phys.neighbors(iu)
                .iter()
                .copied()
                .filter(|&j| !intersects(mine, cover.memberships(j as usize))),
        );
        if missing.is_empty() {
            continue;
        }
        path_union(comm, i, &missing, &mut scratch, &mut path);
        cover.push_set(path.clone());
    }
    for i in 0..n {
        if cover.memberships(i).is_empty() {
            cover.push_set(vec![i as u32]);
            info.singletons_added += 1;
        }
    }
    cover
}

/// Phase 2: merging (sets are emptied, not removed; ids stay).
pub(crate) fn phase2(
    problem: &CoverProblem<'_>,
    cover: &mut Cover,
    limit: usize,
    info: &mut SolveInfo,
) {
    let (phys, comm) = (problem.physical(), problem.communication());
    let n = problem.nodes();
    // descending communication degree, then descending physical degree
    let order = order_by_degrees(n, |i| {
        (
            n - comm.neighbors(i).len().min(n),
            n - phys.neighbors(i).len().min(n),
        )
    });
    let mut enumerator = SubsetEnumerator::default();
    let mut union = Vec::new();
    let mut live = Vec::new();
    let mut mark = Marks::new(n);
    let mut by_size: Vec<usize> = Vec::new();
    let mut s: Vec<u32> = Vec::new();
    for &i in &order {
        let iu = i as usize;
        if cover.memberships(iu).len() < 2 {
            continue;
        }
        s.clear();
        s.extend_from_slice(cover.memberships(iu));
        let hit = enumerator.enumerate(cover, &s, limit);
        if hit {
            info.merge_limit_hit.push(i);
        }
        // the subsets by size, then lexicographically: the enumeration's
        // pre-order is lexicographic among subsets of one size, so a
        // stable sort by size alone gives that order
        let e = &enumerator;
        by_size.clear();
        by_size.extend(0..e.ends.len());
        by_size.sort_by_key(|&k| e.subset(k).len());
        for &k in &by_size {
            let j = e.subset(k);
            live.clear();
            live.extend(
                j.iter()
                    .copied()
                    .filter(|&p| !cover.set(p as usize).is_empty()),
            );
            if live.len() < 2 {
                continue;
            }
            let check = check_merge_marked(cover, i, &live, &mut union, &mut mark);
            if !(check.c1 && check.c2) {
                continue;
            }
            union.sort_unstable();
            let into = live[0];
            for &p in &live[1..] {
                cover.replace_set(p as usize, Vec::new());
            }
            cover.replace_set(into as usize, union.clone());
            info.merges.push(MergeRecord {
                node: i,
                subset: j.to_vec(),
                into,
                size: union.len(),
            });
        }
    }
}

/// Node marks with a stamp per use, so that nothing is reset between uses.
struct Marks {
    mark: Vec<u32>,
    stamp: u32,
}

impl Marks {
    fn new(n: usize) -> Self {
        Marks {
            mark: vec![0; n],
            stamp: 0,
        }
    }

    /// A new, empty marking.
    fn next(&mut self) -> u32 {
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.mark.fill(0);
            self.stamp = 1;
        }
        self.stamp
    }
}

/// The merge check of MODEL.md §3 with the union collected by marks (in no order: `c1`
/// and `c2` do not depend on it) instead of a sort; sorting `union` gives
/// the sorted union of the tests' `check_merge`.
fn check_merge_marked(
    cover: &Cover,
    i: u32,
    live: &[u32],
    union: &mut Vec<u32>,
    marks: &mut Marks,
) -> MergeCheck {
    let g = marks.next();
    union.clear();
    for &p in live {
        for &v in cover.set(p as usize) {
            if marks.mark[v as usize] != g {
                marks.mark[v as usize] = g;
                union.push(v);
            }
        }
    }
    merge_conditions(cover, i, union)
}

/// The outcome of conditions `c1` and `c2` for merging the (non-empty)
/// sets `live` around node `i`; the union is left in `union`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct MergeCheck {
    pub c1: bool,
    pub c2: bool,
}

/// Evaluates MODEL.md §3 phase 2 step 2 for the sets `live` (all non-empty)
/// on the cover as it is: `U` = their union, `D* = |U|`,
/// `c1`: `D* - D(P_l) <= D(P_i) - D*` for every `l ∈ U`, `l ≠ i`;
/// `c2`: `D*^2 <= sum_{l ∈ U} D(P_l)`.
///
/// (Phase 2 uses [`check_merge_marked`], which gives the same conditions
/// without sorting; this sorted form is the tests' reference.)
#[cfg(test)]
pub(crate) fn check_merge(cover: &Cover, i: u32, live: &[u32], union: &mut Vec<u32>) -> MergeCheck {
    union.clear();
    for &p in live {
        union.extend_from_slice(cover.set(p as usize));
    }
    union.sort_unstable();
    union.dedup();
    merge_conditions(cover, i, union)
}

/// `c1` and `c2` for the union `union` (distinct nodes, any order).
fn merge_conditions(cover: &Cover, i: u32, union: &[u32]) -> MergeCheck {
    let dstar = union.len() as i64;
    let di = cover.d(i as usize) as i64;
    let c1 = union
        .iter()
        .filter(|&&l| l != i)
        .all(|&l| dstar - cover.d(l as usize) as i64 <= di - dstar);
    let sum: i64 = union.iter().map(|&l| cover.d(l as usize) as i64).sum();
    MergeCheck {
        c1,
        c2: dstar * dstar <= sum,
    }
}

/// Depth-first enumeration of `M_i` with intersection pruning.
#[derive(Default)]
struct SubsetEnumerator {
    /// the subsets found, one after the other
    flat: Vec<u32>,
    /// where each subset of `flat` ends
    ends: Vec<usize>,
    stack: Vec<Vec<u32>>,
    prefix: Vec<u32>,
}

impl SubsetEnumerator {
    /// Subset `k` found.
    fn subset(&self, k: usize) -> &[u32] {
        let start = if k == 0 { 0 } else { self.ends[k - 1] };
        &self.flat[start..self.ends[k]]
    }

    /// The subsets found, in order.
    #[cfg(test)]
    fn found(&self) -> Vec<Vec<u32>> {
        (0..self.ends.len())
            .map(|k| self.subset(k).to_vec())
            .collect()
    }

    /// Finds the first `limit` qualifying subsets of `s` (ascending ids)
    /// in pre-order; returns whether a further one exists.
    fn enumerate(&mut self, cover: &Cover, s: &[u32], limit: usize) -> bool {
        self.flat.clear();
        self.ends.clear();
        self.prefix.clear();
        if self.stack.len() < s.len() + 1 {
            self.stack.resize(s.len() + 1, Vec::new());
        }
        for a in 0..s.len() {
            let base = cover.set(s[a] as usize);
            if base.len() < 2 {
                continue;
            }
            self.stack[0].clear();
            self.stack[0].extend_from_slice(base);
            self.prefix.push(s[a]);
            let hit = self.extend(cover, s, a + 1, 0, limit);
            self.prefix.pop();
            if hit {
                return true;
            }
        }
        false
    }

    fn extend(
        &mut self,
        cover: &Cover,
        s: &[u32],
        from: usize,
        depth: usize,
        limit: usize,
    ) -> bool {
        for b in from..s.len() {
            let (lo, hi) = self.stack.split_at_mut(depth + 1);
            intersect_into(&lo[depth], cover.set(s[b] as usize), &mut hi[0]);
            if hi[0].len() < 2 {
                continue;
            }
            if self.ends.len() == limit {
                return true;
            }
            self.prefix.push(s[b]);
            self.flat.extend_from_slice(&self.prefix);
            self.ends.push(self.flat.len());
            let hit = self.extend(cover, s, b + 1, depth + 1, limit);
            self.prefix.pop();
            if hit {
                return true;
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};

    fn path(n: u32) -> EdgeList {
        EdgeList {
            edges: (1..n).map(|k| (k - 1, k)).collect(),
        }
    }

    #[test]
    fn merge_passing_both_conditions() {
        // sets {0,1,2} and {1,2,3} around node 1: U = {0,1,2,3}, D* = 4,
        // D(P_1) = 6: c1 needs 4 - D(P_l) <= 2 (D = 3, 6, 3 -> ok),
        // c2: 16 <= 3 + 6 + 6 + 3 = 18.
        let c = Cover::from_sets(4, vec![vec![0, 1, 2], vec![1, 2, 3]]).unwrap();
        let mut u = Vec::new();
        assert_eq!(
            check_merge(&c, 1, &[0, 1], &mut u),
            MergeCheck { c1: true, c2: true }
        );
        assert_eq!(u, vec![0, 1, 2, 3]);
        // and phase 2 applies it
        let e = path(4);
        let (p, g) = (
            PhysicalNetwork::from_edges(4, &e, false).unwrap(),
            CommNetwork::from_edges(4, &e).unwrap(),
        );
        let problem = CoverProblem::new(&p, &g).unwrap();
        let mut cover = c.clone();
        let mut info = SolveInfo::new("t");
        phase2(&problem, &mut cover, 4096, &mut info);
        cover.compact();
        assert_eq!(cover.sets(), &[vec![0, 1, 2, 3]]);
        assert_eq!(
            info.merges,
            vec![MergeRecord {
                node: 1,
                subset: vec![0, 1],
                into: 0,
                size: 4
            }]
        );
    }

    #[test]
    fn merge_failing_c2_only() {
        // {0,1,2,3} and {2,3,4,5} around node 2: D* = 6, D(P_2) = 8:
        // c1: 6 - 4 <= 2 holds for 0,1,4,5 and 6 - 8 <= 2 for 3;
        // c2: 36 <= 4 + 4 + 8 + 8 + 4 + 4 = 32 fails.
        let c = Cover::from_sets(6, vec![vec![0, 1, 2, 3], vec![2, 3, 4, 5]]).unwrap();
        let mut u = Vec::new();
        assert_eq!(
            check_merge(&c, 2, &[0, 1], &mut u),
            MergeCheck {
                c1: true,
                c2: false
            }
        );
    }

    #[test]
    fn merge_failing_c1_only() {
        // {0,1,2} and {1,2,3,4,5} around node 1, with {3,...,8} raising the
        // D of 3, 4, 5: D* = 6, D(P_1) = 8, so c1 needs 6 - D(P_l) <= 2, and
        // node 0 has D = 3: fails; c2: 36 <= 3 + 8 + 8 + 11 + 11 + 11 = 52.
        let c = Cover::from_sets(
            9,
            vec![vec![0, 1, 2], vec![1, 2, 3, 4, 5], vec![3, 4, 5, 6, 7, 8]],
        )
        .unwrap();
        let mut u = Vec::new();
        assert_eq!(
            check_merge(&c, 1, &[0, 1], &mut u),
            MergeCheck {
                c1: false,
                c2: true
            }
        );
        // phase 2 around node 1 must then leave the sets alone
        let e = path(9);
        let (p, g) = (
            PhysicalNetwork::from_edges(9, &e, false).unwrap(),
            CommNetwork::from_edges(9, &e).unwrap(),
        );
        let problem = CoverProblem::new(&p, &g).unwrap();
        let mut cover = c.clone();
        let mut info = SolveInfo::new("t");
        phase2(&problem, &mut cover, 4096, &mut info);
        assert!(info.merges.iter().all(|m| m.node != 1), "{:?}", info.merges);
    }

    #[test]
    fn enumeration_is_preorder_with_pruning_and_limit() {
        // sets 0..3 all share {0, 1}; set 3 shares only node 0 with the rest.
        let c = Cover::from_sets(
            6,
            vec![vec![0, 1, 2], vec![0, 1, 3], vec![0, 1, 4], vec![0, 5]],
        )
        .unwrap();
        let mut e = SubsetEnumerator::default();
        assert!(!e.enumerate(&c, &[0, 1, 2, 3], 4096));
        assert_eq!(
            e.found(),
            vec![vec![0, 1], vec![0, 1, 2], vec![0, 2], vec![1, 2]]
        );
        // limit 3: the fourth qualifying subset exists, so the hit counts
        assert!(e.enumerate(&c, &[0, 1, 2, 3], 3));
        assert_eq!(e.found(), vec![vec![0, 1], vec![0, 1, 2], vec![0, 2]]);
        // limit 4 keeps all four: no further one, no hit
        assert!(!e.enumerate(&c, &[0, 1, 2, 3], 4));
    }

    #[test]
    fn nodes_without_physical_neighbours_get_counted_singletons() {
        // physical 0-1 only: phase 1 covers {0, 1}; nodes 2 and 3 (on the
        // communication path, no physical neighbour) get one singleton each
        let phys = PhysicalNetwork::from_edges(
            4,
            &EdgeList {
                edges: vec![(0, 1)],
            },
            false,
        )
        .unwrap();
        let comm = CommNetwork::from_edges(4, &path(4)).unwrap();
        let problem = CoverProblem::new(&phys, &comm).unwrap();
        let mut info = SolveInfo::new("t");
        let cover = phase1(&problem, &mut info);
        assert_eq!(info.singletons_added, 2);
        assert_eq!(cover.sets(), &[vec![0, 1], vec![2], vec![3]]);
    }

    #[test]
    fn the_copy_after_phase_1_is_kept_only_when_asked() {
        let e = path(6);
        let (p, g) = (
            PhysicalNetwork::from_edges(6, &e, false).unwrap(),
            CommNetwork::from_edges(6, &e).unwrap(),
        );
        let problem = CoverProblem::new(&p, &g).unwrap();
        let kept = PaperGreedy::default().solve(&problem).unwrap();
        let skipped = PaperGreedy::new(PaperGreedySettings {
            record_phase1: false,
            ..Default::default()
        })
        .solve(&problem)
        .unwrap();
        assert_eq!(kept.cover, skipped.cover);
        assert_eq!(kept.info.merges, skipped.info.merges);
        assert!(kept.info.phase1_sets.as_ref().is_some_and(|s| s.len() >= 2));
        assert_eq!(skipped.info.phase1_sets, None);
    }

    #[test]
    fn a_wrapped_stamp_clears_the_old_marks() {
        let mut m = Marks::new(4);
        let first = m.next();
        m.mark[3] = first;
        // the stamp runs out: the next marking must not see node 3 marked
        m.stamp = u32::MAX;
        let s = m.next();
        assert_ne!(m.mark[3], s);
        assert_eq!(m.mark, vec![0; 4]);
        assert_ne!(m.next(), s);
    }

    #[test]
    fn the_enumeration_reaches_the_whole_subset_at_any_size() {
        // every set shares {0, 1}: the deepest subset is all of `s`, on a
        // fresh enumerator and on one grown by a smaller call before
        let c = Cover::from_sets(
            6,
            vec![vec![0, 1, 2], vec![0, 1, 3], vec![0, 1, 4], vec![0, 1, 5]],
        )
        .unwrap();
        let mut e = SubsetEnumerator::default();
        assert!(!e.enumerate(&c, &[0, 1, 2], 4096));
        assert_eq!(e.found().len(), 4); // 3 pairs and the triple
        assert!(e.found().contains(&vec![0, 1, 2]));
        assert!(!e.enumerate(&c, &[0, 1, 2, 3], 4096));
        assert_eq!(e.found().len(), 11); // 6 pairs, 4 triples, 1 quadruple
        assert!(e.found().contains(&vec![0, 1, 2, 3]));
    }
}
