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
//!
//! The triangular solves run four blocks at a time, their updates
//! interleaved ([`Group`]): a block's substitution is a chain of dependent
//! updates, and interleaving independent chains lets the processor overlap
//! them. On the paper's example this took the whole integration from
//! 28.2–29.3 to 24.9–26.3 ms at 47 nodes and from 6.31–6.44 to 5.55–5.73 s
//! at 10,000 nodes, with the same bits.

/// Larger blocks are not handled here: the ordering costs about `b^2`
/// plus `fill b / 64` word operations per block and the dense scratch
/// `b^2` values, and such blocks (the traditional observer beyond 200
/// nodes) fill in so much that faer's sparse LU is the better tool.
pub(crate) const MAX_BLOCK: usize = 400;

/// A pivot below this times the largest entry of its column (or not
/// finite) refuses the factorisation.
const PIVOT_TOLERANCE: f64 = 1e-10;

struct Block {
    /// global indices in elimination order (32 bits: the gathers and
    /// scatters of a solve read them for every state)
    idx: Vec<u32>,
    /// the positions `> k` in the filled pattern of row and column `k`
    /// (the pattern is symmetric) are `adj[adj_ptr[k] - base..adj_ptr[k +
    /// 1] - base]`, `base = adj_ptr[0]`; `adj_ptr` counts over the part's
    /// blocks
    adj_ptr: Vec<usize>,
    adj: Vec<u16>,
    /// where the entry of `L` at position `p` (row `adj[p]` of column `k`)
    /// and the entry of `U / U_kk` at its transpose are stored in the
    /// part's `lower` and `back`: the places of their updates in the
    /// group's interleaved substitutions
    lower_at: Vec<u32>,
    back_at: Vec<u32>,
    /// this block's entries of `Part::load`
    load: std::ops::Range<usize>,
}

/// Blocks per group of interleaved substitutions (see [`Group`]).
const GROUP: usize = 4;

/// Consecutive blocks whose triangular solves run interleaved.
///
/// A substitution is a chain of dependent updates `y_i -= l y_k` (each
/// waits for the one that produced `y_k`), so one block's solve is bound
/// by the latency of that chain, not by the processor's throughput. The
/// blocks are independent: the forward substitutions of a group's blocks
/// are merged into one flat list, one update of each block in turn
/// (`y[fwd_row[e]] -= lower[e] * y[fwd_src[e]]` over the group's
/// concatenated entries), and the backward ones alike, so the processor
/// overlaps the chains. Each block's updates keep their order, so the
/// result has the same bits as block by block.
struct Group {
    /// the part's blocks in the group
    blocks: std::ops::Range<usize>,
    /// the updates (both substitutions have one per filled position)
    ops: std::ops::Range<usize>,
    /// the group's first position in `inv_diag`, and its size
    diag: usize,
    dim: usize,
}

/// The order of a round-robin merge of lists of the given lengths: `(list,
/// position in it)`, one from each unfinished list in turn.
fn round_robin(lens: &[usize]) -> Vec<(usize, usize)> {
    let longest = lens.iter().copied().max().unwrap_or(0);
    let mut out = Vec::with_capacity(lens.iter().sum());
    for q in 0..longest {
        for (b, &len) in lens.iter().enumerate() {
            if q < len {
                out.push((b, q));
            }
        }
    }
    out
}

/// A block's structure before it is placed in a part.
struct Built {
    idx: Vec<usize>,
    /// from 0
    adj_ptr: Vec<usize>,
    adj: Vec<u16>,
    load: Vec<(usize, u32)>,
}

/// Blocks per piece of the symbolic analysis on the team's threads.
const BUILD_PIECE: usize = 64;

/// Every block's symbolic analysis ([`build_block`]), in pieces of
/// consecutive blocks on the team's threads (each block's result depends
/// on its own entries alone, so the same for any number of threads); at
/// 10,000 nodes it was about a seventh of what the leading thread of a
/// run executed alone.
fn build_blocks(
    cp: &[usize],
    ri: &[usize],
    blocks: &[Vec<usize>],
    block_of: &[u32],
    local: &[usize],
) -> Vec<Built> {
    let pieces: Vec<std::sync::Mutex<Vec<Built>>> = (0..blocks.len().div_ceil(BUILD_PIECE))
        .map(|_| std::sync::Mutex::new(Vec::new()))
        .collect();
    crate::team::pieces(pieces.len(), &|c| {
        let mut scratch = BuildScratch::default();
        let range = c * BUILD_PIECE..((c + 1) * BUILD_PIECE).min(blocks.len());
        let mine: Vec<Built> = range
            .map(|bl| build_block(cp, ri, bl, &blocks[bl], block_of, local, &mut scratch))
            .collect();
        *pieces[c].lock().expect("a piece is built by one thread") = mine;
    });
    pieces
        .into_iter()
        .flat_map(|p| p.into_inner().expect("no thread panicked"))
        .collect()
}

/// Scratch of one block's symbolic analysis: its symmetrised pattern as
/// bit-set rows (then the filled one), its entries, the elimination order
/// and the inverse of that order.
#[derive(Default)]
struct BuildScratch {
    rows: Vec<u64>,
    entries: Vec<(usize, usize, usize)>,
    order: Vec<usize>,
    pos: Vec<usize>,
}

/// Block `bl` (global indices `b`, `local[g]` the position of `g` in
/// `b`): its elimination order by minimum degree, the filled pattern in
/// that order, and where each of its Jacobian entries goes.
fn build_block(
    cp: &[usize],
    ri: &[usize],
    bl: usize,
    b: &[usize],
    block_of: &[u32],
    local: &[usize],
    s: &mut BuildScratch,
) -> Built {
    let size = b.len();
    let w = size.div_ceil(64).max(1);
    let BuildScratch {
        rows,
        entries,
        order,
        pos,
    } = s;
    rows.clear();
    rows.resize(size * w, 0);
    entries.clear();
    for &col in b {
        for (k, &row) in ri[cp[col]..cp[col + 1]].iter().enumerate() {
            if block_of[row] as usize == bl {
                entries.push((cp[col] + k, row, col));
                if row != col {
                    let (u, v) = (local[row], local[col]);
                    rows[u * w + v / 64] |= 1 << (v % 64);
                    rows[v * w + u / 64] |= 1 << (u % 64);
                }
            }
        }
    }
    minimum_degree(rows, size, order);
    let idx: Vec<usize> = order.iter().map(|&k| b[k]).collect();
    // position in elimination order of every local index
    pos.clear();
    pos.resize(size, 0);
    for (k, &o) in order.iter().enumerate() {
        pos[o] = k;
    }
    let mut adj_ptr = Vec::with_capacity(size + 1);
    adj_ptr.push(0);
    let mut list = Vec::new();
    for k in 0..size {
        let r = &rows[order[k] * w..order[k] * w + w];
        for (j, &v) in order.iter().enumerate().skip(k + 1) {
            if r[v / 64] >> (v % 64) & 1 == 1 {
                list.push(j as u16);
            }
        }
        adj_ptr.push(list.len());
    }
    let load = entries
        .iter()
        .map(|&(j, row, col)| (j, (pos[local[row]] * size + pos[local[col]]) as u32))
        .collect();
    Built {
        idx,
        adj_ptr,
        adj: list,
        load,
    }
}

/// Consecutive blocks with their own storage (parts are factorised and
/// solved independently, on different threads when there are several).
struct Part {
    blocks: Vec<Block>,
    groups: Vec<Group>,
    /// the groups' interleaved substitutions, in group-local positions
    /// (the forward one reads `lower`, the backward one `back`, in this
    /// order)
    fwd_row: Vec<u16>,
    fwd_src: Vec<u16>,
    bwd_row: Vec<u16>,
    bwd_col: Vec<u16>,
    /// `(position in the Jacobian's values, row-major position in the
    /// block's scratch)` of every Jacobian entry inside a block
    load: Vec<(usize, u32)>,
    /// `1 / U_kk`, blocks one after the other in elimination order
    inv_diag: Vec<f64>,
    /// the factors along the filled pattern: `lower[lower_at[p]] = L_ik`
    /// for `i = adj[p]`, `p` in column `k`'s range; `back[back_at[p]] =
    /// U_ki / U_kk` (each in its substitution's order)
    lower: Vec<f64>,
    back: Vec<f64>,
    /// the Jacobian values (in `load` order) and the `c` the current
    /// factors were made from: a block whose values and `c` are unchanged
    /// keeps its factors
    loaded: Vec<f64>,
    loaded_c: f64,
    /// dense scratch of the largest block (all zero between uses)
    scratch: Vec<f64>,
    /// each block's part of the norm of the last fused correction
    sums: Vec<f64>,
    work: Vec<f64>,
}

/// The inputs of [`BlockLu::correct`].
pub(crate) struct Correction<'a> {
    pub c: f64,
    pub f: &'a [f64],
    pub psi: &'a [f64],
    pub inv_scale: &'a [f64],
}

pub(crate) struct BlockLu {
    parts: Vec<Part>,
}

/// A solve costs about `2 fill + n` operations; below this one thread
/// solves. With the team's spinning threads a split solve pays from a few
/// tens of thousands (the 300-node example, about 47,000: 0.27 s on one
/// thread, 0.19 s on two).
const PARALLEL_WORK: usize = 20_000;

/// Parts per thread of the team.
const PARTS_PER_THREAD: usize = 4;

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
        Self::with_group(cp, ri, blocks, block_of, GROUP)
    }

    /// [`BlockLu::new`] with `group` blocks per interleaved solve.
    fn with_group(
        cp: &[usize],
        ri: &[usize],
        blocks: &[Vec<usize>],
        block_of: &[u32],
        group: usize,
    ) -> Option<Self> {
        if blocks.iter().any(|b| b.len() > MAX_BLOCK) || block_of.len() > u32::MAX as usize {
            return None;
        }
        let n = block_of.len();
        // the parallel solve relies on every index lying in one block
        let mut seen = vec![false; n];
        for (k, b) in blocks.iter().enumerate() {
            for &g in b {
                if g >= n || seen[g] || block_of[g] as usize != k {
                    return None;
                }
                seen[g] = true;
            }
        }
        if seen.contains(&false) {
            return None;
        }
        // local position of every index within its block (before ordering)
        let mut local = vec![0usize; n];
        for b in blocks {
            for (k, &g) in b.iter().enumerate() {
                local[g] = k;
            }
        }
        let built = build_blocks(cp, ri, blocks, block_of, &local);
        // parts of about equal fill when a split pays
        let fill: usize = built.iter().map(|b| b.adj.len()).sum();
        // several parts per thread, taken by whichever thread is free
        let threads = crate::team::parts();
        let count = if threads > 1 && 2 * fill + n >= PARALLEL_WORK {
            PARTS_PER_THREAD * threads
        } else {
            1
        };
        let mut parts = Vec::with_capacity(count);
        let mut rest = built.into_iter().peekable();
        let mut done = 0;
        for k in 0..count {
            let target = fill * (k + 1) / count;
            let mut mine = Vec::new();
            while let Some(b) = rest.peek() {
                if k + 1 < count && done + b.adj.len() > target && !mine.is_empty() {
                    break;
                }
                done += b.adj.len();
                mine.push(rest.next().expect("peeked"));
            }
            parts.push(Part::new(mine, group));
        }
        Some(BlockLu { parts })
    }

    /// Factorises `I - c J` (block part; `jac` the Jacobian's values in
    /// the pattern given to [`BlockLu::new`]). `false` if a pivot is not
    /// usable (the factors are then invalid).
    pub(crate) fn factor(&mut self, c: f64, jac: &[f64]) -> bool {
        if self.parts.len() == 1 {
            return self.parts[0].factor(c, jac);
        }
        // every part runs (no short cut), so each knows its own state
        let ok = std::sync::atomic::AtomicBool::new(true);
        let parts: Vec<std::sync::Mutex<&mut Part>> =
            self.parts.iter_mut().map(std::sync::Mutex::new).collect();
        crate::team::pieces(parts.len(), &|k| {
            let mut p = parts[k].lock().expect("a part is locked by one thread");
            if !p.factor(c, jac) {
                ok.store(false, std::sync::atomic::Ordering::Relaxed);
            }
        });
        ok.into_inner()
    }

    /// One Newton correction in a single pass over the blocks: `dy = (L
    /// U)^-1 (c f - psi - dcorr)`, then `y += dy`, `dcorr += dy`; returns
    /// the sum of `(dy_i w_i)^2` (added block after block, so the same
    /// bits for any number of parts), or `None` if `f` is not finite
    /// (`y` and `dcorr` are then garbage).
    pub(crate) fn correct(
        &mut self,
        x: &Correction<'_>,
        y: &mut [f64],
        dcorr: &mut [f64],
    ) -> Option<f64> {
        let (yv, dv) = (
            crate::team::Disjoint::new(y),
            crate::team::Disjoint::new(dcorr),
        );
        let finite = std::sync::atomic::AtomicBool::new(true);
        let parts: Vec<std::sync::Mutex<&mut Part>> =
            self.parts.iter_mut().map(std::sync::Mutex::new).collect();
        crate::team::pieces(parts.len(), &|k| {
            let mut p = parts[k].lock().expect("a part is locked by one thread");
            if !p.correct(x, &yv, &dv) {
                finite.store(false, std::sync::atomic::Ordering::Relaxed);
            }
        });
        let sum = self.parts.iter().flat_map(|p| &p.sums).sum();
        finite.into_inner().then_some(sum)
    }

    /// The order of [`BlockLu::solve_ordered`]: position `p` holds the
    /// state `order()[p]` (the parts, their groups and blocks one after
    /// the other, each block in its elimination order).
    pub(crate) fn order(&self) -> Vec<usize> {
        self.parts
            .iter()
            .flat_map(|p| {
                p.blocks
                    .iter()
                    .flat_map(|b| b.idx.iter().map(|&i| i as usize))
            })
            .collect()
    }

    /// [`BlockLu::solve`] of a vector held in [`BlockLu::order`]: the
    /// same substitutions with the same bits, without the gathers and
    /// scatters between the state's order and the blocks'.
    pub(crate) fn solve_ordered(&self, y: &mut [f64]) {
        if self.parts.len() == 1 {
            self.parts[0].solve_in_place(y);
            return;
        }
        let mut bounds = vec![0];
        for p in &self.parts {
            bounds.push(bounds[bounds.len() - 1] + p.groups.iter().map(|g| g.dim).sum::<usize>());
        }
        let view = crate::team::Disjoint::new(y);
        let parts = &self.parts;
        crate::team::pieces(parts.len(), &|k| {
            // SAFETY: the parts' ranges are disjoint, each run once.
            parts[k].solve_in_place(unsafe { view.range(bounds[k]..bounds[k + 1]) });
        });
    }

    /// Solves `(L U) x = rhs` in place.
    pub(crate) fn solve(&mut self, rhs: &mut [f64]) {
        let view = crate::team::Disjoint::new(rhs);
        if self.parts.len() == 1 {
            self.parts[0].solve_shared(&view);
            return;
        }
        let parts: Vec<std::sync::Mutex<&mut Part>> =
            self.parts.iter_mut().map(std::sync::Mutex::new).collect();
        crate::team::pieces(parts.len(), &|k| {
            let mut p = parts[k].lock().expect("a part is locked by one thread");
            p.solve_shared(&view);
        });
    }
}

impl Part {
    fn new(built: Vec<Built>, group: usize) -> Self {
        let mut blocks = Vec::with_capacity(built.len());
        let mut load = Vec::new();
        let mut fill = 0;
        let mut dim = 0;
        // each block's substitutions in block-local positions
        let mut fwd: Vec<Vec<(u16, u16)>> = Vec::with_capacity(built.len());
        let mut bwd: Vec<Vec<(u16, u16)>> = Vec::with_capacity(built.len());
        for b in built {
            let first = load.len();
            load.extend(b.load);
            dim += b.idx.len();
            let m = b.adj.len();
            let mut src = vec![0u16; m];
            for k in 0..b.idx.len() {
                src[b.adj_ptr[k]..b.adj_ptr[k + 1]].fill(k as u16);
            }
            // the entries of U by column descending, rows ascending within
            // (a counting sort: positions come by row ascending already)
            let size = b.idx.len();
            let mut next = vec![0usize; size];
            for &j in &b.adj {
                next[j as usize] += 1;
            }
            let mut at = 0;
            for c in next.iter_mut().rev() {
                let count = *c;
                *c = at;
                at += count;
            }
            let mut by_col = vec![0usize; m];
            for (p, &j) in b.adj.iter().enumerate() {
                by_col[next[j as usize]] = p;
                next[j as usize] += 1;
            }
            let mut back_at = vec![0u32; m];
            for (e, &p) in by_col.iter().enumerate() {
                back_at[p] = e as u32;
            }
            fwd.push(b.adj.iter().zip(&src).map(|(&i, &k)| (i, k)).collect());
            bwd.push(by_col.iter().map(|&p| (src[p], b.adj[p])).collect());
            let adj_ptr = b.adj_ptr.iter().map(|p| p + fill).collect();
            fill += m;
            blocks.push(Block {
                idx: b.idx.iter().map(|&g| g as u32).collect(),
                adj_ptr,
                adj: b.adj,
                lower_at: Vec::new(),
                back_at,
                load: first..load.len(),
            });
        }
        let mut part = Part {
            groups: Vec::new(),
            fwd_row: Vec::with_capacity(fill),
            fwd_src: Vec::with_capacity(fill),
            bwd_row: Vec::with_capacity(fill),
            bwd_col: Vec::with_capacity(fill),
            inv_diag: vec![0.0; dim],
            lower: vec![0.0; fill],
            back: vec![0.0; fill],
            loaded: vec![f64::NAN; load.len()],
            loaded_c: f64::NAN,
            scratch: Vec::new(),
            sums: vec![0.0; blocks.len()],
            work: Vec::new(),
            load,
            blocks,
        };
        part.interleave(&fwd, &bwd, group.max(1));
        part
    }

    /// Groups the blocks by `group` and merges each group's
    /// substitutions round-robin ([`Group`]), placing every factor entry
    /// where its update reads it.
    fn interleave(&mut self, fwd: &[Vec<(u16, u16)>], bwd: &[Vec<(u16, u16)>], group: usize) {
        let (mut diag, mut largest, mut widest) = (0, 0, 0);
        for first in (0..self.blocks.len()).step_by(group) {
            let range = first..(first + group).min(self.blocks.len());
            let start = self.fwd_row.len();
            // each block's offset in the group's concatenated entries
            let mut offset = Vec::with_capacity(range.len());
            let mut dim = 0;
            for blk in &self.blocks[range.clone()] {
                offset.push(dim as u16);
                largest = largest.max(blk.idx.len());
                dim += blk.idx.len();
            }
            let lens: Vec<usize> = fwd[range.clone()].iter().map(Vec::len).collect();
            for blk in &mut self.blocks[range.clone()] {
                blk.lower_at = vec![0; blk.adj.len()];
            }
            let order = round_robin(&lens);
            for (e, &(b, q)) in order.iter().enumerate() {
                let (o, at) = (offset[b], (start + e) as u32);
                let (i, k) = fwd[first + b][q];
                self.fwd_row.push(o + i);
                self.fwd_src.push(o + k);
                self.blocks[first + b].lower_at[q] = at;
            }
            // the backward lists: `back_at` held each entry's place in its
            // block's list
            let mut place = vec![Vec::new(); range.len()];
            for (e, &(b, q)) in order.iter().enumerate() {
                let (o, at) = (offset[b], (start + e) as u32);
                let (i, k) = bwd[first + b][q];
                self.bwd_row.push(o + i);
                self.bwd_col.push(o + k);
                place[b].push(at);
            }
            for (b, blk) in self.blocks[range.clone()].iter_mut().enumerate() {
                for a in &mut blk.back_at {
                    *a = place[b][*a as usize];
                }
            }
            let ops = start..self.fwd_row.len();
            // what `solve_group` indexes without checks
            let within = |v: &[u16]| v[ops.clone()].iter().all(|&i| (i as usize) < dim);
            assert!(
                within(&self.fwd_row)
                    && within(&self.fwd_src)
                    && within(&self.bwd_row)
                    && within(&self.bwd_col),
                "a substitution's index beyond its group"
            );
            self.groups.push(Group {
                blocks: range,
                ops,
                diag,
                dim,
            });
            diag += dim;
            widest = widest.max(dim);
        }
        self.scratch = vec![0.0; largest * largest];
        self.work = vec![0.0; widest];
    }

    fn factor(&mut self, c: f64, jac: &[f64]) -> bool {
        crate::wide::pick!(self.factor_avx2(c, jac), self.factor_base(c, jac))
    }

    crate::wide::twice! {
        /// The body of [`Self::factor`], compiled twice ([`crate::wide`]).
        fn factor_base / factor_avx2(&mut self, c: f64, jac: &[f64]) -> bool {
            let same_c = c.to_bits() == self.loaded_c.to_bits();
            self.loaded_c = c;
            let mut d = 0;
            for blk in &self.blocks {
                let b = blk.idx.len();
                let (load, loaded) = (
                    &self.load[blk.load.clone()],
                    &mut self.loaded[blk.load.clone()],
                );
                // unchanged blocks keep their factors (a saturation switch
                // changes a few blocks); with a new `c` every block is new
                if same_c {
                    let mut same = true;
                    for (&(j, _), old) in load.iter().zip(loaded.iter_mut()) {
                        same &= jac[j].to_bits() == old.to_bits();
                        *old = jac[j];
                    }
                    if same {
                        d += b;
                        continue;
                    }
                }
                let a = &mut self.scratch[..b * b];
                // the values kept and the matrix loaded in one pass
                for (&(j, p), old) in load.iter().zip(loaded.iter_mut()) {
                    *old = jac[j];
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
                        self.lower[blk.lower_at[s + q] as usize] = a[i * b + k];
                        self.back[blk.back_at[s + q] as usize] = a[k * b + i] * inv;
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
    }

    /// `y <- (L U)^-1 y` for one group (`y` its blocks' entries in
    /// elimination order, one block after the other).
    ///
    /// Both substitutions are flat lists of updates (no loop per column,
    /// whose short and varying lengths would make the processor mispredict
    /// a branch at nearly every column), with the group's blocks
    /// interleaved ([`Group`]). Their indices are checked once, when the
    /// lists are made, not at every update: that took the 47-node run's
    /// group solves from 66.4 M instructions to 41.8 M.
    fn solve_group(&self, g: &Group, y: &mut [f64]) {
        crate::wide::pick!(self.solve_group_avx2(g, y), self.solve_group_base(g, y))
    }

    crate::wide::twice! {
        /// The body of [`Self::solve_group`], compiled twice ([`crate::wide`]).
        fn solve_group_base / solve_group_avx2(&self, g: &Group, y: &mut [f64]) {
            let y = &mut y[..g.dim];
            let ops = g.ops.clone();
            let (rows, srcs) = (&self.fwd_row[ops.clone()], &self.fwd_src[ops.clone()]);
            for ((&i, &k), &l) in rows.iter().zip(srcs).zip(&self.lower[ops.clone()]) {
                // SAFETY: `interleave` checked every index of the group's
                // lists against its `dim`, the length of `y`.
                unsafe {
                    *y.get_unchecked_mut(i as usize) -= l * *y.get_unchecked(k as usize);
                }
            }
            for (yk, &inv) in y.iter_mut().zip(&self.inv_diag[g.diag..]) {
                *yk *= inv;
            }
            let (rows, cols) = (&self.bwd_row[ops.clone()], &self.bwd_col[ops.clone()]);
            for ((&i, &k), &u) in rows.iter().zip(cols).zip(&self.back[ops]) {
                // SAFETY: as above.
                unsafe {
                    *y.get_unchecked_mut(i as usize) -= u * *y.get_unchecked(k as usize);
                }
            }
        }
    }

    /// [`BlockLu::correct`] for this part's blocks; `false` if `f` is not
    /// finite there.
    fn correct(
        &mut self,
        x: &Correction<'_>,
        y: &crate::team::Disjoint<'_>,
        dcorr: &crate::team::Disjoint<'_>,
    ) -> bool {
        crate::wide::pick!(
            self.correct_avx2(x, y, dcorr),
            self.correct_base(x, y, dcorr)
        )
    }

    crate::wide::twice! {
        /// The body of [`Self::correct`], compiled twice ([`crate::wide`]).
        fn correct_base / correct_avx2(
            &mut self,
            x: &Correction<'_>,
            y: &crate::team::Disjoint<'_>,
            dcorr: &crate::team::Disjoint<'_>,
        ) -> bool {
            let mut work = std::mem::take(&mut self.work);
            let mut sums = std::mem::take(&mut self.sums);
            let mut finite = true;
            for g in &self.groups {
                let w = &mut work[..g.dim];
                let mut at = 0;
                for blk in &self.blocks[g.blocks.clone()] {
                    for (wk, &i) in w[at..].iter_mut().zip(&blk.idx) {
                        let i = i as usize;
                        let f = x.f[i];
                        finite &= f.is_finite();
                        // SAFETY: index `i` belongs to this block alone, and
                        // the block to this part alone.
                        *wk = x.c * f - x.psi[i] - unsafe { *dcorr.at(i) };
                    }
                    at += blk.idx.len();
                }
                self.solve_group(g, w);
                let mut at = 0;
                for (blk, sum) in self.blocks[g.blocks.clone()]
                    .iter()
                    .zip(&mut sums[g.blocks.clone()])
                {
                    let mut s = 0.0;
                    for (&v, &i) in w[at..].iter().zip(&blk.idx) {
                        let i = i as usize;
                        let e = v * x.inv_scale[i];
                        s += e * e;
                        // SAFETY: as above.
                        unsafe {
                            *y.at(i) += v;
                            *dcorr.at(i) += v;
                        }
                    }
                    *sum = s;
                    at += blk.idx.len();
                }
            }
            self.work = work;
            self.sums = sums;
            finite
        }
    }

    /// This part's groups solved in place in `y`, its entries in
    /// [`BlockLu::order`].
    fn solve_in_place(&self, y: &mut [f64]) {
        let mut at = 0;
        for g in &self.groups {
            self.solve_group(g, &mut y[at..at + g.dim]);
            at += g.dim;
        }
    }

    /// Solves in place in the global vector shared with the other parts:
    /// a part reads and writes only the indices of its own blocks (the
    /// blocks partition the state, checked by the caller of
    /// [`BlockLu::new`]).
    fn solve_shared(&mut self, rhs: &crate::team::Disjoint<'_>) {
        let mut work = std::mem::take(&mut self.work);
        for g in &self.groups {
            let y = &mut work[..g.dim];
            let idx = self.blocks[g.blocks.clone()].iter().flat_map(|b| &b.idx);
            for (yk, &i) in y.iter_mut().zip(idx.clone()) {
                // SAFETY: index `i` belongs to this block alone, and the
                // block to this part alone.
                *yk = unsafe { *rhs.at(i as usize) };
            }
            self.solve_group(g, y);
            for (&yk, &i) in y.iter().zip(idx) {
                // SAFETY: as above.
                unsafe { *rhs.at(i as usize) = yk };
            }
        }
        self.work = work;
    }
}

/// Minimum-degree elimination order of a small symmetric pattern, into
/// `order`, with its fill: `rows` holds the pattern as bit sets (`b` rows
/// of `b.div_ceil(64)` words, no diagonal bits) and is left holding the
/// filled pattern (the original entries and every fill entry, both
/// ways). Ties go to the lower position, so the order is deterministic.
/// Degrees are kept up to date: eliminating `v` changes only those of its
/// neighbours, so the order costs about `b^2` plus `fill * b / 64` word
/// operations.
fn minimum_degree(rows: &mut [u64], b: usize, order: &mut Vec<usize>) {
    let w = b.div_ceil(64).max(1);
    debug_assert_eq!(rows.len(), b * w);
    let mut alive = vec![0u64; w];
    for v in 0..b {
        alive[v / 64] |= 1 << (v % 64);
    }
    let degree = |rows: &[u64], alive: &[u64], v: usize| -> u32 {
        rows[v * w..v * w + w]
            .iter()
            .zip(alive)
            .map(|(r, a)| (r & a).count_ones())
            .sum()
    };
    let mut deg: Vec<u32> = (0..b).map(|v| degree(rows, &alive, v)).collect();
    order.clear();
    let mut nbrs = vec![0u64; w];
    for _ in 0..b {
        let mut v = usize::MAX;
        for u in 0..b {
            if alive[u / 64] >> (u % 64) & 1 == 1 && (v == usize::MAX || deg[u] < deg[v]) {
                v = u;
            }
        }
        for (nb, (r, a)) in nbrs
            .iter_mut()
            .zip(rows[v * w..v * w + w].iter().zip(&alive))
        {
            *nb = r & a;
        }
        alive[v / 64] &= !(1 << (v % 64));
        order.push(v);
        // the neighbours become a clique
        for (word, &bits) in nbrs.iter().enumerate() {
            let mut bits = bits;
            while bits != 0 {
                let x = word * 64 + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                for (r, nb) in rows[x * w..x * w + w].iter_mut().zip(&nbrs) {
                    *r |= nb;
                }
                rows[x * w + x / 64] &= !(1 << (x % 64));
                deg[x] = degree(rows, &alive, x);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A CSC matrix with `blocks` interleaved blocks over `n` indices
    /// (index `g` in block `g % blocks`): a dominant diagonal, a chain
    /// inside each block, an arrow hub per block, and couplings across
    /// blocks (which the block LU ignores).
    struct Problem {
        cp: Vec<usize>,
        ri: Vec<usize>,
        vals: Vec<f64>,
        blocks: Vec<Vec<usize>>,
        block_of: Vec<u32>,
    }

    fn problem(n: usize, nb: usize, seed: u64) -> Problem {
        let blocks: Vec<Vec<usize>> = (0..nb).map(|b| (b..n).step_by(nb).collect()).collect();
        let block_of: Vec<u32> = (0..n).map(|g| (g % nb) as u32).collect();
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        let mut seed = seed;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            ((seed >> 33) as f64 / (1u64 << 31) as f64) - 0.5
        };
        for g in 0..n {
            cols[g].push((g, -4.0 + rnd()));
            if g + nb < n {
                cols[g].push((g + nb, rnd()));
                cols[g + nb].push((g, rnd()));
            }
            if g >= nb && (g / nb) % 3 == 0 {
                cols[g].push((g % nb, rnd()));
                cols[g % nb].push((g, rnd()));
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
        Problem {
            cp,
            ri,
            vals,
            blocks,
            block_of,
        }
    }

    /// `(I - c J_blocks) x`.
    fn apply(p: &Problem, c: f64, x: &[f64]) -> Vec<f64> {
        let mut b = x.to_vec();
        for col in 0..x.len() {
            for k in p.cp[col]..p.cp[col + 1] {
                if p.block_of[p.ri[k]] == p.block_of[col] {
                    b[p.ri[k]] -= c * p.vals[k] * x[col];
                }
            }
        }
        b
    }

    /// The factorisation solves to rounding; a zero pivot is refused.
    #[test]
    fn solves_block_diagonal_systems() {
        let p = problem(30, 3, 7);
        let mut lu = BlockLu::new(&p.cp, &p.ri, &p.blocks, &p.block_of).unwrap();
        let c = 0.7;
        assert!(lu.factor(c, &p.vals));
        let x: Vec<f64> = (0..30).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut b = apply(&p, c, &x);
        lu.solve(&mut b);
        for (u, v) in b.iter().zip(&x) {
            assert!((u - v).abs() < 1e-12, "{u} vs {v}");
        }
        // a new c refactorises every block
        let mut b = apply(&p, 0.2, &x);
        assert!(lu.factor(0.2, &p.vals));
        lu.solve(&mut b);
        for (u, v) in b.iter().zip(&x) {
            assert!((u - v).abs() < 1e-12, "{u} vs {v}");
        }
        // J = I on the diagonal and c = 1 leave every diagonal entry of
        // I - c J at zero
        let mut sing = p.vals.clone();
        for col in 0..30 {
            for k in p.cp[col]..p.cp[col + 1] {
                if p.ri[k] == col {
                    sing[k] = 1.0;
                }
            }
        }
        assert!(!lu.factor(1.0, &sing));
        assert!(!lu.factor(f64::NAN, &p.vals));
    }

    /// Blocks of different sizes, in groups that do not divide their
    /// count: the interleaved solves give the solution, with the same bits
    /// as one block at a time, in `solve` and in the fused correction.
    #[test]
    fn interleaved_groups_have_the_bits_of_single_blocks() {
        // 8 blocks of 5 to 17 states: `problem`'s 11 strided blocks with
        // some merged
        let p = problem(61, 11, 3);
        let mut blocks = p.blocks.clone();
        for (into, from) in [(0, 1), (5, 6), (5, 9)] {
            let moved = blocks[from].clone();
            blocks[into].extend(moved);
        }
        for k in [9, 6, 1] {
            blocks.remove(k);
        }
        for b in &mut blocks {
            b.sort_unstable();
        }
        let mut block_of = vec![0u32; 61];
        for (k, b) in blocks.iter().enumerate() {
            for &g in b {
                block_of[g] = k as u32;
            }
        }
        let p = Problem {
            blocks,
            block_of,
            ..p
        };
        let x: Vec<f64> = (0..61).map(|i| (i as f64 * 0.61).cos()).collect();
        let c = 0.45;
        let mut results = Vec::new();
        for group in [1, 2, 4, 5, 16] {
            let mut lu = BlockLu::with_group(&p.cp, &p.ri, &p.blocks, &p.block_of, group).unwrap();
            assert!(lu.factor(c, &p.vals));
            let mut b = apply(&p, c, &x);
            lu.solve(&mut b);
            for (u, v) in b.iter().zip(&x) {
                assert!((u - v).abs() < 1e-12, "group {group}: {u} vs {v}");
            }
            let f: Vec<f64> = x.iter().map(|v| v * 1.5).collect();
            let psi: Vec<f64> = x.iter().map(|v| v * 0.25).collect();
            let w = vec![2.0; 61];
            let (mut y, mut dcorr) = (x.clone(), vec![0.1; 61]);
            let corr = Correction {
                c,
                f: &f,
                psi: &psi,
                inv_scale: &w,
            };
            let sum = lu.correct(&corr, &mut y, &mut dcorr).unwrap();
            let bits = |v: &[f64]| v.iter().map(|z| z.to_bits()).collect::<Vec<_>>();
            results.push((bits(&b), bits(&y), bits(&dcorr), sum.to_bits()));
        }
        for r in &results[1..] {
            assert_eq!(r, &results[0]);
        }
    }

    /// A solve in the blocks' order is the solve in the state's order,
    /// bit for bit, with one part and with parts on two threads.
    #[test]
    fn a_solve_in_the_blocks_order_has_the_same_bits() {
        let n = 20_000;
        let p = problem(n, 700, 5);
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.23).sin()).collect();
        for threads in [1, 2] {
            crate::team::scope_with(threads, || {
                let mut lu = BlockLu::new(&p.cp, &p.ri, &p.blocks, &p.block_of).unwrap();
                assert!(lu.factor(0.4, &p.vals));
                let order = lu.order();
                let mut sorted = order.clone();
                sorted.sort_unstable();
                assert!(
                    sorted.iter().enumerate().all(|(i, &g)| i == g),
                    "a permutation"
                );
                let mut plain = apply(&p, 0.4, &x);
                let mut ordered: Vec<f64> = order.iter().map(|&g| plain[g]).collect();
                lu.solve(&mut plain);
                lu.solve_ordered(&mut ordered);
                for (v, &g) in ordered.iter().zip(&order) {
                    assert_eq!(
                        v.to_bits(),
                        plain[g].to_bits(),
                        "{threads} threads, state {g}"
                    );
                }
                if threads == 2 {
                    assert!(lu.parts.len() > 1, "parts on two threads");
                }
            });
        }
    }

    /// With two threads a large matrix is split in parts, factorised and
    /// solved in parallel, with the same result as one part; a block whose
    /// values change is refactorised while the others keep their factors.
    #[test]
    fn parts_on_two_threads_agree_with_one() {
        let n = 60_000;
        let p = problem(n, 2_000, 11);
        let mut one = BlockLu::new(&p.cp, &p.ri, &p.blocks, &p.block_of);
        let mut two =
            crate::team::scope_with(2, || BlockLu::new(&p.cp, &p.ri, &p.blocks, &p.block_of));
        let (one, two) = (one.as_mut().unwrap(), two.as_mut().unwrap());
        assert_eq!(one.parts.len(), 1);
        assert_eq!(two.parts.len(), 2 * PARTS_PER_THREAD);
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.11).cos()).collect();
        let mut vals = p.vals.clone();
        for round in 0..2 {
            let c = 0.5;
            let pp = Problem {
                vals: vals.clone(),
                cp: p.cp.clone(),
                ri: p.ri.clone(),
                blocks: p.blocks.clone(),
                block_of: p.block_of.clone(),
            };
            let b = apply(&pp, c, &x);
            let (mut b1, mut b2) = (b.clone(), b);
            assert!(one.factor(c, &vals));
            crate::team::scope_with(2, || {
                assert!(two.factor(c, &vals));
                two.solve(&mut b2);
            });
            one.solve(&mut b1);
            for ((u, v), w) in b1.iter().zip(&b2).zip(&x) {
                assert!((u - w).abs() < 1e-11, "round {round}: {u} vs {w}");
                assert_eq!(u.to_bits(), v.to_bits(), "round {round}");
            }
            // change one entry of one block for the second round
            vals[p.cp[5]] += 0.25;
        }
    }

    /// The plain quadratic-per-step minimum degree the bit-set one replaces.
    fn reference_minimum_degree(mut adj: Vec<Vec<bool>>) -> (Vec<usize>, Vec<Vec<bool>>) {
        let b = adj.len();
        let mut done = vec![false; b];
        let mut order = Vec::with_capacity(b);
        for _ in 0..b {
            let v = (0..b)
                .filter(|&v| !done[v])
                .min_by_key(|&v| (0..b).filter(|&u| !done[u] && adj[v][u]).count())
                .unwrap();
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

    /// Same order and same fill (on the pairs the factorisation reads) as
    /// the reference, on random patterns across the word boundary.
    #[test]
    fn bit_set_minimum_degree_matches_the_reference() {
        let mut seed = 3u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            seed >> 33
        };
        for b in [1usize, 2, 7, 63, 64, 65, 130] {
            for density in [2u64, 8, 30] {
                let mut adj = vec![vec![false; b]; b];
                for u in 0..b {
                    for v in u + 1..b {
                        if next() % 100 < density {
                            adj[u][v] = true;
                            adj[v][u] = true;
                        }
                    }
                }
                let w = b.div_ceil(64).max(1);
                let mut rows = vec![0u64; b * w];
                for (u, r) in adj.iter().enumerate() {
                    for (v, &on) in r.iter().enumerate() {
                        if on {
                            rows[u * w + v / 64] |= 1 << (v % 64);
                        }
                    }
                }
                let mut o1 = Vec::new();
                minimum_degree(&mut rows, b, &mut o1);
                let f1 = |u: usize, v: usize| rows[u * w + v / 64] >> (v % 64) & 1 == 1;
                let (o2, f2) = reference_minimum_degree(adj);
                assert_eq!(o1, o2, "b = {b}, density {density}");
                for k in 0..b {
                    for j in k + 1..b {
                        assert_eq!(f1(o1[k], o1[j]), f2[o2[k]][o2[j]], "b = {b}");
                        assert_eq!(f1(o1[k], o1[j]), f1(o1[j], o1[k]), "symmetric");
                    }
                }
            }
        }
    }
}
