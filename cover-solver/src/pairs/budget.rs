//! Phase 1 under a budget: shortest paths, or paths that avoid the agents
//! they would lift above the cap.

use super::*;

/// Phase 1 for a budget: each uncovered pair's shortest path, or, if that
/// would lift an agent above `cap`, the shortest path whose interior avoids
/// the agents it would lift (re-tried with the longer path's length, up to
/// three times; the plain shortest path if none fits); singletons for nodes
/// without a requirement.
pub(super) fn budget_phase1(problem: &CoverProblem<'_>, cap: usize) -> Cover {
    let comm = problem.communication();
    let n = problem.nodes();
    let mut cover = Cover::empty(n);
    let mut scratch = BfsScratch::new(n);
    let mut path = Vec::new();
    let (mut mark, mut parent, mut stamp) = (vec![0u32; n], vec![u32::MAX; n], 0u32);
    let over = |p: &[u32], c: &Cover| p.iter().any(|&v| c.d(v as usize) + p.len() > cap);
    for (i, j) in problem.requirement_pairs() {
        if cover.shared_sets(i as usize, j as usize) > 0 {
            continue;
        }
        path_union(comm, i, &[j], &mut scratch, &mut path);
        if over(&path, &cover) {
            let mut len = path.len();
            for _ in 0..3 {
                let c = &cover;
                let Some(q) = path_avoiding(
                    comm,
                    i,
                    j,
                    |v| c.d(v as usize) + len > cap,
                    (&mut mark, &mut parent, &mut stamp),
                ) else {
                    break;
                };
                if !over(&q, &cover) {
                    path = q;
                    break;
                }
                if q.len() <= len {
                    break;
                }
                len = q.len();
            }
        }
        cover.push_set(path.clone());
    }
    for i in 0..n {
        if cover.memberships(i).is_empty() {
            cover.push_set(vec![i as u32]);
        }
    }
    cover
}

/// The shortest communication path from `a` to `b` (sorted nodes) whose
/// interior avoids the nodes `blocked` rejects; `None` if there is none.
pub(super) fn path_avoiding(
    comm: &cover_graph::CommNetwork,
    a: u32,
    b: u32,
    blocked: impl Fn(u32) -> bool,
    (mark, parent, stamp): (&mut [u32], &mut [u32], &mut u32),
) -> Option<Vec<u32>> {
    *stamp += 1;
    let g = *stamp;
    let mut queue = vec![a];
    mark[a as usize] = g;
    let mut head = 0;
    while head < queue.len() {
        let u = queue[head];
        head += 1;
        for &v in comm.neighbors(u as usize) {
            if mark[v as usize] == g {
                continue;
            }
            if v == b {
                let mut path = vec![b, u];
                let mut x = u;
                while x != a {
                    x = parent[x as usize];
                    path.push(x);
                }
                path.sort_unstable();
                path.dedup();
                return Some(path);
            }
            if blocked(v) {
                continue;
            }
            mark[v as usize] = g;
            parent[v as usize] = u;
            queue.push(v);
        }
    }
    None
}
