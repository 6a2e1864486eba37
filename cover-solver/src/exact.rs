//! Optimal covers of small networks, by enumeration and branch and bound.

use std::time::Instant;

use crate::{
    lower_bounds, prune, Cover, CoverCost, CoverError, CoverObjective, CoverProblem, CoverSolution,
    CoverStrategy, PairMerge, PaperGreedy, SolveInfo,
};

/// Settings of [`Exact`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExactSettings {
    /// What is minimised (default: total observer states).
    pub objective: CoverObjective,
    /// Branch-and-bound nodes explored before giving up (default 20 million).
    pub node_limit: u64,
    /// Connected sets enumerated before giving up (default 2 million).
    pub candidate_limit: usize,
    /// Wall time before giving up (default: none).
    pub time_limit: Option<std::time::Duration>,
}

impl Default for ExactSettings {
    fn default() -> Self {
        ExactSettings {
            objective: CoverObjective::Total,
            node_limit: 20_000_000,
            candidate_limit: 2_000_000,
            time_limit: None,
        }
    }
}

/// The outcome of an exact solve.
#[derive(Debug, Clone)]
pub struct ExactSolution {
    /// The best cover found (the optimum when `optimal`), its sets sorted
    /// lexicographically.
    pub cover: Cover,
    /// Its objective value, in units of `n = 1`.
    pub value: f64,
    /// Whether the search finished, proving `cover` optimal (false when a
    /// node, candidate or time limit stopped it).
    pub optimal: bool,
    /// Value of the best heuristic cover the search started from.
    pub initial_value: f64,
    /// Candidate sets after the minimality and bound filters.
    pub candidates: usize,
    /// Branch-and-bound nodes explored.
    pub nodes_explored: u64,
    /// Wall time in seconds.
    pub seconds: f64,
}

/// **Exact**: the optimal cover of a small network (at most 64 nodes and
/// 128 requirements) for an objective, by enumeration of candidate sets and
/// a branch and bound over them.
///
/// # Why this is exact
/// A cover is valid when every requirement pair `{i, j}` (`j ∈ N_i` or
/// `i ∈ N_j`) lies in one connected set and every node is in a set
/// (MODEL.md §2). Take an optimal cover and in it a set `S`; let `Q` be the
/// pairs it alone is used for. Replacing `S` by an inclusion-minimal
/// connected `S* ⊆ S` containing the ends of `Q` (and giving a singleton to
/// any node with no requirement left without a set) keeps the cover valid
/// and raises no `D(P_i)`, so it is still optimal for every objective here
/// (each is monotone in every `D(P_i)`). `S*` is then minimal for the ends
/// `T(S*)` of all pairs inside it: every node of `S*` outside `T(S*)` is a
/// cut vertex of `S*` (a connected set with a removable non-terminal has a
/// spanning-tree leaf outside any smaller connected superset). So the
/// candidates are the connected sets in which every non-terminal is a cut
/// vertex, plus singletons of nodes without requirements; a set cover over
/// them, exhaustively searched, is optimal.
///
/// # Search
/// Connected sets are enumerated once each (ESU: grown from their smallest
/// node by exclusive neighbourhoods) with a superset-monotone filter: a
/// set `S` makes each member's `D` at least `|S|`, so with the per-agent
/// bounds `b_i` of [`lower_bounds`] the cover's total is at least
/// `sum_i b_i + sum_{i ∈ S} (|S| - b_i)^+` and its worst agent at least
/// `|S|`; sets whose bound exceeds the best heuristic cover's value are not
/// candidates. The branch and bound covers the uncovered requirement with
/// the fewest candidates, trying its candidates cheapest first and
/// forbidding each in the later siblings; it prunes with a fractional
/// bound on the total (`sum_e min_c |c|^2 / |c ∩ uncovered|`) and a bound
/// on the worst agent (`D_i + min |c|` for every uncovered pair at `i`).
/// It starts from the best of the paper's cover, that cover pruned, and
/// [`PairMerge`], so a search cut at a limit still returns a good cover
/// (with `optimal: false`).
///
/// Reach, measured: a few dozen nodes (see `docs/cover-quality.md`).
#[derive(Debug, Clone, Default)]
pub struct Exact {
    /// The settings.
    pub settings: ExactSettings,
}

impl CoverStrategy for Exact {
    fn name(&self) -> &str {
        "exact"
    }

    /// The optimal cover, or when a limit stopped the search the best cover
    /// found, with `info.proven_optimal` saying which (a limit is an
    /// answer, not an error; [`Exact::search`] has the search's counts).
    fn solve(&self, problem: &CoverProblem<'_>) -> Result<CoverSolution, CoverError> {
        let s = self.search(problem)?;
        let info = SolveInfo {
            proven_optimal: Some(s.optimal),
            ..SolveInfo::new(self.name())
        };
        Ok(CoverSolution {
            cover: s.cover,
            info,
        })
    }
}

struct Cand {
    nodes: u64,
    elems: u128,
    size: u32,
}

impl Exact {
    /// An exact solver for an objective.
    pub fn new(objective: CoverObjective) -> Self {
        Exact {
            settings: ExactSettings {
                objective,
                ..Default::default()
            },
        }
    }

    /// Runs the search and returns the best cover found, with whether it is
    /// proven optimal.
    ///
    /// # Errors
    /// [`CoverError::TooLarge`] beyond 64 nodes or 128 requirements;
    /// [`CoverError::Unsupported`] for the budget objective.
    pub fn search(&self, problem: &CoverProblem<'_>) -> Result<ExactSolution, CoverError> {
        let start = Instant::now();
        let comm = problem.communication();
        let nn = problem.nodes();
        let obj = self.settings.objective;
        if let CoverObjective::Budget(_) = obj {
            return Err(CoverError::Unsupported(
                "the exact solver minimises the total, the worst agent or a mix of them; a budget is not one of its objectives".into(),
            ));
        }
        // requirements: pairs, then nodes without any pair
        let pairs = problem.requirement_pairs();
        let mut has_pair = vec![false; nn];
        for &(a, b) in &pairs {
            has_pair[a as usize] = true;
            has_pair[b as usize] = true;
        }
        let lonely: Vec<usize> = (0..nn).filter(|&i| !has_pair[i]).collect();
        let elements = pairs.len() + lonely.len();
        if nn > 64 || elements > 128 {
            return Err(CoverError::TooLarge {
                nodes: nn,
                requirements: elements,
            });
        }
        let value_of = |c: &Cover| CoverCost::of(c, comm, 1).value(obj, nn);
        // incumbent: the best heuristic cover
        let mut incumbent = PaperGreedy::default().solve(problem)?.cover;
        let mut best_value = value_of(&incumbent);
        let mut pruned = incumbent.clone();
        prune(problem, &mut pruned);
        let pm = PairMerge::with_objective(obj).solve(problem)?.cover;
        for c in [pruned, pm] {
            let v = value_of(&c);
            if v < best_value {
                best_value = v;
                incumbent = c;
            }
        }
        let initial_value = best_value;
        let lb = lower_bounds(problem);
        let (lb_sum, lb_max) = (lb.improved_sum as f64, lb.improved_max as f64);
        let eps = 1e-9;

        // adjacency masks
        let adj: Vec<u64> = (0..nn)
            .map(|u| comm.neighbors(u).iter().fold(0u64, |m, &v| m | 1 << v))
            .collect();
        let pair_mask: Vec<u64> = pairs
            .iter()
            .map(|&(a, b)| (1u64 << a) | (1u64 << b))
            .collect();
        let lonely_bit: Vec<(usize, u32)> = lonely
            .iter()
            .enumerate()
            .map(|(k, &v)| (v, (pairs.len() + k) as u32))
            .collect();

        // superset-monotone filter of a connected set
        let admissible = |s: u64| -> bool {
            let size = s.count_ones() as usize;
            let mut excess = 0usize;
            let mut m = s;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                excess += size.saturating_sub(lb.improved[i]);
            }
            let t = lb_sum + excess as f64;
            let mx = lb_max.max(size as f64);
            obj.of(t, mx, 1, nn) <= best_value + eps
        };

        let mut cands: Vec<Cand> = Vec::new();
        let mut overflow = false;
        {
            let mut push = |s: u64| {
                let mut elems = 0u128;
                let mut term = 0u64;
                for (k, &pm) in pair_mask.iter().enumerate() {
                    if s & pm == pm {
                        elems |= 1u128 << k;
                        term |= pm;
                    }
                }
                for &(v, bit) in &lonely_bit {
                    if s >> v & 1 == 1 {
                        elems |= 1u128 << bit;
                    }
                }
                if elems == 0 {
                    return;
                }
                let size = s.count_ones();
                if size > 1 {
                    // every non-terminal must be a cut vertex
                    let mut nt = s & !term;
                    while nt != 0 {
                        let v = nt.trailing_zeros();
                        nt &= nt - 1;
                        if connected(s & !(1u64 << v), &adj) {
                            return;
                        }
                    }
                    if term == 0 {
                        return;
                    }
                }
                cands.push(Cand {
                    nodes: s,
                    elems,
                    size,
                });
            };
            let mut enumerated = 0usize;
            for v in 0..nn {
                let above: u64 = if v == 63 { 0 } else { !0u64 << (v + 1) };
                let sub = 1u64 << v;
                if !admissible(sub) {
                    continue;
                }
                let limit = self.settings.candidate_limit;
                esu(
                    sub,
                    adj[v] & above,
                    adj[v] | sub,
                    above,
                    &adj,
                    &admissible,
                    &mut |s| push(s),
                    &mut enumerated,
                    limit,
                    self.settings.time_limit.map(|t| start + t),
                    &mut overflow,
                );
                if overflow {
                    break;
                }
            }
        }
        if obj == CoverObjective::Total {
            // for the total only the size counts: drop a candidate whose
            // requirements another candidate of no larger size covers
            // (checked against the kept candidates sharing its rarest
            // requirement)
            cands.sort_by_key(|c| (c.size, c.nodes));
            let mut keep: Vec<Cand> = Vec::with_capacity(cands.len());
            let mut holding: Vec<Vec<u32>> = vec![Vec::new(); elements];
            let deadline = self.settings.time_limit.map(|t| start + t);
            for (seen, c) in cands.into_iter().enumerate() {
                if seen % 1024 == 0 && deadline.is_some_and(|d| Instant::now() > d) {
                    overflow = true;
                    break;
                }
                let mut rarest: Option<usize> = None;
                let mut e = c.elems;
                while e != 0 {
                    let k = e.trailing_zeros() as usize;
                    e &= e - 1;
                    if rarest.is_none_or(|r| holding[k].len() < holding[r].len()) {
                        rarest = Some(k);
                    }
                }
                let r = rarest.expect("a candidate covers a requirement");
                let dominated = holding[r].iter().any(|&q| {
                    let k = &keep[q as usize];
                    k.size <= c.size && c.elems & !k.elems == 0
                });
                if !dominated {
                    let id = keep.len() as u32;
                    let mut e = c.elems;
                    while e != 0 {
                        let k = e.trailing_zeros() as usize;
                        e &= e - 1;
                        holding[k].push(id);
                    }
                    keep.push(c);
                }
            }
            cands = keep;
        }
        let candidates = cands.len();
        // `overflow`: a limit stopped the enumeration or the filtering
        let mut sol = ExactSolution {
            cover: incumbent.clone(),
            value: best_value,
            optimal: false,
            initial_value,
            candidates,
            nodes_explored: 0,
            seconds: 0.0,
        };
        if overflow {
            let mut sets = sol.cover.sets().to_vec();
            sets.sort();
            sol.cover = Cover::from_sets(nn, sets)?;
            sol.seconds = start.elapsed().as_secs_f64();
            return Ok(sol);
        }
        // per requirement, its candidates cheapest first
        let mut by_elem: Vec<Vec<u32>> = vec![Vec::new(); elements];
        // (filled below; candidates fixed out by reduced cost are dropped)
        for (c, cand) in cands.iter().enumerate() {
            let mut e = cand.elems;
            while e != 0 {
                let k = e.trailing_zeros() as usize;
                e &= e - 1;
                by_elem[k].push(c as u32);
            }
        }
        for list in &mut by_elem {
            list.sort_by_key(|&c| (cands[c as usize].size, cands[c as usize].nodes));
        }
        // for the total, a Lagrangian bound of the set-cover program: fixes
        // candidates by reduced cost and bounds every search node
        let mut mult = vec![0.0f64; elements];
        if obj == CoverObjective::Total && !cands.is_empty() {
            let deadline = self.settings.time_limit.map(|t| start + t);
            let (lroot, u) = lagrangian(&cands, &by_elem, elements, best_value, deadline);
            let limit = best_value - 1.0 + 1e-9; // costs are integers
            let mut keep = vec![true; cands.len()];
            for (c, cand) in cands.iter().enumerate() {
                let rc = (cand.size * cand.size) as f64 - sum_mult(&u, cand.elems);
                if lroot + rc.max(0.0) > limit {
                    keep[c] = false;
                }
            }
            for list in &mut by_elem {
                list.retain(|&c| keep[c as usize]);
            }
            mult = u;
        }
        let ends: Vec<u64> = pair_mask
            .iter()
            .copied()
            .chain(lonely.iter().map(|&v| 1u64 << v))
            .collect();
        let universe: u128 = if elements == 128 {
            !0
        } else {
            (1u128 << elements) - 1
        };
        let mut bb = Bb {
            cands: &cands,
            by_elem: &by_elem,
            ends: &ends,
            universe,
            obj,
            nodes: nn,
            lb_max,
            lb: lb.improved.clone(),
            mult,
            forbidden: vec![false; cands.len()],
            d: vec![0u32; nn],
            chosen: Vec::new(),
            best: best_value,
            best_chosen: None,
            explored: 0,
            limit: self.settings.node_limit,
            deadline: self.settings.time_limit.map(|t| start + t),
            cut: false,
        };
        bb.go(0, 0);
        sol.nodes_explored = bb.explored;
        sol.optimal = !bb.cut;
        let mut sets: Vec<Vec<u32>> = match bb.best_chosen {
            Some(chosen) => chosen
                .iter()
                .map(|&c| {
                    let m = cands[c as usize].nodes;
                    (0..nn as u32).filter(|&v| m >> v & 1 == 1).collect()
                })
                .collect(),
            None => sol.cover.sets().to_vec(),
        };
        // canonical order: sorted sets in lexicographic order
        sets.sort();
        let cover = Cover::from_sets(nn, sets)?;
        sol.value = value_of(&cover);
        sol.cover = cover;
        sol.seconds = start.elapsed().as_secs_f64();
        Ok(sol)
    }
}

/// Whether the node set `s` induces a connected subgraph.
fn connected(s: u64, adj: &[u64]) -> bool {
    if s == 0 {
        return true;
    }
    let mut seen = 1u64 << s.trailing_zeros();
    let mut frontier = seen;
    while frontier != 0 {
        let v = frontier.trailing_zeros() as usize;
        frontier &= frontier - 1;
        let new = adj[v] & s & !seen;
        seen |= new;
        frontier |= new;
    }
    seen == s
}

/// ESU enumeration of the connected sets grown from `sub` (every set
/// exactly once), skipping supersets of inadmissible sets.
#[allow(clippy::too_many_arguments)]
fn esu(
    sub: u64,
    ext: u64,
    closed_nb: u64,
    above: u64,
    adj: &[u64],
    admissible: &dyn Fn(u64) -> bool,
    out: &mut dyn FnMut(u64),
    count: &mut usize,
    limit: usize,
    deadline: Option<Instant>,
    overflow: &mut bool,
) {
    out(sub);
    *count += 1;
    if *count > limit || (*count % 4096 == 0 && deadline.is_some_and(|d| Instant::now() > d)) {
        *overflow = true;
        return;
    }
    let mut rest = ext;
    while rest != 0 {
        let w = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        let nsub = sub | 1u64 << w;
        if !admissible(nsub) {
            continue;
        }
        let excl = adj[w] & !closed_nb & above;
        esu(
            nsub,
            rest | excl,
            closed_nb | adj[w],
            above,
            adj,
            admissible,
            out,
            count,
            limit,
            deadline,
            overflow,
        );
        if *overflow {
            return;
        }
    }
}

struct Bb<'a> {
    cands: &'a [Cand],
    by_elem: &'a [Vec<u32>],
    ends: &'a [u64],
    universe: u128,
    obj: CoverObjective,
    nodes: usize,
    lb_max: f64,
    lb: Vec<usize>,
    mult: Vec<f64>,
    forbidden: Vec<bool>,
    d: Vec<u32>,
    chosen: Vec<u32>,
    best: f64,
    best_chosen: Option<Vec<u32>>,
    explored: u64,
    limit: u64,
    deadline: Option<Instant>,
    cut: bool,
}

impl Bb<'_> {
    /// The Lagrangian bound, with the root multipliers, on covering
    /// `uncovered` with the candidates not forbidden.
    fn lagrangian_at(&self, uncovered: u128) -> f64 {
        let mut l = sum_mult(&self.mult, uncovered);
        let mut e = uncovered;
        while e != 0 {
            let k = e.trailing_zeros() as usize;
            e &= e - 1;
            for &c in &self.by_elem[k] {
                let cand = &self.cands[c as usize];
                // each candidate once: at its first uncovered requirement
                if self.forbidden[c as usize]
                    || (cand.elems & uncovered).trailing_zeros() as usize != k
                {
                    continue;
                }
                let rc =
                    (cand.size * cand.size) as f64 - sum_mult(&self.mult, cand.elems & uncovered);
                l += rc.min(0.0);
            }
        }
        l
    }

    /// Whether candidate `c` alone keeps the objective below the incumbent.
    fn usable(&self, c: u32, total: u64, cur_max: f64) -> bool {
        let cand = &self.cands[c as usize];
        let s = cand.size;
        let mut m = cand.nodes;
        let mut worst = 0u32;
        while m != 0 {
            let v = m.trailing_zeros() as usize;
            m &= m - 1;
            worst = worst.max(self.d[v]);
        }
        let t = (total + (s * s) as u64) as f64;
        self.obj
            .of(t, cur_max.max((worst + s) as f64), 1, self.nodes)
            < self.best - 1e-9
    }

    fn go(&mut self, covered: u128, total: u64) {
        self.explored += 1;
        if self.explored > self.limit
            || (self.explored % 16 == 0 && self.deadline.is_some_and(|d| Instant::now() > d))
        {
            self.cut = true;
            return;
        }
        let cur_max = self.d.iter().copied().max().unwrap_or(0) as f64;
        if covered == self.universe {
            let v = self.obj.of(total as f64, cur_max, 1, self.nodes);
            if v < self.best - 1e-9 {
                self.best = v;
                self.best_chosen = Some(self.chosen.clone());
            }
            return;
        }
        // bounds and the branching requirement; a candidate is usable when
        // adding it alone keeps the objective below the incumbent's
        let uncovered = self.universe & !covered;
        let mut frac = 0.0;
        let mut mx = cur_max.max(self.lb_max);
        let mut need = [0u32; 64];
        let mut branch: Option<(usize, usize)> = None;
        let mut e = uncovered;
        while e != 0 {
            let k = e.trailing_zeros() as usize;
            e &= e - 1;
            let mut best_ratio = f64::INFINITY;
            let mut min_size = u32::MAX;
            let mut allowed = 0usize;
            for &c in &self.by_elem[k] {
                if self.forbidden[c as usize] || !self.usable(c, total, cur_max) {
                    continue;
                }
                let cand = &self.cands[c as usize];
                allowed += 1;
                let gain = (cand.elems & uncovered).count_ones() as f64;
                best_ratio = best_ratio.min((cand.size * cand.size) as f64 / gain);
                min_size = min_size.min(cand.size);
            }
            if allowed == 0 {
                return;
            }
            frac += best_ratio;
            let mut m = self.ends[k];
            while m != 0 {
                let v = m.trailing_zeros() as usize;
                m &= m - 1;
                mx = mx.max((self.d[v] + min_size) as f64);
                need[v] = need[v].max(min_size);
            }
            if branch.is_none_or(|(_, a)| allowed < a) {
                branch = Some((k, allowed));
            }
        }
        // total: fractional set-cover bound, or every agent's own bound
        let per_agent: u64 = (0..self.nodes)
            .map(|v| ((self.d[v] + need[v]) as u64).max(self.lb[v] as u64))
            .sum();
        let mut t_lb = (total as f64 + frac).max(per_agent as f64);
        if self.obj == CoverObjective::Total {
            t_lb = t_lb.max(total as f64 + self.lagrangian_at(uncovered));
            // the total is an integer: only a value <= best - 1 improves
            if t_lb > self.best - 1.0 + 1e-9 {
                return;
            }
        }
        let bound = self.obj.of(t_lb, mx, 1, self.nodes);
        if bound >= self.best - 1e-9 {
            return;
        }
        let (k, _) = branch.expect("an uncovered requirement");
        let list: Vec<u32> = self.by_elem[k]
            .iter()
            .copied()
            .filter(|&c| !self.forbidden[c as usize] && self.usable(c, total, cur_max))
            .collect();
        let mut banned = Vec::new();
        for c in list {
            let cand = &self.cands[c as usize];
            let mut m = cand.nodes;
            while m != 0 {
                let v = m.trailing_zeros() as usize;
                m &= m - 1;
                self.d[v] += cand.size;
            }
            self.chosen.push(c);
            let (elems, nodes, size) = (cand.elems, cand.nodes, cand.size);
            self.go(covered | elems, total + (size * size) as u64);
            self.chosen.pop();
            let mut m = nodes;
            while m != 0 {
                let v = m.trailing_zeros() as usize;
                m &= m - 1;
                self.d[v] -= size;
            }
            if self.cut {
                break;
            }
            self.forbidden[c as usize] = true;
            banned.push(c);
        }
        for c in banned {
            self.forbidden[c as usize] = false;
        }
    }
}

/// `sum_{e in elems} u_e`.
fn sum_mult(u: &[f64], elems: u128) -> f64 {
    let mut s = 0.0;
    let mut e = elems;
    while e != 0 {
        let k = e.trailing_zeros() as usize;
        e &= e - 1;
        s += u[k];
    }
    s
}

/// Subgradient optimisation of the Lagrangian of the set-cover program
/// `min sum_c |c|^2 x_c, sum_{c ∋ e} x_c >= 1, x binary`: for multipliers
/// `u >= 0`, `L(u) = sum_e u_e + sum_c min(0, |c|^2 - sum_{e ∈ c} u_e)` is
/// a lower bound. Returns the best bound and its multipliers.
fn lagrangian(
    cands: &[Cand],
    by_elem: &[Vec<u32>],
    elements: usize,
    ub: f64,
    deadline: Option<Instant>,
) -> (f64, Vec<f64>) {
    let mut u: Vec<f64> = (0..elements)
        .map(|k| {
            by_elem[k]
                .iter()
                .map(|&c| {
                    let cand = &cands[c as usize];
                    (cand.size * cand.size) as f64 / cand.elems.count_ones() as f64
                })
                .fold(f64::INFINITY, f64::min)
        })
        .map(|x| if x.is_finite() { x } else { 0.0 })
        .collect();
    let mut best = (f64::NEG_INFINITY, u.clone());
    let mut lambda = 2.0;
    let mut stall = 0;
    let mut g = vec![0.0f64; elements];
    for _ in 0..400 {
        let mut l: f64 = u.iter().sum();
        g.iter_mut().for_each(|x| *x = 1.0);
        for cand in cands {
            let rc = (cand.size * cand.size) as f64 - sum_mult(&u, cand.elems);
            if rc < 0.0 {
                l += rc;
                let mut e = cand.elems;
                while e != 0 {
                    let k = e.trailing_zeros() as usize;
                    e &= e - 1;
                    g[k] -= 1.0;
                }
            }
        }
        if l > best.0 + 1e-12 {
            best = (l, u.clone());
            stall = 0;
        } else {
            stall += 1;
            if stall >= 20 {
                lambda *= 0.5;
                stall = 0;
            }
        }
        let norm: f64 = g.iter().map(|x| x * x).sum();
        if norm == 0.0
            || lambda < 1e-4
            || ub - l < 1e-9
            || deadline.is_some_and(|d| Instant::now() > d)
        {
            break;
        }
        let step = lambda * (ub - l).max(1.0) / norm;
        for (x, gk) in u.iter_mut().zip(&g) {
            *x = (*x + step * gk).max(0.0);
        }
    }
    best
}
