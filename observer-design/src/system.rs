//! Large-scale systems of coupled subsystems, and the paper's example.

use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use cover_graph::PhysicalNetwork;

use crate::error::check_finite;
use crate::DesignError;

/// A block of a block-sparse matrix: `value` at block position `(i, j)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// Block row (node).
    pub i: usize,
    /// Block column (node).
    pub j: usize,
    /// The block.
    pub value: Mat<f64>,
}

/// `x_i' = sum_j A_ij x_j + B_i u_i`, `y_i = C_i x_i` for `N` nodes of state
/// dimension `n`, input `m` and output `p` (MODEL.md §1).
///
/// `A` is stored as its non-zero blocks, sorted by `(i, j)`; every diagonal
/// block `A_ii` is present (zero if not given).
#[derive(Debug, Clone, PartialEq)]
pub struct BlockSystem {
    n: usize,
    m: usize,
    p: usize,
    a: Vec<Block>,
    row_start: Vec<usize>,
    b: Vec<Mat<f64>>,
    c: Vec<Mat<f64>>,
}

impl BlockSystem {
    /// Builds and checks a system.
    ///
    /// # Errors
    /// [`DesignError::Shape`] for a block of the wrong size or an index out
    /// of range, [`DesignError::NonFinite`], [`DesignError::InvalidParameter`]
    /// for a repeated block.
    pub fn new(
        n: usize,
        m: usize,
        p: usize,
        mut a: Vec<Block>,
        b: Vec<Mat<f64>>,
        c: Vec<Mat<f64>>,
    ) -> Result<Self, DesignError> {
        let nodes = b.len();
        if c.len() != nodes {
            return Err(DesignError::Shape {
                what: "C",
                expected: format!("{nodes} blocks"),
                got: format!("{}", c.len()),
            });
        }
        for (i, bi) in b.iter().enumerate() {
            if bi.nrows() != n || bi.ncols() != m {
                return Err(DesignError::Shape {
                    what: "B_i",
                    expected: format!("{n}x{m}"),
                    got: format!("{}x{} at node {i}", bi.nrows(), bi.ncols()),
                });
            }
            check_finite("B", bi.as_ref())?;
        }
        for (i, ci) in c.iter().enumerate() {
            if ci.nrows() != p || ci.ncols() != n {
                return Err(DesignError::Shape {
                    what: "C_i",
                    expected: format!("{p}x{n}"),
                    got: format!("{}x{} at node {i}", ci.nrows(), ci.ncols()),
                });
            }
            check_finite("C", ci.as_ref())?;
        }
        for blk in &a {
            if blk.i >= nodes || blk.j >= nodes {
                return Err(DesignError::Shape {
                    what: "A block index",
                    expected: format!("< {nodes}"),
                    got: format!("({}, {})", blk.i, blk.j),
                });
            }
            if blk.value.nrows() != n || blk.value.ncols() != n {
                return Err(DesignError::Shape {
                    what: "A_ij",
                    expected: format!("{n}x{n}"),
                    got: format!(
                        "{}x{} at ({}, {})",
                        blk.value.nrows(),
                        blk.value.ncols(),
                        blk.i,
                        blk.j
                    ),
                });
            }
            check_finite("A", blk.value.as_ref())?;
        }
        for i in 0..nodes {
            if !a.iter().any(|b| b.i == i && b.j == i) {
                a.push(Block {
                    i,
                    j: i,
                    value: Mat::zeros(n, n),
                });
            }
        }
        a.sort_by_key(|b| (b.i, b.j));
        if let Some(w) = a.windows(2).find(|w| w[0].i == w[1].i && w[0].j == w[1].j) {
            return Err(DesignError::InvalidParameter(format!(
                "block A_({},{}) is given twice",
                w[0].i, w[0].j
            )));
        }
        let mut row_start = vec![0; nodes + 1];
        for blk in &a {
            row_start[blk.i + 1] += 1;
        }
        for i in 0..nodes {
            row_start[i + 1] += row_start[i];
        }
        Ok(BlockSystem {
            n,
            m,
            p,
            a,
            row_start,
            b,
            c,
        })
    }

    /// Number of nodes `N`.
    pub fn nodes(&self) -> usize {
        self.b.len()
    }
    /// State dimension per node.
    pub fn n(&self) -> usize {
        self.n
    }
    /// Input dimension per node.
    pub fn m(&self) -> usize {
        self.m
    }
    /// Output dimension per node.
    pub fn p(&self) -> usize {
        self.p
    }
    /// All blocks of `A`, sorted by `(i, j)`.
    pub fn a_blocks(&self) -> &[Block] {
        &self.a
    }
    /// The blocks of block row `i` (including `A_ii`).
    pub fn a_row(&self, i: usize) -> &[Block] {
        &self.a[self.row_start[i]..self.row_start[i + 1]]
    }
    /// `A_ii`.
    pub fn a_ii(&self, i: usize) -> &Mat<f64> {
        &self
            .a_row(i)
            .iter()
            .find(|b| b.j == i)
            .expect("diagonal blocks always exist")
            .value
    }
    /// `B_i`.
    pub fn b(&self, i: usize) -> &Mat<f64> {
        &self.b[i]
    }
    /// `C_i`.
    pub fn c(&self, i: usize) -> &Mat<f64> {
        &self.c[i]
    }
    /// All `B_i`.
    pub fn b_all(&self) -> &[Mat<f64>] {
        &self.b
    }
    /// All `C_i`.
    pub fn c_all(&self) -> &[Mat<f64>] {
        &self.c
    }

    /// The physical network `N_i = { j != i : A_ij != 0 }` (directed).
    pub fn physical_network(&self) -> PhysicalNetwork {
        let nz = self
            .a
            .iter()
            .filter(|b| b.i != b.j && b.value.norm_max() > 0.0)
            .map(|b| (b.i, b.j));
        PhysicalNetwork::from_block_sparsity(self.nodes(), nz).expect("indices were checked")
    }

    /// The dense `nN x nN` matrix `A` (for small systems and tests).
    pub fn dense_a(&self) -> Mat<f64> {
        let (n, nn) = (self.n, self.n * self.nodes());
        let mut out = Mat::zeros(nn, nn);
        for blk in &self.a {
            for r in 0..n {
                for c in 0..n {
                    out[(blk.i * n + r, blk.j * n + c)] = blk.value[(r, c)];
                }
            }
        }
        out
    }

    /// The dense block-diagonal `B` (`nN x mN`).
    pub fn dense_b(&self) -> Mat<f64> {
        let (n, m, nodes) = (self.n, self.m, self.nodes());
        let mut out = Mat::zeros(n * nodes, m * nodes);
        for (i, bi) in self.b.iter().enumerate() {
            for r in 0..n {
                for c in 0..m {
                    out[(i * n + r, i * m + c)] = bi[(r, c)];
                }
            }
        }
        out
    }
}

/// Parameters of the paper's microgrid example (MODEL.md §7), per node.
#[derive(Debug, Clone, PartialEq)]
pub struct MicrogridParameters {
    /// `tau_Pi`.
    pub tau: Vec<f64>,
    /// `k_Pi`.
    pub k_p: Vec<f64>,
    /// `V_i`.
    pub v: Vec<f64>,
}

impl MicrogridParameters {
    /// Draws `tau ~ U[0.012, 0.018]`, `k_P ~ U[1e-15, 1e-14]`, `V = 110`
    /// from a seeded ChaCha8 generator (tau then k_P, node by node).
    pub fn random(nodes: usize, seed: u64) -> Self {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        let mut tau = Vec::with_capacity(nodes);
        let mut k_p = Vec::with_capacity(nodes);
        for _ in 0..nodes {
            tau.push(r.random_range(0.012..0.018));
            k_p.push(r.random_range(1e-15..1e-14));
        }
        MicrogridParameters {
            tau,
            k_p,
            v: vec![110.0; nodes],
        }
    }

    /// `c_i = k_Pi / tau_Pi`.
    pub fn c(&self, i: usize) -> f64 {
        self.k_p[i] / self.tau[i]
    }
}

/// The frequency loop of `N` droop-controlled microgrids (MODEL.md §7):
/// `n = 2`, `x_i = (delta_i, omega_i)`, `y_i = delta_i`, `B_i = [0; 1]`,
/// `A_ii = [[0, 1], [-c_i sum_j b_ij V_i V_j, -1/tau_i]]`,
/// `A_ij = [[0, 0], [c_i b_ij V_i V_j, 0]]`, `b_ij` the physical adjacency
/// (`b_ij = 1` for `j ∈ N_i`).
///
/// # Errors
/// [`DesignError::InvalidParameter`] if the parameter lengths differ from
/// the network's node count.
pub fn microgrid_system(
    phys: &PhysicalNetwork,
    par: &MicrogridParameters,
) -> Result<BlockSystem, DesignError> {
    let nodes = phys.nodes();
    if par.tau.len() != nodes || par.k_p.len() != nodes || par.v.len() != nodes {
        return Err(DesignError::InvalidParameter(format!(
            "parameters for {} nodes, network has {nodes}",
            par.tau.len()
        )));
    }
    let mut a = Vec::new();
    for i in 0..nodes {
        let ci = par.c(i);
        let mut sum = 0.0;
        for &j in phys.neighbors(i) {
            let j = j as usize;
            let w = ci * par.v[i] * par.v[j];
            sum += w;
            let mut blk = Mat::zeros(2, 2);
            blk[(1, 0)] = w;
            a.push(Block { i, j, value: blk });
        }
        let mut d = Mat::zeros(2, 2);
        d[(0, 1)] = 1.0;
        d[(1, 0)] = -sum;
        d[(1, 1)] = -1.0 / par.tau[i];
        a.push(Block { i, j: i, value: d });
    }
    let b = (0..nodes).map(|_| faer::mat![[0.0], [1.0]]).collect();
    let c = (0..nodes).map(|_| faer::mat![[1.0, 0.0]]).collect();
    BlockSystem::new(2, 1, 1, a, b, c)
}
