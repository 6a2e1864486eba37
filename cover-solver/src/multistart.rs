//! Multi-start by relabelling: any strategy, run on random relabellings of
//! the nodes, the best cover kept.

use std::cmp::Ordering;
use std::sync::atomic::{AtomicUsize, Ordering as AtomicOrdering};

use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rayon::prelude::*;

use crate::{
    Cover, CoverCost, CoverError, CoverObjective, CoverProblem, CoverSolution, CoverStrategy,
};

/// Settings of [`MultiStart`].
#[derive(Debug, Clone, PartialEq)]
pub struct MultiStartSettings {
    /// Extra starts on relabelled copies of the problem (default 0: the
    /// inner strategy alone, on the problem as given).
    pub restarts: usize,
    /// Seed of the relabellings (default 0).
    pub seed: u64,
    /// How the covers are ranked (default: total observer states). Set it
    /// to the objective the inner strategy minimises.
    pub objective: CoverObjective,
}

impl Default for MultiStartSettings {
    fn default() -> Self {
        MultiStartSettings {
            restarts: 0,
            seed: 0,
            objective: CoverObjective::Total,
        }
    }
}

/// **Multi-start**: runs the inner strategy on the problem as given and on
/// `restarts` copies of it with the nodes relabelled by random
/// permutations, maps every cover back to the original labels and returns
/// the best by the objective (ties: the lower worst agent, then the lower
/// total, then the earlier start).
///
/// A greedy strategy breaks ties by node label (the order it visits the
/// pairs, the shortest path a BFS finds first, which of two equal merges it
/// takes), so a relabelled copy is the same problem explored along another
/// path. A relabelled problem is isomorphic to the original, so every
/// cover mapped back is valid whenever the inner strategy's are, and the
/// result is never worse than the inner strategy's own cover (start 0).
///
/// Deterministic for a given seed: start `r` uses the permutation drawn
/// by ChaCha8 from `seed` on stream `r`, and the starts run in parallel on
/// the rayon pool but are ranked in start order. The cost is `restarts + 1`
/// solves (divided among the threads) and one relabelled copy of the
/// networks per start.
///
/// Measured on case118 (`docs/cover-quality.md`): pair-merge with a budget
/// of 44 states gives 1708 states alone; 14 of 200 single relabelled
/// starts give 1665 or fewer (the 20 % target), and 32 restarts (seed 0)
/// give 1654.
///
/// # Example
/// ```
/// use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
/// use cover_solver::{
///     validate, CoverObjective, CoverProblem, CoverStrategy, MultiStart, MultiStartSettings,
///     PairMerge,
/// };
/// let ring = EdgeList { edges: (0..8).map(|i| (i, (i + 1) % 8)).collect() };
/// let line = EdgeList { edges: (0..7).map(|i| (i, i + 1)).collect() };
/// let phys = PhysicalNetwork::from_edges(8, &ring, false).unwrap();
/// let comm = CommNetwork::from_edges(8, &line).unwrap();
/// let problem = CoverProblem::new(&phys, &comm).unwrap();
/// let one = PairMerge::default().solve(&problem).unwrap();
/// let many = MultiStart::new(
///     PairMerge::default(),
///     MultiStartSettings { restarts: 8, seed: 1, objective: CoverObjective::Total },
/// )
/// .solve(&problem)
/// .unwrap();
/// assert!(validate(&problem, &many.cover).is_empty());
/// assert!(many.cover.total() <= one.cover.total());
/// ```
#[derive(Debug, Clone)]
pub struct MultiStart<S> {
    /// The strategy run at every start.
    pub inner: S,
    /// The settings.
    pub settings: MultiStartSettings,
    name: String,
}

impl<S: CoverStrategy> MultiStart<S> {
    /// `inner` from several starts.
    pub fn new(inner: S, settings: MultiStartSettings) -> Self {
        let name = format!("multi-start({})", inner.name());
        MultiStart {
            inner,
            settings,
            name,
        }
    }

    /// Start `r` alone, in the original labels: the inner strategy's own
    /// solution for `r = 0`, else its solution of the problem relabelled by
    /// the permutation of start `r` (which does not depend on `restarts`).
    ///
    /// # Errors
    /// The inner strategy's.
    pub fn start(&self, problem: &CoverProblem<'_>, r: usize) -> Result<CoverSolution, CoverError> {
        if r == 0 {
            return self.inner.solve(problem);
        }
        let perm = permutation(problem.nodes(), self.settings.seed, r);
        let (phys, comm) = relabel(problem, &perm);
        let relabelled = CoverProblem::new(&phys, &comm)?;
        map_back(self.inner.solve(&relabelled)?, &perm)
    }
}

/// A start's index and its result, ranked by `(objective, worst agent,
/// total)`.
type Ranked = (
    usize,
    Result<((f64, usize, usize), CoverSolution), CoverError>,
);

/// The better of two starts under a total order: a failure before a
/// success, failures by start, successes by the lower key, then by start.
/// Being the minimum of a total order, a parallel reduction with it picks
/// the same start whatever the shape of its tree.
fn better(x: Ranked, y: Ranked) -> Ranked {
    let (first, second) = if x.0 <= y.0 { (x, y) } else { (y, x) };
    match (&first.1, &second.1) {
        (Err(_), _) => first,
        (_, Err(_)) => second,
        (Ok((kf, _)), Ok((ks, _))) => {
            let order = ks.0.total_cmp(&kf.0).then((ks.1, ks.2).cmp(&(kf.1, kf.2)));
            if order == Ordering::Less {
                second
            } else {
                first
            }
        }
    }
}

/// The permutation of start `r` (`perm[old] = new`; start 0: the identity).
fn permutation(nodes: usize, seed: u64, r: usize) -> Vec<u32> {
    let mut perm: Vec<u32> = (0..nodes as u32).collect();
    if r > 0 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(r as u64);
        perm.shuffle(&mut rng);
    }
    perm
}

/// The networks of `problem` with node `u` renamed `perm[u]`.
fn relabel(problem: &CoverProblem<'_>, perm: &[u32]) -> (PhysicalNetwork, CommNetwork) {
    let n = problem.nodes();
    let (phys, comm) = (problem.physical(), problem.communication());
    // `(s, t)`: s enters t's dynamics (given both ways when undirected)
    let p = EdgeList {
        edges: (0..n)
            .flat_map(|t| {
                phys.neighbors(t)
                    .iter()
                    .map(move |&s| (perm[s as usize], perm[t]))
            })
            .collect(),
    };
    let c = EdgeList {
        edges: (0..n)
            .flat_map(|u| {
                comm.neighbors(u)
                    .iter()
                    .filter(move |&&v| v as usize > u)
                    .map(move |&v| (perm[u], perm[v as usize]))
            })
            .collect(),
    };
    // an isomorphic copy of networks that were valid: cannot fail
    (
        PhysicalNetwork::from_edges(n, &p, phys.is_directed()).expect("a relabelled valid network"),
        CommNetwork::from_edges(n, &c).expect("a relabelled connected network"),
    )
}

/// `solution` of the relabelled problem in the original labels.
fn map_back(solution: CoverSolution, perm: &[u32]) -> Result<CoverSolution, CoverError> {
    let mut inv = vec![0u32; perm.len()];
    for (old, &new) in perm.iter().enumerate() {
        inv[new as usize] = old as u32;
    }
    let back = |sets: &[Vec<u32>]| -> Vec<Vec<u32>> {
        sets.iter()
            .map(|s| {
                let mut s: Vec<u32> = s.iter().map(|&v| inv[v as usize]).collect();
                s.sort_unstable();
                s
            })
            .collect()
    };
    let cover = Cover::from_sets(perm.len(), back(solution.cover.sets()))?;
    let mut info = solution.info;
    info.phase1_sets = info.phase1_sets.as_deref().map(back);
    for m in &mut info.merges {
        m.node = inv[m.node as usize];
    }
    for v in &mut info.merge_limit_hit {
        *v = inv[*v as usize];
    }
    Ok(CoverSolution { cover, info })
}

impl<S: CoverStrategy + Sync> CoverStrategy for MultiStart<S> {
    fn name(&self) -> &str {
        &self.name
    }

    fn solve(&self, problem: &CoverProblem<'_>) -> Result<CoverSolution, CoverError> {
        self.solve_reporting(problem, &|_| {})
    }
}

impl<S: CoverStrategy + Sync> MultiStart<S> {
    /// [`CoverStrategy::solve`], calling `progress(k)` each time a start
    /// finishes, with `k` the starts finished so far (from the thread that
    /// ran it; starts finish in any order).
    ///
    /// # Errors
    /// The inner strategy's.
    pub fn solve_reporting(
        &self,
        problem: &CoverProblem<'_>,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<CoverSolution, CoverError> {
        let s = &self.settings;
        let n = problem.nodes();
        let finished = AtomicUsize::new(0);
        let best = (0..=s.restarts)
            .into_par_iter()
            .map(|r| {
                let run = self.start(problem, r).map(|sol| {
                    let cost = CoverCost::in_nodes(&sol.cover);
                    ((cost.value(s.objective, n), cost.max, cost.total), sol)
                });
                progress(finished.fetch_add(1, AtomicOrdering::Relaxed) + 1);
                (r, run)
            })
            // only the best so far is kept on each thread, not every cover
            .reduce_with(better)
            .expect("start 0 always runs");
        let (_, mut best) = best.1?;
        best.info.strategy = self.name.clone();
        Ok(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PairMerge;
    use std::sync::Mutex;

    /// A ring of 12 physical couplings over a line of communication links.
    fn ring() -> (PhysicalNetwork, CommNetwork) {
        let ring = EdgeList {
            edges: (0..12).map(|i| (i, (i + 1) % 12)).collect(),
        };
        let line = EdgeList {
            edges: (0..11).map(|i| (i, i + 1)).collect(),
        };
        (
            PhysicalNetwork::from_edges(12, &ring, false).unwrap(),
            CommNetwork::from_edges(12, &line).unwrap(),
        )
    }

    #[test]
    fn permutations_are_permutations_and_start_zero_is_the_identity() {
        assert_eq!(permutation(7, 3, 0), (0..7).collect::<Vec<u32>>());
        for r in 1..20 {
            let mut p = permutation(50, 3, r);
            assert_ne!(
                p,
                permutation(50, 3, r + 1),
                "streams {r} and {} agree",
                r + 1
            );
            p.sort_unstable();
            assert_eq!(p, (0..50).collect::<Vec<u32>>());
        }
    }

    #[test]
    fn the_best_start_does_not_depend_on_the_order_of_reduction() {
        let sol = || CoverSolution {
            cover: Cover::empty(1),
            info: crate::SolveInfo::new("test"),
        };
        let keys = [
            (3.0, 2, 9),
            (1.0, 4, 9),
            (1.0, 2, 9),
            (f64::INFINITY, 1, 1),
            (1.0, 2, 9),
            (1.0, 2, 8),
            (2.0, 1, 1),
        ];
        let ranked = |errors: &[usize]| -> Vec<Ranked> {
            keys.iter()
                .enumerate()
                .map(|(r, &k)| {
                    let run = if errors.contains(&r) {
                        Err(CoverError::Unsupported(format!("start {r}")))
                    } else {
                        Ok((k, sol()))
                    };
                    (r, run)
                })
                .collect()
        };
        for (errors, want) in [(vec![], 5), (vec![4, 2], 2), (vec![6], 6)] {
            let forward = ranked(&errors).into_iter().reduce(better).unwrap().0;
            let backward = ranked(&errors).into_iter().rev().reduce(better).unwrap().0;
            let mut v = ranked(&errors);
            let tail = v.split_off(3);
            let halves = better(
                v.into_iter().reduce(better).unwrap(),
                tail.into_iter().rev().reduce(better).unwrap(),
            )
            .0;
            assert_eq!(
                (forward, backward, halves),
                (want, want, want),
                "errors {errors:?}"
            );
        }
    }

    #[test]
    fn progress_counts_every_start_once_and_changes_nothing() {
        let (p, c) = ring();
        let problem = CoverProblem::new(&p, &c).unwrap();
        let m = MultiStart::new(
            PairMerge::default(),
            MultiStartSettings {
                restarts: 5,
                seed: 9,
                objective: CoverObjective::Total,
            },
        );
        let seen = Mutex::new(Vec::new());
        let reported = m
            .solve_reporting(&problem, &|k| seen.lock().unwrap().push(k))
            .unwrap();
        let mut seen = seen.into_inner().unwrap();
        seen.sort_unstable();
        assert_eq!(seen, (1..=6).collect::<Vec<usize>>());
        assert_eq!(
            reported.cover.sets(),
            m.solve(&problem).unwrap().cover.sets()
        );
    }
}
