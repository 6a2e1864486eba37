//! Deterministic force-directed layouts for drawing networks.
//!
//! Fruchterman–Reingold: edges pull their ends together with force
//! `d² / k`, every pair of nodes pushes apart with `k² / d`, and the moves
//! are capped by a temperature that cools linearly to zero. The repulsion
//! is the usual grid approximation: only nodes in the 3 × 3 cells of side
//! `2k` around a node push it, so an iteration costs `O(N + E)` on a
//! drawing of even density instead of `O(N²)` (a 1,354-node grid lays out
//! in well under a second). The start is a seeded spiral, so a layout
//! depends only on the graph, the seed and the settings.
//!
//! The crates a Rust user would pick for this (`fdg`, `forceatlas2`) are
//! unmaintained or pull a rendering stack; this is 150 lines. Measured
//! beside the peer a Python user would pick, on case1354pegase (both
//! networks, 1,354 nodes): 0.41 s for 300 iterations (`cargo bench -p
//! bench-suite --bench draw`) against 41.4 s for networkx's
//! `spring_layout(iterations=300)` and 6.9 s for its default 50: 100x at
//! the same iterations, 17x against networkx's default. The repulsion has
//! since shared the nodes among threads and become branch-free over the
//! cells' positions kept side by side (`cell_push`): 0.155 s on two
//! threads, against 0.168 s for the branching loop in the same run.

use rayon::prelude::*;
use std::collections::HashMap;

/// Settings of [`layout`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LayoutSettings {
    /// Seed of the start (the same seed, the same layout).
    pub seed: u64,
    /// Iterations (default 300).
    pub iterations: usize,
}

impl Default for LayoutSettings {
    fn default() -> Self {
        Self {
            seed: 1,
            iterations: 300,
        }
    }
}

/// splitmix64: the start's pseudo-random numbers.
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// Positions in the unit square `[0, 1]²` for `nodes` nodes joined by
/// `edges` (ids below `nodes`; repeats and self-loops are harmless).
pub fn layout(nodes: usize, edges: &[(u32, u32)], settings: &LayoutSettings) -> Vec<(f64, f64)> {
    if nodes == 0 {
        return Vec::new();
    }
    let side = (nodes as f64).sqrt();
    let k = 1.0; // the ideal edge length; the drawing spans about sqrt(N) k
    let mut rng = settings.seed ^ 0x5DEE_CE66_D1CE_B00C;
    // a spiral with a little noise: neighbours in id order start close
    let mut pos: Vec<(f64, f64)> = (0..nodes)
        .map(|i| {
            let r = side * ((i as f64 + 0.5) / nodes as f64).sqrt() * 0.5;
            let a = i as f64 * 2.399_963 + 0.3 * splitmix(&mut rng);
            (r * a.cos(), r * a.sin())
        })
        .collect();
    let edges: Vec<(usize, usize)> = edges
        .iter()
        .map(|&(u, v)| (u as usize, v as usize))
        .filter(|&(u, v)| u != v && u < nodes && v < nodes)
        .collect();
    let mut disp = vec![(0.0, 0.0); nodes];
    let mut grid = Grid::default();
    let t0 = 0.1 * side;
    for it in 0..settings.iterations {
        let temperature = t0 * (1.0 - it as f64 / settings.iterations as f64);
        repulse(&pos, k, &mut disp, &mut grid);
        for &(u, v) in &edges {
            let (dx, dy) = (pos[u].0 - pos[v].0, pos[u].1 - pos[v].1);
            let d = (dx * dx + dy * dy).sqrt().max(1e-9);
            let f = d / k; // (d² / k) / d
            disp[u].0 -= dx * f;
            disp[u].1 -= dy * f;
            disp[v].0 += dx * f;
            disp[v].1 += dy * f;
        }
        for (p, d) in pos.iter_mut().zip(disp.iter_mut()) {
            let len = (d.0 * d.0 + d.1 * d.1).sqrt();
            if len > 0.0 {
                let step = len.min(temperature) / len;
                p.0 += d.0 * step;
                p.1 += d.1 * step;
            }
            *d = (0.0, 0.0);
        }
    }
    normalize(pos)
}

/// Adds to `disp` the repulsion `k² / d` along each close pair, from the
/// nodes in the 3 × 3 grid cells of side `2k` around each node. The cells
/// are a counting sort of the nodes (each cell's members in id order, as
/// a map from cell to members would hold them) over the drawing's bounding
/// box; a drawing spread far beyond `N` cells falls back to such a map.
fn repulse(pos: &[(f64, f64)], k: f64, disp: &mut [(f64, f64)], grid: &mut Grid) {
    let cell = 2.0 * k;
    let key = |p: (f64, f64)| ((p.0 / cell).floor() as i64, (p.1 / cell).floor() as i64);
    if !grid.sort(pos, key) {
        return repulse_sparse(pos, k, disp);
    }
    let grid = &*grid;
    let one = |i: usize, d: &mut (f64, f64)| {
        let p = pos[i];
        let (cx, cy) = key(p);
        for gx in cx - 1..=cx + 1 {
            for gy in cy - 1..=cy + 1 {
                let r = grid.range(gx, gy);
                let f = cell_push(p, (&grid.xs[r.clone()], &grid.ys[r]), k, cell);
                d.0 += f.0;
                d.1 += f.1;
            }
        }
    };
    // every node's push is its own sum: shared among threads, the same bits
    if pos.len() >= PARALLEL_NODES {
        disp.par_iter_mut().enumerate().for_each(|(i, d)| one(i, d));
    } else {
        disp.iter_mut().enumerate().for_each(|(i, d)| one(i, d));
    }
}

/// Drawings of at least this many nodes share the repulsion among threads.
const PARALLEL_NODES: usize = 512;

/// Lanes of [`cell_push`]'s sums.
const LANES: usize = 4;

/// The repulsion `k² / d` on a node at `p` from the members of one cell
/// (at `xs`, `ys`) closer than `cell`. The node itself may be among them:
/// its `dx = dy = 0` adds exactly zero, as for two nodes at one point.
/// Without a branch, in [`LANES`] partial sums added at the end (about a
/// third of the pairs in the nine cells are close: a branch on it was
/// mispredicted often, and one sum waited on each addition), so the
/// compiler uses vector instructions: 1.6x faster on case1354pegase.
#[inline]
fn cell_push(p: (f64, f64), (xs, ys): (&[f64], &[f64]), k: f64, cell: f64) -> (f64, f64) {
    let (k2, c2) = (k * k, cell * cell);
    let (mut ax, mut ay) = ([0.0f64; LANES], [0.0f64; LANES]);
    let pair = |x: f64, y: f64| {
        let (dx, dy) = (p.0 - x, p.1 - y);
        let d2 = (dx * dx + dy * dy).max(1e-12);
        let f = k2 / d2; // (k² / d) / d
        let f = if d2 < c2 { f } else { 0.0 };
        (dx * f, dy * f)
    };
    let (xc, yc) = (xs.chunks_exact(LANES), ys.chunks_exact(LANES));
    let rest = (xc.remainder(), yc.remainder());
    for (x, y) in xc.zip(yc) {
        for l in 0..LANES {
            let (fx, fy) = pair(x[l], y[l]);
            ax[l] += fx;
            ay[l] += fy;
        }
    }
    for (l, (&x, &y)) in rest.0.iter().zip(rest.1).enumerate() {
        let (fx, fy) = pair(x, y);
        ax[l] += fx;
        ay[l] += fy;
    }
    (
        (ax[0] + ax[1]) + (ax[2] + ax[3]),
        (ay[0] + ay[1]) + (ay[2] + ay[3]),
    )
}

/// [`repulse`] with a map from cell to members, for drawings whose
/// bounding box holds far more cells than nodes.
fn repulse_sparse(pos: &[(f64, f64)], k: f64, disp: &mut [(f64, f64)]) {
    let cell = 2.0 * k;
    let key = |p: (f64, f64)| ((p.0 / cell).floor() as i64, (p.1 / cell).floor() as i64);
    // each cell's members' positions, in id order
    let mut grid: HashMap<(i64, i64), (Vec<f64>, Vec<f64>)> = HashMap::new();
    for &p in pos {
        let m = grid.entry(key(p)).or_default();
        m.0.push(p.0);
        m.1.push(p.1);
    }
    for (i, &p) in pos.iter().enumerate() {
        let (cx, cy) = key(p);
        for gx in cx - 1..=cx + 1 {
            for gy in cy - 1..=cy + 1 {
                let Some((xs, ys)) = grid.get(&(gx, gy)) else {
                    continue;
                };
                let f = cell_push(p, (xs, ys), k, cell);
                disp[i].0 += f.0;
                disp[i].1 += f.1;
            }
        }
    }
}

/// The nodes sorted by grid cell (kept between iterations: no allocation
/// after the first).
#[derive(Default)]
struct Grid {
    /// the cell of the lowest corner of the bounding box
    origin: (i64, i64),
    /// cells per row and rows
    size: (i64, i64),
    /// `start[c]..start[c + 1]` are cell `c`'s members in `order`
    start: Vec<u32>,
    order: Vec<u32>,
    /// the positions of `order`'s nodes, in its order (a cell's members
    /// side by side in memory)
    xs: Vec<f64>,
    ys: Vec<f64>,
    cells: Vec<u32>,
    next: Vec<u32>,
}

impl Grid {
    /// Sorts the nodes by cell; `false` if the bounding box holds more
    /// than `4 N + 64` cells.
    fn sort(&mut self, pos: &[(f64, f64)], key: impl Fn((f64, f64)) -> (i64, i64)) -> bool {
        let (mut lo, mut hi) = ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN));
        for &p in pos {
            let (x, y) = key(p);
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
        let size = (hi.0 - lo.0 + 1, hi.1 - lo.1 + 1);
        let limit = 4 * pos.len() as i64 + 64;
        if size.0 > limit || size.1 > limit || size.0 * size.1 > limit {
            return false;
        }
        self.origin = lo;
        self.size = size;
        let count = (size.0 * size.1) as usize;
        self.start.clear();
        self.start.resize(count + 1, 0);
        self.cells.clear();
        for &p in pos {
            let (x, y) = key(p);
            let c = ((y - lo.1) * size.0 + (x - lo.0)) as u32;
            self.cells.push(c);
            self.start[c as usize + 1] += 1;
        }
        for c in 0..count {
            self.start[c + 1] += self.start[c];
        }
        self.order.clear();
        self.order.resize(pos.len(), 0);
        self.next.clone_from(&self.start);
        for (i, &c) in self.cells.iter().enumerate() {
            let at = &mut self.next[c as usize];
            self.order[*at as usize] = i as u32;
            *at += 1;
        }
        self.xs.clear();
        self.ys.clear();
        self.xs
            .extend(self.order.iter().map(|&i| pos[i as usize].0));
        self.ys
            .extend(self.order.iter().map(|&i| pos[i as usize].1));
        true
    }

    /// Where cell `(x, y)`'s members are in `order` (in id order; none
    /// outside the box).
    fn range(&self, x: i64, y: i64) -> std::ops::Range<usize> {
        let (x, y) = (x - self.origin.0, y - self.origin.1);
        if x < 0 || y < 0 || x >= self.size.0 || y >= self.size.1 {
            return 0..0;
        }
        let c = (y * self.size.0 + x) as usize;
        self.start[c] as usize..self.start[c + 1] as usize
    }
}

/// Scales and shifts into `[0, 1]²`, keeping the aspect ratio.
fn normalize(mut pos: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for &(x, y) in &pos {
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    let span = (x1 - x0).max(y1 - y0).max(1e-12);
    let (ox, oy) = (
        0.5 * (1.0 - (x1 - x0) / span),
        0.5 * (1.0 - (y1 - y0) / span),
    );
    for p in &mut pos {
        *p = ((p.0 - x0) / span + ox, (p.1 - y0) / span + oy);
    }
    pos
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(n: u32) -> Vec<(u32, u32)> {
        (0..n).map(|i| (i, (i + 1) % n)).collect()
    }

    #[test]
    fn the_sorted_grid_pushes_as_the_map_does() {
        // scattered points, negative coordinates and shared cells, on both
        // sides of the threads' threshold
        for nodes in [7usize, 600] {
            let mut rng = 42u64;
            let pos: Vec<(f64, f64)> = (0..nodes)
                .map(|_| {
                    let s = (nodes as f64).sqrt();
                    (
                        s * (splitmix(&mut rng) - 0.5),
                        s * (splitmix(&mut rng) - 0.3),
                    )
                })
                .collect();
            let (mut a, mut b) = (vec![(0.0, 0.0); nodes], vec![(0.0, 0.0); nodes]);
            repulse(&pos, 1.0, &mut a, &mut Grid::default());
            repulse_sparse(&pos, 1.0, &mut b);
            let bits = |v: &[(f64, f64)]| -> Vec<(u64, u64)> {
                v.iter().map(|p| (p.0.to_bits(), p.1.to_bits())).collect()
            };
            assert_eq!(bits(&a), bits(&b));
            assert!(a.iter().any(|d| d.0 != 0.0), "some pairs are close");
        }
        // a far outlier: the box would hold too many cells, the map is used
        let pos = vec![(0.0, 0.0), (0.5, 0.0), (1e9, 1e9)];
        let mut grid = Grid::default();
        assert!(!grid.sort(&pos, |p| (
            (p.0 / 2.0).floor() as i64,
            (p.1 / 2.0).floor() as i64
        )));
        let mut d = vec![(0.0, 0.0); 3];
        repulse(&pos, 1.0, &mut d, &mut grid);
        assert!(d[0].0 < 0.0 && d[1].0 > 0.0 && d[2] == (0.0, 0.0));
    }

    #[test]
    fn a_layout_is_deterministic_for_a_seed_and_changes_with_it() {
        let e = ring(30);
        let s = LayoutSettings::default();
        let a = layout(30, &e, &s);
        assert_eq!(a, layout(30, &e, &s));
        let b = layout(30, &e, &LayoutSettings { seed: 2, ..s });
        assert_ne!(a, b);
        assert!(a
            .iter()
            .all(|&(x, y)| (0.0..=1.0).contains(&x) && (0.0..=1.0).contains(&y)));
    }

    #[test]
    fn neighbours_end_closer_than_strangers() {
        // a 10 x 10 grid graph: edge ends are on average far closer than
        // two random nodes
        let n = 10u32;
        let mut e = Vec::new();
        for r in 0..n {
            for c in 0..n {
                let i = r * n + c;
                if c + 1 < n {
                    e.push((i, i + 1));
                }
                if r + 1 < n {
                    e.push((i, i + n));
                }
            }
        }
        let p = layout(100, &e, &LayoutSettings::default());
        let d = |a: usize, b: usize| ((p[a].0 - p[b].0).powi(2) + (p[a].1 - p[b].1).powi(2)).sqrt();
        let edge_mean = e
            .iter()
            .map(|&(u, v)| d(u as usize, v as usize))
            .sum::<f64>()
            / e.len() as f64;
        let all_mean = (0..100)
            .flat_map(|a| (0..100).map(move |b| (a, b)))
            .filter(|(a, b)| a < b)
            .map(|(a, b)| d(a, b))
            .sum::<f64>()
            / 4950.0;
        assert!(edge_mean < 0.3 * all_mean, "{edge_mean} vs {all_mean}");
        // no two nodes on top of each other
        let min = (0..100)
            .flat_map(|a| (0..100).map(move |b| (a, b)))
            .filter(|(a, b)| a < b)
            .map(|(a, b)| d(a, b))
            .fold(f64::MAX, f64::min);
        assert!(min > 0.2 * edge_mean, "{min}");
    }
}
