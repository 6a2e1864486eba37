//! The closed loop of MODEL.md §4–6 as a sparse operator.
//!
//! # State layout
//!
//! `z = [x; xhat]`:
//! * `x` (indices `0 .. nN`): the plant, node-major (`x_i` at `i n`);
//! * `xhat`: grouped by the node estimated. For every node `i`
//!   (ascending), for every cover set `O_p ∋ i` (in cover order), for every
//!   member `l` of `O_p` (ascending), agent `l`'s estimate `x^_li^(p)` (`n`
//!   entries); [`ClosedLoop::estimate_index`] gives its position. Cover
//!   set `p` holds `n |O_p|^2` states; the total is
//!   `n sum_p |O_p|^2 = n sum_i D(P_i)`.
//!
//! Grouping by the node estimated keeps together what the stiff couplings
//! join (consensus among the estimates of one node, output injection from
//! `y_i`): the Newton solver's blocks (one per node, `x_i` and every
//! estimate of it) are two contiguous ranges, and so are the rows of `M`
//! they need.
//!
//! The dynamics are `z' = M z + G sat_M(F z)`: `M` holds every linear term
//! (plant coupling, observer copies of the dynamics, output injection
//! `L_i (y_i - C_i x^_ii)`, consensus, the unsaturated control estimates
//! `u^`), `F` extracts the fused estimates `x-_ij` (`j ∈ N_i ∪ {i}`) that
//! the applied control saturates, and `G` applies `B_i K_ij`. Everything is
//! stored sparse; memory is proportional to the operator's non-zeros.

use cover_solver::Cover;
use observer_design::{Block, BlockSystem};

/// The leader's gains of one node: output injection `L_i` (n x p) and the
/// consensus weight `Pt_i^{-1}` (n x n).
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderGains {
    /// `L_i`.
    pub l: faer::Mat<f64>,
    /// `Pt_i^{-1}`.
    pub pt_inv: faer::Mat<f64>,
}

/// Compressed sparse rows.
///
/// The fields are read through methods only: every column index is below
/// [`Csr::ncols`] (checked when the matrix is made), which lets the
/// products skip the bounds check of every entry.
#[derive(Debug, Clone)]
pub struct Csr {
    row_ptr: Vec<usize>,
    col: Vec<u32>,
    val: Vec<f64>,
    ncols: usize,
}

impl Default for Csr {
    /// The empty `0 x 0` matrix.
    fn default() -> Self {
        Csr::from_triplets(0, 0, Vec::new())
    }
}

impl Csr {
    /// From triplets (summing duplicates, dropping exact zeros).
    ///
    /// # Panics
    /// If a row is not below `nrows` or a column not below `ncols`.
    pub fn from_triplets(nrows: usize, ncols: usize, mut t: Vec<(u32, u32, f64)>) -> Self {
        if let Some(&(r, c, _)) = t
            .iter()
            .find(|&&(r, c, _)| r as usize >= nrows || c as usize >= ncols)
        {
            panic!("entry ({r}, {c}) outside a {nrows} x {ncols} matrix");
        }
        t.sort_unstable_by_key(|&(r, c, _)| (r, c));
        let mut row_ptr = vec![0usize; nrows + 1];
        let mut col = Vec::with_capacity(t.len());
        let mut val: Vec<f64> = Vec::with_capacity(t.len());
        let mut last: Option<(u32, u32)> = None;
        for (r, c, v) in t {
            if last == Some((r, c)) {
                *val.last_mut().expect("a previous entry") += v;
            } else {
                col.push(c);
                val.push(v);
                row_ptr[r as usize + 1] += 1;
                last = Some((r, c));
            }
        }
        for i in 0..nrows {
            row_ptr[i + 1] += row_ptr[i];
        }
        Csr {
            row_ptr,
            col,
            val,
            ncols,
        }
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.row_ptr.len() - 1
    }

    /// Number of columns.
    pub fn ncols(&self) -> usize {
        self.ncols
    }

    /// Row pointers: row `r` is at positions `row_ptr()[r]..row_ptr()[r + 1]`.
    pub fn row_ptr(&self) -> &[usize] {
        &self.row_ptr
    }

    /// Column indices, by row.
    pub fn col(&self) -> &[u32] {
        &self.col
    }

    /// Values, by row.
    pub fn val(&self) -> &[f64] {
        &self.val
    }

    /// Row `r`: its column indices and values.
    pub fn row(&self, r: usize) -> (&[u32], &[f64]) {
        let (a, b) = (self.row_ptr[r], self.row_ptr[r + 1]);
        (&self.col[a..b], &self.val[a..b])
    }

    /// Row `r` of `self * x` (the same sum as [`Csr::apply`]'s).
    pub(crate) fn row_product(&self, r: usize, x: &[f64]) -> f64 {
        assert!(
            x.len() >= self.ncols,
            "a vector shorter than the matrix has columns"
        );
        let mut sum = 0.0;
        // SAFETY: a `Csr`'s row pointers do not decrease and end at its
        // entry count; its columns are below `ncols <= x.len()`.
        unsafe {
            rows_dot(&self.row_ptr[r..=r + 1], &self.val, &self.col, x, |_, s| {
                sum = s
            });
        }
        sum
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.val.len()
    }

    /// `out = self * x` (overwrite) or `out += self * x` (`add`).
    #[inline]
    pub fn apply(&self, x: &[f64], out: &mut [f64], add: bool) {
        self.apply_rows(0, x, out, add);
    }

    /// [`Csr::apply`] split by rows over the threads of the current
    /// [`team`](crate::team) when the matrix is large enough to pay for it
    /// (the same sums, so the same result).
    pub fn apply_par(&self, x: &[f64], out: &mut [f64], add: bool) {
        let bounds = self.row_bounds();
        crate::team::ranges(out, &bounds, &|rows, piece| {
            self.apply_rows(rows.start, x, piece, add)
        });
    }

    /// Row ranges of about equal non-zeros, one per part of the current
    /// team (one range when the product is too small to split).
    pub(crate) fn row_bounds(&self) -> Vec<usize> {
        let parts = crate::team::parts();
        let rows = self.nrows();
        if parts < 2 || self.nnz() + rows < PARALLEL_WORK {
            return vec![0, rows];
        }
        // several ranges per thread, taken by whichever thread is free
        let pieces = ROW_PIECES_PER_THREAD * parts;
        let mut b: Vec<usize> = (0..=pieces)
            .map(|k| {
                let target = self.nnz() * k / pieces;
                self.row_ptr.partition_point(|&p| p < target).min(rows)
            })
            .collect();
        b[0] = 0;
        b[pieces] = rows;
        b
    }

    /// The rows with entries.
    pub fn nonempty_rows(&self) -> Vec<u32> {
        (0..self.nrows())
            .filter(|&r| self.row_ptr[r + 1] > self.row_ptr[r])
            .map(|r| r as u32)
            .collect()
    }

    /// `out[r - lo] += (self * x)[r]` for the rows `r` of `rows` (sorted)
    /// in `lo .. lo + out.len()`: for a matrix with few non-empty rows.
    // inlined, so that the wide versions of its callers widen it too
    #[inline(always)]
    pub fn add_listed_rows(&self, rows: &[u32], lo: usize, x: &[f64], out: &mut [f64]) {
        let first = rows.partition_point(|&r| (r as usize) < lo);
        for &r in &rows[first..] {
            let r = r as usize;
            if r >= lo + out.len() {
                break;
            }
            let (a, b) = (self.row_ptr[r], self.row_ptr[r + 1]);
            let mut acc = 0.0;
            for (v, &c) in self.val[a..b].iter().zip(&self.col[a..b]) {
                acc += v * x[c as usize];
            }
            out[r - lo] += acc;
        }
    }

    /// Rows `lo .. lo + out.len()` of `self * x` into `out`.
    pub(crate) fn apply_rows(&self, lo: usize, x: &[f64], out: &mut [f64], add: bool) {
        crate::wide::pick!(
            self.apply_rows_avx2(lo, x, out, add),
            self.apply_rows_base(lo, x, out, add)
        )
    }

    crate::wide::twice! {
        /// The body of [`Self::apply_rows`], compiled twice ([`crate::wide`]).
        fn apply_rows_base / apply_rows_avx2(&self, lo: usize, x: &[f64], out: &mut [f64], add: bool) {
            assert!(
                x.len() >= self.ncols,
                "a vector shorter than the matrix has columns"
            );
            let ptr = &self.row_ptr[lo..=lo + out.len()];
            // SAFETY: a `Csr`'s row pointers do not decrease and end at its
            // entry count; its columns are below `ncols <= x.len()`.
            unsafe {
                if add {
                    rows_dot(ptr, &self.val, &self.col, x, |k, acc| out[k] += acc);
                } else {
                    rows_dot(ptr, &self.val, &self.col, x, |k, acc| out[k] = acc);
                }
            }
        }
    }
}

/// The products of consecutive sparse rows with `x`: row `k` holds the
/// positions `ptr[k]..ptr[k + 1]` of `vals` and `cols`, and `store(k, s)`
/// receives its product `s`. Each row is summed by two accumulators (even
/// and odd positions, added at the end), which halves the chain of
/// dependent additions. Every product with `M` and `F`, of one row or of
/// many, goes through it, so that all of them give the same bits; without
/// bounds checks a whole step of the 47-node example is about 7 % faster.
/// One walk over the positions, with no slice made per row: the rows of
/// `F` have one or two entries, and the two slices per row with their
/// checks took more instructions than the row's sum (callgrind, the
/// 47-node example: the right-hand side 21 % fewer, all products with `F`
/// 25 % fewer, the whole simulation 5.6 % fewer).
///
/// # Safety
/// `ptr` does not decrease, its last entry is at most `vals.len()` and
/// `cols.len()`, and the columns at all those positions are below
/// `x.len()`.
#[inline(always)]
unsafe fn rows_dot(
    ptr: &[usize],
    vals: &[f64],
    cols: &[u32],
    x: &[f64],
    mut store: impl FnMut(usize, f64),
) {
    let Some((&first, ends)) = ptr.split_first() else {
        return;
    };
    let mut p = first;
    // SAFETY: `p < end <= vals.len(), cols.len()` by the caller's bounds
    // on `ptr`, and the caller bounds the columns.
    unsafe {
        let at =
            |p: usize| vals.get_unchecked(p) * x.get_unchecked(*cols.get_unchecked(p) as usize);
        for (k, &end) in ends.iter().enumerate() {
            let (mut a0, mut a1) = (0.0, 0.0);
            while p + 1 < end {
                a0 += at(p);
                a1 += at(p + 1);
                p += 2;
            }
            if p < end {
                a0 += at(p);
                p += 1;
            }
            store(k, a0 + a1);
        }
    }
}

/// Products with fewer non-zeros and rows together run on one thread
/// (one takes a few microseconds, about what handing half of it to
/// another thread costs). The rows count too: a row costs about as much
/// as an entry, and `F` has about one entry per row (at 300 nodes 3,040
/// entries in 2,400 rows: on one thread, these products were the longest
/// serial part of a step).
const PARALLEL_WORK: usize = 4_000;

/// Row ranges per thread of the team.
const ROW_PIECES_PER_THREAD: usize = 4;

/// Options of the closed loop.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopOptions {
    /// Saturation level `M`.
    pub saturation: f64,
    /// The coupling gain `g = gamma theta^{n-1}`.
    pub coupling: f64,
    /// Leader uses the input it actually applies (`u_i`, saturated) instead
    /// of the unsaturated `u^_ii` (MODEL.md §5 option; default false).
    pub leader_uses_applied_input: bool,
}

/// Bad closed-loop input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AssemblyError {
    /// Sizes do not fit.
    #[error("{0}")]
    Mismatch(String),
    /// A gain block outside `N_i ∪ {i}`.
    #[error("K_({i},{j}) is non-zero but node {j} is not a physical neighbour of node {i}: the control must be truncated to N_i ∪ {{i}}")]
    NotTruncated {
        /// Row node.
        i: usize,
        /// Column node.
        j: usize,
    },
    /// The cover does not give an agent what it needs.
    #[error("the cover is not valid for these networks: {0}")]
    InvalidCover(String),
}

/// The assembled closed loop.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    /// State dimension per node.
    pub n: usize,
    /// Nodes.
    pub nodes: usize,
    /// The cover sets.
    pub sets: Vec<Vec<u32>>,
    /// `est_base[p][b]`: the position of `x^_li^(p)` for the first member
    /// `l` of set `p` and its `b`-th node `i`; member `a` is `a n` further.
    est_base: Vec<Vec<usize>>,
    /// `est_groups[i]..est_groups[i + 1]`: every estimate of node `i`
    est_groups: Vec<usize>,
    /// Linear part.
    pub m: Csr,
    /// Fused estimates entering the saturation.
    pub f: Csr,
    /// Input map of the saturated control.
    pub g: Csr,
    /// Saturation level.
    pub saturation: f64,
    jac_col_ptr: Vec<usize>,
    jac_row: Vec<usize>,
    jac_base: Vec<f64>,
    /// (CSC position, saturated row k, value G_rk F_kc)
    jac_terms: Vec<(usize, u32, f64)>,
    /// the rows of `G` with entries (most have none)
    g_rows: Vec<u32>,
}

/// `est_base[p][b]` of the state layout (see the module's documentation),
/// and where each node's group of estimates starts (`nodes + 1` bounds,
/// from `n nodes` to the state's dimension).
fn estimate_layout(sets: &[Vec<u32>], n: usize, nodes: usize) -> (Vec<Vec<usize>>, Vec<usize>) {
    // states estimating each node
    let mut count = vec![0usize; nodes];
    for s in sets {
        for &i in s {
            count[i as usize] += s.len() * n;
        }
    }
    let mut groups = Vec::with_capacity(nodes + 1);
    let mut off = n * nodes;
    for c in count {
        groups.push(off);
        off += c;
    }
    groups.push(off);
    // next free position in each node's group
    let mut next = groups[..nodes].to_vec();
    let bases = sets
        .iter()
        .map(|s| {
            s.iter()
                .map(|&i| {
                    let base = next[i as usize];
                    next[i as usize] += s.len() * n;
                    base
                })
                .collect()
        })
        .collect();
    (bases, groups)
}

/// The state dimension of the closed loop of `sys` under `cover`, before
/// it is assembled: the plant `n N` plus every estimate, `n sum_p |O_p|^2`
/// ([`ClosedLoop::dim`] once assembled).
pub fn state_count(sys: &BlockSystem, cover: &Cover) -> usize {
    sys.n() * (sys.nodes() + cover.total())
}

fn mat_mul(a: &faer::Mat<f64>, b: &faer::Mat<f64>) -> faer::Mat<f64> {
    a * b
}

impl ClosedLoop {
    /// Total state dimension (plant + estimates).
    pub fn dim(&self) -> usize {
        self.m.nrows()
    }

    /// Plant dimension `nN`.
    pub fn plant_dim(&self) -> usize {
        self.n * self.nodes
    }

    /// Position of `x^_li^(p)` for the `a`-th member and `b`-th node of
    /// set `p`.
    fn est(&self, p: usize, a: usize, b: usize) -> usize {
        self.est_base[p][b] + a * self.n
    }

    /// Index of `x^_li^(p)` (first of its `n` entries).
    pub fn estimate_index(&self, p: usize, l: u32, i: u32) -> Option<usize> {
        let s = &self.sets[p];
        let a = s.binary_search(&l).ok()?;
        let b = s.binary_search(&i).ok()?;
        Some(self.est(p, a, b))
    }

    /// Assembles the closed loop: one function per equation of MODEL.md
    /// §4–5 (plant, applied control, and per estimate the dynamics copy,
    /// the control estimate, the output injection and the consensus), then
    /// the Jacobian's pattern.
    ///
    /// # Errors
    /// [`AssemblyError`] for mismatched sizes, an untruncated gain or a cover
    /// that misses a physical neighbour of an agent.
    pub fn new(
        sys: &BlockSystem,
        comm: &cover_graph::CommNetwork,
        cover: &Cover,
        k: &[Block],
        design: &[LeaderGains],
        opt: &LoopOptions,
    ) -> Result<Self, AssemblyError> {
        let nodes = sys.nodes();
        if comm.nodes() != nodes || cover.nodes() != nodes || design.len() != nodes {
            return Err(AssemblyError::Mismatch(format!(
                "system {nodes} nodes, communication {}, cover {}, design {}",
                comm.nodes(),
                cover.nodes(),
                design.len()
            )));
        }
        let k_rows = truncated_rows(sys, k)?;
        check_leader_gains(sys, design)?;
        let mut asm = Assembly::new(sys, comm, cover, &k_rows, design, opt);
        asm.plant();
        asm.applied_control()?;
        asm.observers()?;
        let dim = asm.dim;
        let m = Csr::from_triplets(dim, dim, asm.tm);
        let f = Csr::from_triplets(asm.nsat, dim, asm.tf);
        let gm = Csr::from_triplets(dim, asm.nsat, asm.tg);
        let jac = JacobianPattern::new(&m, &f, &gm);
        let g_rows = gm.nonempty_rows();
        Ok(ClosedLoop {
            n: sys.n(),
            nodes,
            sets: asm.sets,
            est_base: asm.est_base,
            est_groups: asm.est_groups,
            m,
            f,
            g: gm,
            saturation: opt.saturation,
            jac_col_ptr: jac.col_ptr,
            jac_row: jac.row,
            jac_base: jac.base,
            jac_terms: jac.terms,
            g_rows,
        })
    }

    /// The initial state: plant `x0`, every estimate of node `i` starting at
    /// `xhat0[i n ..]`.
    pub fn initial_state(&self, x0: &[f64], xhat0: &[f64]) -> Vec<f64> {
        let n = self.n;
        let mut z = vec![0.0; self.dim()];
        z[..self.plant_dim()].copy_from_slice(x0);
        for (p, s) in self.sets.iter().enumerate() {
            for a in 0..s.len() {
                for (b, &i) in s.iter().enumerate() {
                    let e = self.est(p, a, b);
                    z[e..e + n].copy_from_slice(&xhat0[i as usize * n..(i as usize + 1) * n]);
                }
            }
        }
        z
    }

    /// Fused estimates entering the saturation (`F z`), into `w`.
    pub fn saturated_inputs(&self, z: &[f64], w: &mut [f64]) {
        self.f.apply_par(z, w, false);
    }

    /// Number of saturated quantities.
    pub fn saturated_count(&self) -> usize {
        self.f.nrows()
    }

    /// The state indices grouped by target node: `x_i` and every estimate
    /// of node `i`.
    pub fn target_blocks(&self) -> Vec<Vec<usize>> {
        let n = self.n;
        let mut b: Vec<Vec<usize>> = (0..self.nodes)
            .map(|i| (i * n..(i + 1) * n).collect())
            .collect();
        for (p, s) in self.sets.iter().enumerate() {
            for a in 0..s.len() {
                for (bb, &i) in s.iter().enumerate() {
                    let e = self.est(p, a, bb);
                    b[i as usize].extend(e..e + n);
                }
            }
        }
        b
    }

    /// `sum_i ||x^_li^(p) - x_i||^2` over every estimate.
    ///
    /// One pass over the estimates in state order (each node's are
    /// contiguous), by chunks on the team's threads when there is one; the
    /// chunks' sums are added in chunk order, so the bits do not depend on
    /// the number of threads.
    pub fn observer_error_sq(&self, z: &[f64]) -> f64 {
        crate::wide::pick!(
            self.observer_error_sq_avx2(z),
            self.observer_error_sq_base(z)
        )
    }

    crate::wide::twice! {
        /// The body of [`Self::observer_error_sq`], compiled twice ([`crate::wide`]).
        fn observer_error_sq_base / observer_error_sq_avx2(&self, z: &[f64]) -> f64 {
            let pd = self.plant_dim();
            let mut sums = Vec::new();
            crate::team::scan(self.dim() - pd, &mut sums, &|r| {
                estimate_error_sq(z, self.n, &self.est_groups, pd + r.start..pd + r.end)
            });
            sums.iter().sum()
        }
    }
}

/// `sum (z_g - x_i,c)^2` over the estimate entries `g` in `range`, where
/// node `i`'s estimates fill `groups[i]..groups[i + 1]` (`n` entries each,
/// estimating `x_i = z[i n..(i + 1) n]`); `range` may start or end inside
/// an estimate.
// inlined, so that the wide versions of its callers widen it too
#[inline(always)]
fn estimate_error_sq(z: &[f64], n: usize, groups: &[usize], range: std::ops::Range<usize>) -> f64 {
    let (mut g, hi) = (range.start, range.end);
    // the node whose group holds `g`
    let mut i = groups.partition_point(|&b| b <= g).saturating_sub(1);
    let mut s = 0.0;
    while g < hi {
        let end = groups[i + 1].min(hi);
        let x = &z[i * n..(i + 1) * n];
        // the entry of x_i that `g` estimates: the rest of a cut estimate
        // first, then whole ones, then the start of a cut one
        let c = (g - groups[i]) % n;
        let head = if c == 0 { 0 } else { (n - c).min(end - g) };
        for (&v, &xc) in z[g..g + head].iter().zip(&x[c..]) {
            let d = v - xc;
            s += d * d;
        }
        let body = &z[g + head..end];
        let tail = &body[body.len() - body.len() % n..];
        // the usual sizes of a node's state with their loops unrolled
        s += match n {
            1 => whole_estimates_sq(body, x, 1),
            2 => whole_estimates_sq(body, x, 2),
            3 => whole_estimates_sq(body, x, 3),
            4 => whole_estimates_sq(body, x, 4),
            _ => whole_estimates_sq(body, x, n),
        };
        for (&v, &xc) in tail.iter().zip(x) {
            let d = v - xc;
            s += d * d;
        }
        g = end;
        i += 1;
    }
    s
}

/// `Σ_k ‖e_k − x‖²` over the whole estimates `e_k` (`n` entries each) at
/// the start of `z`, in four sums over the estimates in turn (one would be
/// a chain of dependent additions), added as `(s0 + s1) + (s2 + s3)`.
/// Inlined, so that a constant `n` unrolls its loops.
#[inline(always)]
fn whole_estimates_sq(z: &[f64], x: &[f64], n: usize) -> f64 {
    let x = &x[..n];
    let mut lanes = [0.0; 4];
    for (k, e) in z.chunks_exact(n).enumerate() {
        let mut t = 0.0;
        for (&v, &xc) in e.iter().zip(x) {
            let d = v - xc;
            t += d * d;
        }
        lanes[k & 3] += t;
    }
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3])
}

/// The gain blocks grouped by row, checked: sizes, indices, and `K_ij = 0`
/// for `j` outside `N_i ∪ {i}` (MODEL.md §5: truncated).
fn truncated_rows<'k>(
    sys: &BlockSystem,
    k: &'k [Block],
) -> Result<Vec<Vec<&'k Block>>, AssemblyError> {
    let (n, m_in, nodes) = (sys.n(), sys.m(), sys.nodes());
    let phys = sys.physical_network();
    let mut k_rows: Vec<Vec<&Block>> = vec![Vec::new(); nodes];
    for b in k {
        if b.i >= nodes || b.j >= nodes || b.value.nrows() != m_in || b.value.ncols() != n {
            return Err(AssemblyError::Mismatch(format!(
                "gain block K_({},{}) has the wrong size or index",
                b.i, b.j
            )));
        }
        if b.i != b.j && phys.neighbors(b.i).binary_search(&(b.j as u32)).is_err() {
            return Err(AssemblyError::NotTruncated { i: b.i, j: b.j });
        }
        k_rows[b.i].push(b);
    }
    Ok(k_rows)
}

/// Every `L_i` is `n x p` and every `Pt_i^{-1}` `n x n`.
fn check_leader_gains(sys: &BlockSystem, design: &[LeaderGains]) -> Result<(), AssemblyError> {
    let n = sys.n();
    for (i, d) in design.iter().enumerate() {
        if d.l.nrows() != n
            || d.l.ncols() != sys.p()
            || d.pt_inv.nrows() != n
            || d.pt_inv.ncols() != n
        {
            return Err(AssemblyError::Mismatch(format!(
                "node {i}: L_i must be {n}x{} and Pt_i^-1 {n}x{n}",
                sys.p()
            )));
        }
    }
    Ok(())
}

/// Triplets `(row, column, value)`.
pub(crate) type Triplets = Vec<(u32, u32, f64)>;

/// `w blk` at `(r0, c0)`, its non-zero entries only.
pub(crate) fn push_block(t: &mut Triplets, r0: usize, c0: usize, blk: &faer::Mat<f64>, w: f64) {
    for r in 0..blk.nrows() {
        for c in 0..blk.ncols() {
            let v = blk[(r, c)] * w;
            if v != 0.0 {
                t.push(((r0 + r) as u32, (c0 + c) as u32, v));
            }
        }
    }
}

/// Agent `l`'s estimates of node `j` (`fused[l]` sorted by node), the
/// terms of `x-_lj`.
fn fused_terms(fused: &[Vec<(u32, usize)>], l: usize, j: u32) -> &[(u32, usize)] {
    let v = &fused[l];
    let lo = v.partition_point(|e| e.0 < j);
    let hi = v.partition_point(|e| e.0 <= j);
    &v[lo..hi]
}

/// The closed loop while it is assembled: the state layout, what the
/// equations share, and the triplets of `M`, `F` and `G`.
struct Assembly<'a> {
    sys: &'a BlockSystem,
    comm: &'a cover_graph::CommNetwork,
    design: &'a [LeaderGains],
    opt: &'a LoopOptions,
    n: usize,
    dim: usize,
    sets: Vec<Vec<u32>>,
    est_base: Vec<Vec<usize>>,
    est_groups: Vec<usize>,
    /// for agent `l`, sorted `(j, index of x^_lj^(q))` over its sets `q ∋ j`
    fused: Vec<Vec<(u32, usize)>>,
    /// `(j, B_i K_ij)` for each node `i`
    bk: Vec<Vec<(usize, faer::Mat<f64>)>>,
    /// `L_i C_i`
    lc: Vec<faer::Mat<f64>>,
    /// the columns of `G` of node `i`'s applied control, one per `K_ij`
    leader_sat_cols: Vec<Vec<usize>>,
    nsat: usize,
    tm: Triplets,
    tf: Triplets,
    tg: Triplets,
}

impl<'a> Assembly<'a> {
    fn new(
        sys: &'a BlockSystem,
        comm: &'a cover_graph::CommNetwork,
        cover: &Cover,
        k_rows: &[Vec<&Block>],
        design: &'a [LeaderGains],
        opt: &'a LoopOptions,
    ) -> Self {
        let (n, nodes) = (sys.n(), sys.nodes());
        let sets: Vec<Vec<u32>> = cover.sets().to_vec();
        let (est_base, est_groups) = estimate_layout(&sets, n, nodes);
        let dim = n * nodes + n * sets.iter().map(|s| s.len() * s.len()).sum::<usize>();
        let est = |p: usize, a: usize, b: usize| est_base[p][b] + a * n;
        let fused = (0..nodes)
            .map(|l| {
                let mut v: Vec<(u32, usize)> = Vec::new();
                for &q in cover.memberships(l) {
                    let s = &sets[q as usize];
                    let a = s.binary_search(&(l as u32)).expect("member");
                    for (b, &j) in s.iter().enumerate() {
                        v.push((j, est(q as usize, a, b)));
                    }
                }
                v.sort_unstable();
                v
            })
            .collect();
        let bk = (0..nodes)
            .map(|i| {
                k_rows[i]
                    .iter()
                    .map(|b| (b.j, mat_mul(sys.b(i), &b.value)))
                    .collect()
            })
            .collect();
        let lc = (0..nodes)
            .map(|i| mat_mul(&design[i].l, sys.c(i)))
            .collect();
        Assembly {
            sys,
            comm,
            design,
            opt,
            n,
            dim,
            sets,
            est_base,
            est_groups,
            fused,
            bk,
            lc,
            leader_sat_cols: vec![Vec::new(); nodes],
            nsat: 0,
            tm: Vec::new(),
            tf: Vec::new(),
            tg: Vec::new(),
        }
    }

    /// Position of `x^_li^(p)` for the `a`-th member and `b`-th node of
    /// set `p`.
    fn est(&self, p: usize, a: usize, b: usize) -> usize {
        self.est_base[p][b] + a * self.n
    }

    /// MODEL.md §1, the plant: `x_i' = sum_j A_ij x_j (+ B_i u_i)`.
    fn plant(&mut self) {
        let n = self.n;
        for blk in self.sys.a_blocks() {
            push_block(&mut self.tm, blk.i * n, blk.j * n, &blk.value, 1.0);
        }
    }

    /// MODEL.md §5, the applied control:
    /// `u_i = sum_{j in N_i ∪ {i}} K_ij sat_M(x-_ij)`, `F` picking the
    /// fused estimates `x-_ij = (1 / N_{j,i}) sum x^_ij^(p)` and `G`
    /// applying `B_i K_ij`.
    fn applied_control(&mut self) -> Result<(), AssemblyError> {
        let n = self.n;
        for i in 0..self.sys.nodes() {
            for jk in 0..self.bk[i].len() {
                let j = self.bk[i][jk].0;
                let terms = fused_terms(&self.fused, i, j as u32).to_vec();
                if terms.is_empty() {
                    return Err(AssemblyError::InvalidCover(format!(
                        "agent {i} holds no estimate of node {j}, which its control needs"
                    )));
                }
                let w = 1.0 / terms.len() as f64;
                for c in 0..n {
                    for &(_, e) in &terms {
                        self.tf.push(((self.nsat + c) as u32, (e + c) as u32, w));
                    }
                }
                push_block(&mut self.tg, i * n, self.nsat, &self.bk[i][jk].1, 1.0);
                self.leader_sat_cols[i].push(self.nsat);
                self.nsat += n;
            }
        }
        Ok(())
    }

    /// MODEL.md §4, every estimate `x^_li^(p)`: the leader's equation for
    /// `l = i`, the follower's otherwise, term by term.
    fn observers(&mut self) -> Result<(), AssemblyError> {
        for p in 0..self.sets.len() {
            for a in 0..self.sets[p].len() {
                for b in 0..self.sets[p].len() {
                    let (l, i) = (self.sets[p][a] as usize, self.sets[p][b] as usize);
                    let r0 = self.est(p, a, b);
                    self.dynamics_copy(r0, l, i)?;
                    self.control_estimate(r0, l, i);
                    if l == i {
                        self.output_injection(r0, i);
                    }
                    self.consensus(r0, p, l, i, b);
                }
            }
        }
        Ok(())
    }

    /// MODEL.md §4, the copy of the dynamics:
    /// `A_ii x^_li + sum_{j in N_i ∩ O(P_l)} A_ij x-_lj`
    /// (the leader needs every `j in N_i`; a follower uses those it holds).
    fn dynamics_copy(&mut self, r0: usize, l: usize, i: usize) -> Result<(), AssemblyError> {
        for blk in self.sys.a_row(i) {
            if blk.j == i {
                push_block(&mut self.tm, r0, r0, &blk.value, 1.0);
                continue;
            }
            let terms = fused_terms(&self.fused, l, blk.j as u32);
            if terms.is_empty() {
                if l == i {
                    return Err(AssemblyError::InvalidCover(format!(
                        "node {i} needs its physical neighbour {}, which none of its sets contains",
                        blk.j
                    )));
                }
                continue;
            }
            let w = 1.0 / terms.len() as f64;
            for &(_, e) in terms {
                push_block(&mut self.tm, r0, e, &blk.value, w);
            }
        }
        Ok(())
    }

    /// MODEL.md §5, the control estimate `B_i u^_li`,
    /// `u^_li = sum_{j in (N_i ∪ {i}) ∩ O(P_l)} K_ij x-_lj`; with the
    /// option of §5, the leader's is the applied `B_i u_i`.
    fn control_estimate(&mut self, r0: usize, l: usize, i: usize) {
        if l == i && self.opt.leader_uses_applied_input {
            for ((_, bkij), &col) in self.bk[i].iter().zip(&self.leader_sat_cols[i]) {
                push_block(&mut self.tg, r0, col, bkij, 1.0);
            }
            return;
        }
        for (j, bkij) in &self.bk[i] {
            let terms = fused_terms(&self.fused, l, *j as u32);
            if terms.is_empty() {
                continue;
            }
            let w = 1.0 / terms.len() as f64;
            for &(_, e) in terms {
                push_block(&mut self.tm, r0, e, bkij, w);
            }
        }
    }

    /// MODEL.md §4, the leader's output injection `L_i (y_i - C_i x^_ii)`.
    fn output_injection(&mut self, r0: usize, i: usize) {
        push_block(&mut self.tm, r0, i * self.n, &self.lc[i], 1.0);
        push_block(&mut self.tm, r0, r0, &self.lc[i], -1.0);
    }

    /// MODEL.md §4, the consensus over the communication edges inside
    /// `O_p`: `g Pt_i^{-1} sum_j a_ij (x^_ji^(p) - x^_ii^(p))` for the
    /// leader, `g sum_j a_lj (x^_ji^(p) - x^_li^(p))` for a follower.
    fn consensus(&mut self, r0: usize, p: usize, l: usize, i: usize, b: usize) {
        let eye = faer::Mat::<f64>::identity(self.n, self.n);
        let wmat = if l == i { &self.design[i].pt_inv } else { &eye };
        let g = self.opt.coupling;
        for &j in self.comm.neighbors(l) {
            if let Ok(aj) = self.sets[p].binary_search(&j) {
                let c0 = self.est(p, aj, b);
                push_block(&mut self.tm, r0, c0, wmat, g);
                push_block(&mut self.tm, r0, r0, wmat, -g);
            }
        }
    }
}

/// The Jacobian of `z' = M z + G sat_M(F z)` in CSC: the pattern
/// `M ∪ (G F) ∪ diag`, `M`'s values, and the terms `G_rk F_kc` that count
/// where clamp `k` is inside `(-M, M)`.
struct JacobianPattern {
    col_ptr: Vec<usize>,
    row: Vec<usize>,
    base: Vec<f64>,
    /// (CSC position, saturated row k, value G_rk F_kc)
    terms: Vec<(usize, u32, f64)>,
}

impl JacobianPattern {
    fn new(m: &Csr, f: &Csr, gm: &Csr) -> Self {
        let dim = m.nrows();
        let mut entries: Vec<(u32, u32)> = Vec::with_capacity(m.nnz() + dim);
        for r in 0..dim {
            for k in m.row_ptr[r]..m.row_ptr[r + 1] {
                entries.push((m.col[k], r as u32));
            }
            entries.push((r as u32, r as u32));
        }
        let mut prod: Vec<(u32, u32, u32, f64)> = Vec::new(); // (col, row, k, value)
        for r in 0..dim {
            for kk in gm.row_ptr[r]..gm.row_ptr[r + 1] {
                let ks = gm.col[kk] as usize;
                for q in f.row_ptr[ks]..f.row_ptr[ks + 1] {
                    prod.push((f.col[q], r as u32, ks as u32, gm.val[kk] * f.val[q]));
                    entries.push((f.col[q], r as u32));
                }
            }
        }
        entries.sort_unstable();
        entries.dedup();
        let mut col_ptr = vec![0usize; dim + 1];
        let mut row = Vec::with_capacity(entries.len());
        for &(c, r) in &entries {
            col_ptr[c as usize + 1] += 1;
            row.push(r as usize);
        }
        for c in 0..dim {
            col_ptr[c + 1] += col_ptr[c];
        }
        let pos = |c: u32, r: u32| -> usize {
            let (s, e) = (col_ptr[c as usize], col_ptr[c as usize + 1]);
            s + row[s..e]
                .binary_search(&(r as usize))
                .expect("entry in pattern")
        };
        let mut base = vec![0.0; row.len()];
        for r in 0..dim {
            for k in m.row_ptr[r]..m.row_ptr[r + 1] {
                base[pos(m.col[k], r as u32)] += m.val[k];
            }
        }
        let terms = prod
            .into_iter()
            .map(|(c, r, k, v)| (pos(c, r), k, v))
            .collect();
        JacobianPattern {
            col_ptr,
            row,
            base,
            terms,
        }
    }
}

/// The closed loop as an ODE, with scratch for the saturation.
pub struct LoopOde<'a> {
    cl: &'a ClosedLoop,
    scratch: std::cell::RefCell<Vec<f64>>,
    /// `M` by row ranges, for the team of the thread that made this
    m_rows: SortedRows,
    /// `G` transposed: row `k` holds the column of clamp `k`
    g_t: Csr,
}

impl<'a> LoopOde<'a> {
    /// Wraps an assembled loop (its products split for the current
    /// [`team`](crate::team)).
    pub fn new(cl: &'a ClosedLoop) -> Self {
        let k = cl.saturated_count();
        LoopOde {
            cl,
            scratch: std::cell::RefCell::new(vec![0.0; k]),
            m_rows: SortedRows::new(&cl.m, cl.m.row_bounds()),
            g_t: transpose(&cl.g),
        }
    }

    /// MODEL.md §4–6 assembled: `dz = M z + G sat_M(F z)`; `args` sees
    /// the clamp arguments `F z` before they are clamped.
    fn rhs_clamped(&self, z: &[f64], dz: &mut [f64], args: &mut dyn FnMut(&[f64])) {
        crate::wide::pick!(
            self.rhs_clamped_avx2(z, dz, args),
            self.rhs_clamped_base(z, dz, args)
        )
    }

    crate::wide::twice! {
        /// The body of [`Self::rhs_clamped`], compiled twice ([`crate::wide`]).
        fn rhs_clamped_base / rhs_clamped_avx2(&self, z: &[f64], dz: &mut [f64], args: &mut dyn FnMut(&[f64])) {
            let mut s = self.scratch.borrow_mut();
            let w = &mut *s;
            self.cl.f.apply_par(z, w, false);
            args(w);
            let mlev = self.cl.saturation;
            for v in w.iter_mut() {
                *v = v.clamp(-mlev, mlev);
            }
            let w: &[f64] = w;
            let m = &self.m_rows;
            crate::team::ranges(dz, &m.bounds, &|rows, piece| {
                m.apply(rows.clone(), z, piece);
                self.cl
                    .g
                    .add_listed_rows(&self.cl.g_rows, rows.start, w, piece);
            });
        }
    }
}

/// `a` transposed.
fn transpose(a: &Csr) -> Csr {
    let mut t = Vec::with_capacity(a.nnz());
    for r in 0..a.nrows() {
        for p in a.row_ptr[r]..a.row_ptr[r + 1] {
            t.push((a.col[p], r as u32, a.val[p]));
        }
    }
    Csr::from_triplets(a.ncols, a.nrows(), t)
}

/// A CSR matrix cut in row ranges, the rows of each range stored in order
/// of their length: consecutive rows then have equal lengths, so the
/// processor predicts where each row's loop ends (with rows in their own
/// order, of 1 to 28 entries, it mispredicts at about every row).
#[derive(Debug, Clone)]
struct SortedRows {
    /// the ranges' row bounds
    bounds: Vec<usize>,
    /// the rows in the order stored (each range's rows stay in its range)
    rows: Vec<u32>,
    ptr: Vec<usize>,
    col: Vec<u32>,
    val: Vec<f64>,
    /// the matrix's column count, above every entry of `col`
    ncols: usize,
}

impl SortedRows {
    fn new(m: &Csr, bounds: Vec<usize>) -> Self {
        let len = |r: usize| m.row_ptr[r + 1] - m.row_ptr[r];
        let mut rows: Vec<u32> = Vec::with_capacity(m.nrows());
        for w in bounds.windows(2) {
            let mut mine: Vec<u32> = (w[0] as u32..w[1] as u32).collect();
            mine.sort_by_key(|&r| (len(r as usize), r));
            rows.extend(mine);
        }
        let mut ptr = Vec::with_capacity(rows.len() + 1);
        ptr.push(0);
        let (mut col, mut val) = (Vec::with_capacity(m.nnz()), Vec::with_capacity(m.nnz()));
        for &r in &rows {
            let (a, b) = (m.row_ptr[r as usize], m.row_ptr[r as usize + 1]);
            col.extend_from_slice(&m.col[a..b]);
            val.extend_from_slice(&m.val[a..b]);
            ptr.push(col.len());
        }
        SortedRows {
            bounds,
            rows,
            ptr,
            col,
            val,
            ncols: m.ncols,
        }
    }

    /// `out = (M x)[rows]` for the rows `rows` (one of the ranges).
    // inlined, so that the wide versions of its callers widen it too
    #[inline(always)]
    fn apply(&self, rows: std::ops::Range<usize>, x: &[f64], out: &mut [f64]) {
        assert!(
            x.len() >= self.ncols,
            "a vector shorter than the matrix has columns"
        );
        let order = &self.rows[rows.clone()];
        // SAFETY: `ptr` counts up the lengths of a `Csr`'s rows to
        // `val.len() == col.len()`, and the columns are those of the
        // `Csr`, below `ncols <= x.len()`.
        unsafe {
            rows_dot(
                &self.ptr[rows.start..=rows.end],
                &self.val,
                &self.col,
                x,
                |k, acc| {
                    out[order[k] as usize - rows.start] = acc;
                },
            );
        }
    }
}

impl crate::integrate::OdeSystem for LoopOde<'_> {
    fn dim(&self) -> usize {
        self.cl.dim()
    }

    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        self.rhs_clamped(y, dy, &mut |_| {});
    }

    /// The right-hand side, with the piece taken from the clamp arguments
    /// it computes anyway.
    fn rhs_and_piece(&self, _t: f64, y: &[f64], dy: &mut [f64], piece: &mut Vec<i8>) -> bool {
        let m = self.cl.saturation;
        self.rhs_clamped(y, dy, &mut |w| crate::integrate::clamp_states(w, m, piece));
        true
    }

    fn jacobian_pattern(&self) -> (&[usize], &[usize]) {
        (&self.cl.jac_col_ptr, &self.cl.jac_row)
    }

    fn jacobian(&self, _t: f64, y: &[f64], values: &mut [f64]) {
        let mut s = self.scratch.borrow_mut();
        let w = &mut *s;
        self.cl.f.apply_par(y, w, false);
        // the copy by chunks on the team's threads (at 1,000 nodes it was
        // a tenth of the serial instructions of the whole run)
        let base = &self.cl.jac_base;
        crate::team::chunked([&mut *values], &mut Vec::new(), &|r, [v]| {
            v.copy_from_slice(&base[r]);
            0.0
        });
        let mlev = self.cl.saturation;
        for &(pos, k, v) in &self.cl.jac_terms {
            // derivative of the clamp: 1 inside (-M, M), 0 outside
            if w[k as usize].abs() < mlev {
                values[pos] += v;
            }
        }
    }

    /// One block per node `i`: the plant state `x_i` and every estimate of
    /// it, `x^_li^(p)` for all sets `p ∋ i` and members `l`. The stiff
    /// couplings (consensus, output injection, the observer's copy of
    /// `A_ii` and of the control `K_ii`) stay inside a block; what couples
    /// blocks is `A_ij` and `K_ij`, `j != i`.
    fn coupling_blocks(&self) -> Option<Vec<Vec<usize>>> {
        Some(self.cl.target_blocks())
    }

    /// The clamps are the saturated inputs `F z` (level `M`), entering
    /// through the columns of `G`.
    fn clamps(&self) -> Option<&dyn crate::integrate::Clamps> {
        Some(self)
    }

    /// The saturation state of every clamped input: -1, 0 or 1.
    fn linear_piece(&self, y: &[f64], piece: &mut Vec<i8>) -> bool {
        let mut s = self.scratch.borrow_mut();
        let w = &mut *s;
        self.cl.f.apply_par(y, w, false);
        let m = self.cl.saturation;
        crate::integrate::clamp_states(w, m, piece);
        true
    }
}

/// The saturated inputs `F z` as clamps of level `M`, entering through the
/// columns of `G`.
impl crate::integrate::Clamps for LoopOde<'_> {
    fn count(&self) -> usize {
        self.cl.saturated_count()
    }

    fn value(&self, k: usize, y: &[f64]) -> f64 {
        self.cl.f.row_product(k, y)
    }

    fn values(&self, y: &[f64], w: &mut [f64]) {
        self.cl.f.apply_par(y, w, false);
    }

    fn level(&self) -> f64 {
        self.cl.saturation
    }

    fn column(&self, k: usize, out: &mut Vec<(usize, f64)>) {
        out.clear();
        let (cols, vals) = self.g_t.row(k);
        out.extend(cols.iter().zip(vals).map(|(&c, &v)| (c as usize, v)));
    }

    /// [`LoopOde`]'s piece is `clamp_state` of `F z`.
    fn pieces_are_clamp_states(&self) -> bool {
        true
    }
}

/// A linear system `x' = A x` given as CSR (e.g. the centralized loop
/// `A + B K`), as an ODE.
pub struct LinearOde {
    blocks: Option<Vec<Vec<usize>>>,
    a: Csr,
    col_ptr: Vec<usize>,
    row: Vec<usize>,
    vals: Vec<f64>,
}

impl LinearOde {
    /// From a CSR matrix (square).
    pub fn new(a: Csr) -> Self {
        let n = a.nrows();
        let mut e: Vec<(u32, u32, f64)> = Vec::with_capacity(a.nnz() + n);
        for r in 0..n {
            for k in a.row_ptr[r]..a.row_ptr[r + 1] {
                e.push((a.col[k], r as u32, a.val[k]));
            }
            e.push((r as u32, r as u32, 0.0));
        }
        e.sort_unstable_by_key(|x| (x.0, x.1));
        let mut col_ptr = vec![0usize; n + 1];
        let mut row = Vec::new();
        let mut vals: Vec<f64> = Vec::new();
        let mut last = None;
        for (c, r, v) in e {
            if last == Some((c, r)) {
                *vals.last_mut().expect("previous") += v;
            } else {
                col_ptr[c as usize + 1] += 1;
                row.push(r as usize);
                vals.push(v);
                last = Some((c, r));
            }
        }
        for c in 0..n {
            col_ptr[c + 1] += col_ptr[c];
        }
        LinearOde {
            blocks: None,
            a,
            col_ptr,
            row,
            vals,
        }
    }

    /// Offers a partition of the state for the block-Jacobi Newton solver
    /// (e.g. one block per node).
    pub fn with_blocks(mut self, blocks: Vec<Vec<usize>>) -> Self {
        self.blocks = Some(blocks);
        self
    }
}

impl crate::integrate::OdeSystem for LinearOde {
    fn dim(&self) -> usize {
        self.a.nrows()
    }
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        self.a.apply(y, dy, false);
    }
    fn jacobian_pattern(&self) -> (&[usize], &[usize]) {
        (&self.col_ptr, &self.row)
    }
    fn jacobian(&self, _t: f64, _y: &[f64], values: &mut [f64]) {
        values.copy_from_slice(&self.vals);
    }
    fn linear_piece(&self, _y: &[f64], piece: &mut Vec<i8>) -> bool {
        piece.clear();
        true
    }
    fn coupling_blocks(&self) -> Option<Vec<Vec<usize>>> {
        self.blocks.clone()
    }
}

/// `A + B K` of the plant as CSR (the centralized reference loop).
pub fn centralized_matrix(sys: &BlockSystem, k: &[Block]) -> Csr {
    let n = sys.n();
    let dim = n * sys.nodes();
    let mut t = Vec::new();
    for blk in sys.a_blocks() {
        for r in 0..n {
            for c in 0..n {
                t.push((
                    (blk.i * n + r) as u32,
                    (blk.j * n + c) as u32,
                    blk.value[(r, c)],
                ));
            }
        }
    }
    for b in k {
        let bk = sys.b(b.i) * &b.value;
        for r in 0..n {
            for c in 0..n {
                t.push(((b.i * n + r) as u32, (b.j * n + c) as u32, bk[(r, c)]));
            }
        }
    }
    Csr::from_triplets(dim, dim, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Any range of the estimates, starting and ending inside an estimate
    /// or a node's group, against the sum entry by entry (groups of 0, 1
    /// and several estimates of 3 entries, one node without estimates).
    #[test]
    fn estimate_errors_over_any_range_add_up() {
        let n = 3;
        let per_node = [2usize, 0, 1, 4, 3];
        let mut groups = vec![n * per_node.len()];
        for c in per_node {
            groups.push(groups.last().unwrap() + c * n);
        }
        let dim = *groups.last().unwrap();
        let z: Vec<f64> = (0..dim)
            .map(|k| (k as f64 * 0.7).sin() + 0.1 * k as f64)
            .collect();
        let direct = |lo: usize, hi: usize| -> f64 {
            let mut s = 0.0;
            for g in lo..hi {
                let i = (0..per_node.len())
                    .find(|&i| groups[i] <= g && g < groups[i + 1])
                    .unwrap();
                let d = z[g] - z[i * n + (g - groups[i]) % n];
                s += d * d;
            }
            s
        };
        let start = groups[0];
        for lo in start..dim {
            for hi in lo..=dim {
                let got = estimate_error_sq(&z, n, &groups, lo..hi);
                let want = direct(lo, hi);
                assert!(
                    (got - want).abs() <= 1e-12 * want.max(1.0),
                    "{lo}..{hi}: {got} vs {want}"
                );
            }
        }
        assert!(direct(start, dim) > 1.0);
    }

    /// Rows of 0 to 9 entries, by a fixed rule.
    fn matrix(rows: usize) -> Csr {
        let mut t = Vec::new();
        for r in 0..rows {
            for k in 0..(r * 7 + 3) % 10 {
                let c = (r * 31 + k * 17) % rows;
                t.push((r as u32, c as u32, 1.0 + (r + 3 * k) as f64 * 0.01));
            }
        }
        Csr::from_triplets(rows, rows, t)
    }

    #[test]
    fn rows_sorted_by_length_give_the_products_bits() {
        let m = matrix(500);
        let x: Vec<f64> = (0..500).map(|i| (i as f64 * 0.3).cos()).collect();
        let mut plain = vec![0.0; 500];
        m.apply(&x, &mut plain, false);
        for bounds in [vec![0, 500], vec![0, 1, 250, 250, 499, 500]] {
            let s = SortedRows::new(&m, bounds.clone());
            let mut out = vec![f64::NAN; 500];
            for w in bounds.windows(2) {
                s.apply(w[0]..w[1], &x, &mut out[w[0]..w[1]]);
            }
            for (a, b) in out.iter().zip(&plain) {
                assert_eq!(a.to_bits(), b.to_bits());
            }
        }
    }

    #[test]
    fn listed_rows_add_the_products_of_the_non_empty_rows() {
        let m = matrix(300);
        let rows = m.nonempty_rows();
        assert!(rows.len() < 300 && !rows.is_empty());
        let x: Vec<f64> = (0..300).map(|i| 1.0 / (1.0 + i as f64)).collect();
        let mut plain = vec![0.0; 300];
        m.apply(&x, &mut plain, false);
        let mut out = vec![1.0; 300];
        let (lo, hi) = out.split_at_mut(120);
        m.add_listed_rows(&rows, 0, &x, lo);
        m.add_listed_rows(&rows, 120, &x, hi);
        for (a, b) in out.iter().zip(&plain) {
            assert!(
                (a - 1.0 - b).abs() <= 1e-12 * b.abs().max(1.0),
                "{a} vs {b}"
            );
        }
    }

    /// The products skip the bounds checks: they agree with a dense
    /// product on rectangular matrices (rows of every length, odd and
    /// even, empty rows), and the invariant they stand on is enforced
    /// where a matrix is made and where a vector meets it.
    #[test]
    fn row_products_match_a_dense_product() {
        let (rows, cols) = (37, 23);
        let mut t = Vec::new();
        let mut dense = vec![vec![0.0; cols]; rows];
        for r in 0..rows {
            for k in 0..(r * 5) % 12 {
                let c = (r * 13 + k * 7) % cols;
                let v = 0.5 + ((r * 3 + k) % 11) as f64 * 0.25;
                t.push((r as u32, c as u32, v));
                dense[r][c] += v;
            }
        }
        let m = Csr::from_triplets(rows, cols, t);
        assert_eq!((m.nrows(), m.ncols()), (rows, cols));
        let x: Vec<f64> = (0..cols).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut out = vec![0.0; rows];
        m.apply(&x, &mut out, false);
        for (r, o) in out.iter().enumerate() {
            let want: f64 = dense[r].iter().zip(&x).map(|(a, b)| a * b).sum();
            assert!(
                (o - want).abs() <= 1e-14 * (1.0 + want.abs()),
                "row {r}: {o} vs {want}"
            );
        }
        assert_eq!(Csr::default().nrows(), 0);
    }

    /// The products over many rows at once (`apply`, `apply_rows` on any
    /// range, overwriting and adding, and the rows sorted by length) give
    /// row by row the bits of the one-row product, which `row_product`
    /// (a clamp's value in the switch location) uses: rows of 0 to 9
    /// entries, odd and even, and empty ranges.
    #[test]
    fn products_of_many_rows_give_the_one_row_products_bits() {
        let m = matrix(211);
        let x: Vec<f64> = (0..211).map(|i| (i as f64 * 1.3).sin() * 1e3).collect();
        let want: Vec<u64> = (0..211).map(|r| m.row_product(r, &x).to_bits()).collect();
        let mut all = vec![f64::NAN; 211];
        m.apply(&x, &mut all, false);
        assert!(all.iter().zip(&want).all(|(a, &b)| a.to_bits() == b));
        for (lo, hi) in [(0, 0), (0, 1), (5, 6), (17, 80), (80, 211), (210, 211)] {
            let mut out = vec![f64::NAN; hi - lo];
            m.apply_rows(lo, &x, &mut out, false);
            let mut added = vec![0.0; hi - lo];
            m.apply_rows(lo, &x, &mut added, true);
            for (k, (a, b)) in out.iter().zip(&added).enumerate() {
                assert_eq!(a.to_bits(), want[lo + k], "row {}", lo + k);
                assert_eq!(b.to_bits(), want[lo + k], "row {} (added to 0)", lo + k);
            }
        }
        let s = SortedRows::new(&m, vec![0, 3, 3, 100, 211]);
        let mut sorted = vec![f64::NAN; 211];
        for (lo, hi) in [(0, 3), (3, 3), (3, 100), (100, 211)] {
            s.apply(lo..hi, &x, &mut sorted[lo..hi]);
        }
        assert!(sorted.iter().zip(&want).all(|(a, &b)| a.to_bits() == b));
        // the rows hold sums of several terms, where the order shows
        assert!((0..211).any(|r| m.row(r).0.len() >= 5));
    }

    #[test]
    #[should_panic(expected = "outside a 3 x 2 matrix")]
    fn an_entry_outside_the_matrix_is_refused() {
        let _ = Csr::from_triplets(3, 2, vec![(0, 0, 1.0), (2, 2, 1.0)]);
    }

    #[test]
    #[should_panic(expected = "shorter than the matrix has columns")]
    fn a_short_vector_is_refused() {
        let m = Csr::from_triplets(2, 3, vec![(0, 2, 1.0)]);
        let mut out = vec![0.0; 2];
        m.apply(&[1.0, 2.0], &mut out, false);
    }
}
