//! LU factorisation of a block-diagonal sparse matrix `I - c J_blocks`
//! whose blocks are small (the block-Jacobi Newton matrix of the closed
//! loop: one block per node, a few dozen states each).
//!
//! Each block is ordered by minimum degree on its symmetrised pattern and
//! its filled pattern computed once. A factorisation eliminates block by
//! block in one dense `b x b` scratch array (so no index search), touching
//! only the filled pattern, and copies the factors out along it; memory is
//! proportional to the fill. No pivoting: the elimination order is fixed
//! by the pattern. A pivot that is not finite or is tiny next to its
//! column is reported, and the caller falls back to a pivoting sparse LU.

/// Larger blocks are not handled here (the symbolic step is cubic in the
/// block size).
pub(crate) const MAX_BLOCK: usize = 400;

/// A pivot below this times the largest entry of its column (or not
/// finite) refuses the factorisation.
const PIVOT_TOLERANCE: f64 = 1e-10;

struct Block {
    /// global indices in elimination order
    idx: Vec<usize>,
    /// the positions `> k` in the filled pattern of row and column `k`
    /// (the pattern is symmetric) are `adj[adj_ptr[k] - base..adj_ptr[k +
    /// 1] - base]`, `base = adj_ptr[0]`; `adj_ptr` counts over all blocks
    /// (it indexes `lower` and `upper`)
    adj_ptr: Vec<usize>,
    adj: Vec<u16>,
    /// this block's entries of `BlockLu::load`
    load: std::ops::Range<usize>,
}

pub(crate) struct BlockLu {
    blocks: Vec<Block>,
    /// `(position in the Jacobian's values, row-major position in the
    /// block's scratch)` of every Jacobian entry inside a block
    load: Vec<(usize, u32)>,
    /// `1 / U_kk`, blocks one after the other in elimination order
    inv_diag: Vec<f64>,
    /// the factors along the filled pattern: `lower[p] = L_ik`,
    /// `upper[p] = U_ki` for `i = adj[p]`, `p` in row / column `k`'s range
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// the Jacobian values (in `load` order) and the `c` the current
    /// factors were made from: a block whose values and `c` are unchanged
    /// keeps its factors
    loaded: Vec<f64>,
    loaded_c: f64,
    /// dense scratch of the largest block (all zero between uses)
    scratch: Vec<f64>,
    work: Vec<f64>,
}

impl BlockLu {
    /// The structure for the entries of the CSC pattern `(cp, ri)` whose
    /// row and column lie in the same block (`block_of`, blocks listed in
    /// `blocks`). `None` if a block is larger than [`MAX_BLOCK`].
    pub(crate) fn new(
        cp: &[usize],
        ri: &[usize],
        blocks: &[Vec<usize>],
        block_of: &[u32],
    ) -> Option<Self> {
        if blocks.iter().any(|b| b.len() > MAX_BLOCK) {
            return None;
        }
        let n = block_of.len();
        // local position of every index within its block (before ordering)
        let mut local = vec![0usize; n];
        for b in blocks {
            for (k, &g) in b.iter().enumerate() {
                local[g] = k;
            }
        }
        // symmetrised local adjacency of each block
        let mut adjacency: Vec<Vec<Vec<bool>>> = blocks
            .iter()
            .map(|b| vec![vec![false; b.len()]; b.len()])
            .collect();
        // the block's entries, by block
        let mut entries: Vec<Vec<(usize, usize, usize)>> = vec![Vec::new(); blocks.len()];
        for col in 0..n {
            for (k, &row) in ri[cp[col]..cp[col + 1]].iter().enumerate() {
                let bl = block_of[col] as usize;
                if block_of[row] as usize == bl {
                    entries[bl].push((cp[col] + k, row, col));
                    if row != col {
                        let a = &mut adjacency[bl];
                        a[local[row]][local[col]] = true;
                        a[local[col]][local[row]] = true;
                    }
                }
            }
        }
        let mut out = Vec::with_capacity(blocks.len());
        let mut fill = 0;
        let mut load = Vec::new();
        // position of every global index in elimination order
        let mut pos = vec![0usize; n];
        for ((b, adj), ent) in blocks.iter().zip(adjacency).zip(&entries) {
            let (order, filled) = minimum_degree(adj);
            let size = b.len();
            let idx: Vec<usize> = order.iter().map(|&k| b[k]).collect();
            for (k, &g) in idx.iter().enumerate() {
                pos[g] = k;
            }
            let mut adj_ptr = vec![fill];
            let mut list = Vec::new();
            for k in 0..size {
                for j in k + 1..size {
                    if filled[order[k]][order[j]] {
                        list.push(j as u16);
                    }
                }
                adj_ptr.push(fill + list.len());
            }
            fill += list.len();
            let first = load.len();
            for &(j, row, col) in ent {
                load.push((j, (pos[row] * size + pos[col]) as u32));
            }
            out.push(Block {
                idx,
                adj_ptr,
                adj: list,
                load: first..load.len(),
            });
        }
        let largest = blocks.iter().map(Vec::len).max().unwrap_or(0);
        let n_load = load.len();
        Some(BlockLu {
            blocks: out,
            load,
            inv_diag: vec![0.0; n],
            lower: vec![0.0; fill],
            upper: vec![0.0; fill],
            loaded: vec![f64::NAN; n_load],
            loaded_c: f64::NAN,
            scratch: vec![0.0; largest * largest],
            work: vec![0.0; largest],
        })
    }

    /// Factorises `I - c J` (block part; `jac` the Jacobian's values in
    /// the pattern given to [`BlockLu::new`]). `false` if a pivot is not
    /// usable (the factors are then invalid).
    pub(crate) fn factor(&mut self, c: f64, jac: &[f64]) -> bool {
        let same_c = c.to_bits() == self.loaded_c.to_bits();
        self.loaded_c = c;
        let mut d = 0;
        for blk in &self.blocks {
            let b = blk.idx.len();
            // unchanged blocks keep their factors (a saturation switch
            // changes a few blocks)
            let mut same = same_c;
            for (&(j, _), old) in self.load[blk.load.clone()]
                .iter()
                .zip(&mut self.loaded[blk.load.clone()])
            {
                same &= jac[j].to_bits() == old.to_bits();
                *old = jac[j];
            }
            if same {
                d += b;
                continue;
            }
            let a = &mut self.scratch[..b * b];
            for &(j, p) in &self.load[blk.load.clone()] {
                a[p as usize] = -c * jac[j];
            }
            for k in 0..b {
                a[k * b + k] += 1.0;
            }
            let base = blk.adj_ptr[0];
            let mut ok = true;
            for k in 0..b {
                let (s, e) = (blk.adj_ptr[k] - base, blk.adj_ptr[k + 1] - base);
                let nb = &blk.adj[s..e];
                let pivot = a[k * b + k];
                let col_max = nb
                    .iter()
                    .map(|&i| a[i as usize * b + k].abs())
                    .fold(pivot.abs(), f64::max);
                if !pivot.is_finite() || pivot.abs() <= PIVOT_TOLERANCE * col_max {
                    ok = false;
                    break;
                }
                let inv = 1.0 / pivot;
                for &i in nb {
                    let i = i as usize;
                    let l = a[i * b + k] * inv;
                    a[i * b + k] = l;
                    if l != 0.0 {
                        for &j in nb {
                            let j = j as usize;
                            a[i * b + j] -= l * a[k * b + j];
                        }
                    }
                }
                self.inv_diag[d + k] = inv;
                for (q, &i) in nb.iter().enumerate() {
                    let i = i as usize;
                    self.lower[base + s + q] = a[i * b + k];
                    self.upper[base + s + q] = a[k * b + i];
                }
            }
            // back to zero: only the filled pattern was written
            for k in 0..b {
                a[k * b + k] = 0.0;
                for &i in &blk.adj[blk.adj_ptr[k] - base..blk.adj_ptr[k + 1] - base] {
                    let i = i as usize;
                    a[i * b + k] = 0.0;
                    a[k * b + i] = 0.0;
                }
            }
            if !ok {
                self.loaded_c = f64::NAN;
                return false;
            }
            d += b;
        }
        true
    }

    /// Solves `(L U) x = rhs` in place.
    pub(crate) fn solve(&mut self, rhs: &mut [f64]) {
        let mut d = 0;
        for blk in &self.blocks {
            let b = blk.idx.len();
            let base = blk.adj_ptr[0];
            let y = &mut self.work[..b];
            for (yk, &g) in y.iter_mut().zip(&blk.idx) {
                *yk = rhs[g];
            }
            for k in 0..b {
                let yk = y[k];
                if yk != 0.0 {
                    let (s, e) = (blk.adj_ptr[k], blk.adj_ptr[k + 1]);
                    for (&i, &l) in blk.adj[s - base..e - base].iter().zip(&self.lower[s..e]) {
                        y[i as usize] -= l * yk;
                    }
                }
            }
            for k in (0..b).rev() {
                let (s, e) = (blk.adj_ptr[k], blk.adj_ptr[k + 1]);
                let mut acc = y[k];
                for (&j, &u) in blk.adj[s - base..e - base].iter().zip(&self.upper[s..e]) {
                    acc -= u * y[j as usize];
                }
                y[k] = acc * self.inv_diag[d + k];
            }
            for (&yk, &g) in y.iter().zip(&blk.idx) {
                rhs[g] = yk;
            }
            d += b;
        }
    }
}

/// Minimum-degree elimination order of a small symmetric pattern and the
/// filled pattern it produces (`filled[u][v]` for original positions;
/// ties by the lower position, so the order is deterministic).
fn minimum_degree(mut adj: Vec<Vec<bool>>) -> (Vec<usize>, Vec<Vec<bool>>) {
    let b = adj.len();
    let mut done = vec![false; b];
    let mut order = Vec::with_capacity(b);
    for _ in 0..b {
        let v = (0..b)
            .filter(|&v| !done[v])
            .min_by_key(|&v| (0..b).filter(|&u| !done[u] && adj[v][u]).count())
            .expect("a node is left");
        let nbrs: Vec<usize> = (0..b).filter(|&u| !done[u] && adj[v][u]).collect();
        for &x in &nbrs {
            for &y in &nbrs {
                if x != y {
                    adj[x][y] = true;
                }
            }
        }
        done[v] = true;
        order.push(v);
    }
    (order, adj)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random block-diagonal matrix with a dominant diagonal: the
    /// factorisation solves it to rounding.
    #[test]
    fn solves_block_diagonal_systems() {
        let n = 30;
        let blocks: Vec<Vec<usize>> = vec![
            (0..n).step_by(3).collect(),
            (1..n).step_by(3).collect(),
            (2..n).step_by(3).collect(),
        ];
        let mut block_of = vec![0u32; n];
        for (b, idx) in blocks.iter().enumerate() {
            for &g in idx {
                block_of[g] = b as u32;
            }
        }
        // CSC pattern: diagonal, a chain inside each block, one arrow hub
        // per block, and couplings across blocks (ignored by the LU)
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            ((seed >> 33) as f64 / (1u64 << 31) as f64) - 0.5
        };
        for g in 0..n {
            cols[g].push((g, -4.0 + rnd()));
            if g + 3 < n {
                cols[g].push((g + 3, rnd()));
                cols[g + 3].push((g, rnd()));
            }
            if g >= 3 && g % 3 == g / 3 % 3 {
                cols[g].push((g % 3, rnd()));
                cols[g % 3].push((g, rnd()));
            }
            if g + 1 < n {
                cols[g].push((g + 1, rnd()));
            }
        }
        let mut cp = vec![0];
        let mut ri = Vec::new();
        let mut vals = Vec::new();
        for c in &mut cols {
            c.sort_by_key(|e| e.0);
            c.dedup_by_key(|e| e.0);
            for &(r, v) in c.iter() {
                ri.push(r);
                vals.push(v);
            }
            cp.push(ri.len());
        }
        let mut lu = BlockLu::new(&cp, &ri, &blocks, &block_of).unwrap();
        let c = 0.7;
        assert!(lu.factor(c, &vals));
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        // b = (I - c J_blocks) x
        let mut b = x.clone();
        for col in 0..n {
            for k in cp[col]..cp[col + 1] {
                if block_of[ri[k]] == block_of[col] {
                    b[ri[k]] -= c * vals[k] * x[col];
                }
            }
        }
        lu.solve(&mut b);
        for (u, v) in b.iter().zip(&x) {
            assert!((u - v).abs() < 1e-12, "{u} vs {v}");
        }
        // a zero pivot is refused: J = I on the diagonal and c = 1 leave
        // every diagonal entry of I - c J at zero
        let mut sing = vals.clone();
        for col in 0..n {
            for k in cp[col]..cp[col + 1] {
                if ri[k] == col {
                    sing[k] = 1.0;
                }
            }
        }
        assert!(!lu.factor(1.0, &sing));
        assert!(!lu.factor(f64::NAN, &vals));
    }
}
