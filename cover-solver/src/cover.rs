//! The [`Cover`] type.

use smallvec::SmallVec;

use crate::CoverError;

/// `f` over `0..len` cut into ranges of `chunk`, as tasks on the thread
/// pool, each task with its own work space from `init`; what the tasks
/// push is joined in the ranges' order.
pub(crate) fn in_chunks<W, T: Send>(
    len: usize,
    chunk: usize,
    init: impl Fn() -> W + Sync + Send,
    f: impl Fn(&mut W, std::ops::Range<usize>, &mut Vec<T>) + Sync + Send,
) -> Vec<T> {
    use rayon::prelude::*;
    let parts: Vec<Vec<T>> = (0..len.div_ceil(chunk))
        .into_par_iter()
        .map_init(init, |work, c| {
            let mut out = Vec::new();
            f(work, c * chunk..((c + 1) * chunk).min(len), &mut out);
            out
        })
        .collect();
    parts.into_iter().flatten().collect()
}

/// A node's memberships, held inline up to this many sets: on the
/// 25,000-bus grid 98 % of the nodes are in at most four sets, and the
/// allocation of one small vector per node was a tenth of the paper's
/// solve.
type Memberships = SmallVec<[u32; 4]>;

/// A cover: a list of cover sets `O_0, O_1, ...` over the nodes `0..N`
/// (MODEL.md §2), with each node's memberships `P_i` and
/// `D(P_i) = sum_{O ∈ P_i} |O|` kept up to date.
///
/// Sets are stored sorted and distinct; empty sets are allowed while a
/// strategy works but [`Cover::compact`] drops them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cover {
    nodes: usize,
    sets: Vec<Vec<u32>>,
    member: Vec<Memberships>,
    d: Vec<usize>,
}

impl Cover {
    /// An empty cover (no sets) of `nodes` nodes.
    pub fn empty(nodes: usize) -> Self {
        Cover {
            nodes,
            sets: Vec::new(),
            member: vec![Memberships::new(); nodes],
            d: vec![0; nodes],
        }
    }

    /// A cover from its sets (each is sorted and de-duplicated here).
    ///
    /// # Errors
    /// [`CoverError::NodeOutOfRange`] if a set names a node `>= nodes`.
    ///
    /// # Example
    /// ```
    /// let c = cover_solver::Cover::from_sets(4, vec![vec![2, 0, 1], vec![3, 2]]).unwrap();
    /// assert_eq!(c.set(0), &[0, 1, 2]);
    /// assert_eq!(c.memberships(2), &[0, 1]);
    /// assert_eq!(c.d(2), 5);
    /// ```
    pub fn from_sets(nodes: usize, sets: Vec<Vec<u32>>) -> Result<Self, CoverError> {
        let mut c = Cover::empty(nodes);
        for (p, mut s) in sets.into_iter().enumerate() {
            s.sort_unstable();
            s.dedup();
            if let Some(&v) = s.iter().find(|&&v| v as usize >= nodes) {
                return Err(CoverError::NodeOutOfRange {
                    set: p,
                    node: v as usize,
                    nodes,
                });
            }
            c.push_set(s);
        }
        Ok(c)
    }

    /// The traditional observer's cover: one set of all nodes.
    pub fn full(nodes: usize) -> Self {
        let mut c = Cover::empty(nodes);
        if nodes > 0 {
            c.push_set((0..nodes as u32).collect());
        }
        c
    }

    /// Appends a set (must be sorted, distinct, in range); returns its id.
    pub(crate) fn push_set(&mut self, set: Vec<u32>) -> usize {
        let id = self.sets.len();
        for &v in &set {
            self.member[v as usize].push(id as u32);
            self.d[v as usize] += set.len();
        }
        self.sets.push(set);
        id
    }

    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        self.nodes
    }

    /// The cover sets, in order (sorted node ids each).
    pub fn sets(&self) -> &[Vec<u32>] {
        &self.sets
    }

    /// The cover sets, taken out of the cover.
    pub fn into_sets(self) -> Vec<Vec<u32>> {
        self.sets
    }

    /// Cover set `p`.
    pub fn set(&self, p: usize) -> &[u32] {
        &self.sets[p]
    }

    /// `P_i`: the ids of the sets containing node `i`, ascending.
    pub fn memberships(&self, i: usize) -> &[u32] {
        &self.member[i]
    }

    /// `D(P_i)`: the sum of the sizes of the sets containing `i`.
    pub fn d(&self, i: usize) -> usize {
        self.d[i]
    }

    /// `D(P_i)` for every node.
    pub fn d_all(&self) -> &[usize] {
        &self.d
    }

    /// `sum_p |O_p|^2 = sum_i D(P_i)`: the total observer dimension (in
    /// units of `n`).
    pub fn total(&self) -> usize {
        self.d.iter().sum()
    }

    /// Whether at least two sets contain both `a` and `b`
    /// (`|P_a ∩ P_b| >= 2`).
    pub(crate) fn share_two_sets(&self, a: usize, b: usize) -> bool {
        share_two(&self.member[a], &self.member[b])
    }

    /// Number of sets containing both `a` and `b` (`|P_a ∩ P_b|`).
    pub fn shared_sets(&self, a: usize, b: usize) -> usize {
        intersect_count(&self.member[a], &self.member[b])
    }

    /// Replaces set `p` by `set` (sorted, distinct), updating `P` and `D`.
    /// A node in both the old and the new set keeps its membership: the
    /// two sorted lists are walked together, and only the nodes that leave
    /// or join touch their `P` (a merge's union holds the set it replaces).
    pub(crate) fn replace_set(&mut self, p: usize, set: Vec<u32>) {
        let old = std::mem::take(&mut self.sets[p]);
        let (o, id) = (old.len(), p as u32);
        let (mut a, mut b) = (0, 0);
        loop {
            match (old.get(a), set.get(b)) {
                (Some(&x), Some(&y)) if x == y => {
                    self.d[x as usize] = self.d[x as usize] - o + set.len();
                    (a, b) = (a + 1, b + 1);
                }
                (Some(&x), Some(&y)) if x < y => {
                    self.leave(x, id, o);
                    a += 1;
                }
                (Some(&x), None) => {
                    self.leave(x, id, o);
                    a += 1;
                }
                (_, Some(&y)) => {
                    let m = &mut self.member[y as usize];
                    if let Err(k) = m.binary_search(&id) {
                        m.insert(k, id);
                    }
                    self.d[y as usize] += set.len();
                    b += 1;
                }
                (None, None) => break,
            }
        }
        self.sets[p] = set;
    }

    /// Node `v` leaves set `id`, which had `len` nodes.
    fn leave(&mut self, v: u32, id: u32, len: usize) {
        let m = &mut self.member[v as usize];
        if let Ok(k) = m.binary_search(&id) {
            m.remove(k);
        }
        self.d[v as usize] -= len;
    }

    /// Removes the last set (undoes a [`Cover::push_set`]).
    pub(crate) fn pop_set(&mut self) {
        if let Some(p) = self.sets.len().checked_sub(1) {
            self.replace_set(p, Vec::new());
            self.sets.pop();
        }
    }

    /// Removes node `v` from set `p`.
    pub(crate) fn remove_node(&mut self, p: usize, v: u32) {
        let mut s = std::mem::take(&mut self.sets[p]);
        if let Ok(k) = s.binary_search(&v) {
            s.remove(k);
            // every other member loses one; v loses the old size
            for &w in &s {
                self.d[w as usize] -= 1;
            }
            self.d[v as usize] -= s.len() + 1;
            let m = &mut self.member[v as usize];
            if let Ok(k) = m.binary_search(&(p as u32)) {
                m.remove(k);
            }
        }
        self.sets[p] = s;
    }

    /// Drops empty sets; the others keep their relative order and are
    /// renumbered densely. Returns the old id of each new set.
    pub fn compact(&mut self) -> Vec<usize> {
        let kept: Vec<usize> = (0..self.sets.len())
            .filter(|&p| !self.sets[p].is_empty())
            .collect();
        if kept.len() == self.sets.len() {
            return kept;
        }
        // new id of every kept set; the renumbering keeps the order, so
        // every membership list stays sorted (`D` does not change)
        let mut new_id = vec![u32::MAX; self.sets.len()];
        for (new, &old) in kept.iter().enumerate() {
            new_id[old] = new as u32;
        }
        for m in &mut self.member {
            for q in m.iter_mut() {
                *q = new_id[*q as usize];
            }
        }
        let mut k = 0;
        self.sets.retain(|_| {
            let keep = new_id[k] != u32::MAX;
            k += 1;
            keep
        });
        kept
    }
}

/// Size of the intersection of two sorted slices, counted up to `limit`
/// (the count stops there).
///
/// Branch-free steps (both cursors advance by comparisons, not by a
/// three-way branch): the lists here are a node's few set ids, whose
/// order the branch predictor cannot learn (the message count on a
/// 25,000-node grid: 1.03 → 0.83 ms).
#[inline]
fn intersect_count_up_to(a: &[u32], b: &[u32], limit: usize) -> usize {
    let (mut i, mut j, mut c) = (0, 0, 0);
    while i < a.len() && j < b.len() && c < limit {
        let (x, y) = (a[i], b[j]);
        c += usize::from(x == y);
        i += usize::from(x <= y);
        j += usize::from(y <= x);
    }
    c
}

/// Size of the intersection of two sorted slices.
pub(crate) fn intersect_count(a: &[u32], b: &[u32]) -> usize {
    intersect_count_up_to(a, b, usize::MAX)
}

/// Whether two ascending lists share an element.
pub(crate) fn intersects(a: &[u32], b: &[u32]) -> bool {
    intersect_count_up_to(a, b, 1) == 1
}

/// Whether two ascending lists share at least two elements.
pub(crate) fn share_two(a: &[u32], b: &[u32]) -> bool {
    intersect_count_up_to(a, b, 2) == 2
}

/// Intersection of two sorted slices into `out`.
pub(crate) fn intersect_into(a: &[u32], b: &[u32], out: &mut Vec<u32>) {
    out.clear();
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                out.push(a[i]);
                i += 1;
                j += 1;
            }
        }
    }
}

/// Whether sorted `a` is a subset of sorted `b` (stopping at the first
/// element of `a` that `b` lacks).
pub(crate) fn is_subset(a: &[u32], b: &[u32]) -> bool {
    if a.len() > b.len() {
        return false;
    }
    let mut j = 0;
    for &x in a {
        while j < b.len() && b[j] < x {
            j += 1;
        }
        if j == b.len() || b[j] != x {
            return false;
        }
        j += 1;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::Cover;

    #[test]
    fn compact_renumbers_like_a_fresh_cover_of_the_kept_sets() {
        let sets = vec![vec![0, 1], vec![1, 2, 3], vec![3, 4], vec![0, 4], vec![2]];
        let mut c = Cover::from_sets(5, sets.clone()).unwrap();
        c.replace_set(1, Vec::new());
        c.replace_set(3, Vec::new());
        assert_eq!(c.compact(), vec![0, 2, 4]);
        let fresh =
            Cover::from_sets(5, vec![sets[0].clone(), sets[2].clone(), sets[4].clone()]).unwrap();
        assert_eq!(c.sets(), fresh.sets());
        for v in 0..5 {
            assert_eq!(c.memberships(v), fresh.memberships(v), "node {v}");
            assert_eq!(c.d(v), fresh.d(v), "node {v}");
        }
        // nothing to drop: unchanged
        assert_eq!(c.compact(), vec![0, 1, 2]);
        assert_eq!(c.sets(), fresh.sets());
    }

    #[test]
    fn replaced_sets_keep_memberships_and_d_as_a_fresh_cover_has_them() {
        // random replacements (overlapping, disjoint, emptying, refilling)
        // against a cover built afresh from the same sets
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move |m: u64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x % m
        };
        let n = 12;
        let mut sets: Vec<Vec<u32>> = vec![vec![0, 1, 2], vec![2, 3], vec![5, 6, 7, 8], vec![]];
        let mut c = Cover::from_sets(n, sets.clone()).unwrap();
        for _ in 0..400 {
            let p = next(sets.len() as u64) as usize;
            let mut new: Vec<u32> = (0..n as u32).filter(|_| next(3) == 0).collect();
            if next(4) == 0 {
                new.clear();
            }
            c.replace_set(p, new.clone());
            new.sort_unstable();
            sets[p] = new;
            let fresh = Cover::from_sets(n, sets.clone()).unwrap();
            for v in 0..n {
                assert_eq!(c.memberships(v), fresh.memberships(v), "node {v}");
                assert_eq!(c.d(v), fresh.d(v), "node {v}");
            }
        }
    }

    #[test]
    fn changes_taken_back_in_reverse_restore_the_cover() {
        let before = Cover::from_sets(5, vec![vec![0, 1], vec![1, 2, 3], vec![3, 4]]).unwrap();
        let mut c = before.clone();
        let old = c.set(1).to_vec();
        c.replace_set(1, Vec::new());
        c.push_set(vec![1, 2]);
        c.push_set(vec![2, 3, 4]);
        assert_ne!(c, before);
        c.pop_set();
        c.pop_set();
        c.replace_set(1, old);
        assert_eq!(c, before);
        // nothing to pop: nothing happens
        let mut e = Cover::empty(3);
        e.pop_set();
        assert_eq!(e, Cover::empty(3));
    }
}
