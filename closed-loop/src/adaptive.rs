//! The adaptive coupling of MODEL.md §4a: every member `l` of every cover
//! set `O_p` has a gain `g_l^(p)(t)` of its own in place of the fixed `g`,
//! driven by its own disagreement over the set.
//!
//! The closed loop without consensus (`g = 0`) is assembled as usual
//! ([`ClosedLoop`]); the consensus is kept apart, with unit gain, as two
//! sparse operators on the state: `W` (the consensus terms as the
//! observer equations of §4 weight them: `Pt_l^{-1}` on the leader's own
//! estimate, the identity on the followers') and `Xi` (the unweighted
//! disagreements `xi_li^(p)`). The gains are appended to the state, after
//! every estimate (one per pair `(p, l)`, sets in cover order, members
//! ascending):
//!
//! ```text
//! z'       = M_0 z + G sat_M(F z) + diag(g_(q(r))) W z
//! g_q'     = kappa * sum_{r in q} (Xi z)_r^2
//! ```
//!
//! The loop is no longer piecewise linear, so the integrator gets no clamp
//! protocol from it; its Jacobian is exact, gains included.

use crate::assembly::{
    push_block, AssemblyError, ClosedLoop, Csr, LeaderGains, LoopOde, LoopOptions, Triplets,
};
use crate::integrate::OdeSystem;
use cover_solver::Cover;
use observer_design::{Block, BlockSystem};

/// The parameters of the adaptive coupling (MODEL.md §4a).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveCoupling {
    /// The adaptation rate `kappa > 0`.
    pub kappa: f64,
    /// Every gain's initial value `g0 >= 0`.
    pub g0: f64,
}

impl AdaptiveCoupling {
    /// Parses `KAPPA` or `KAPPA:G0` (`kappa` in `(0, 1e30]`, `g0` in
    /// `[0, 1e30]`, `g0` 0 when absent).
    ///
    /// # Errors
    /// A message naming what is wrong.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (k, g) = match s.split_once(':') {
            Some((k, g)) => (k, Some(g)),
            None => (s, None),
        };
        let number = |t: &str, what: &str| -> Result<f64, String> {
            t.trim()
                .parse::<f64>()
                .map_err(|_| format!("{what} must be a number, got '{t}'"))
        };
        let kappa = number(k, "kappa")?;
        let g0 = g.map_or(Ok(0.0), |g| number(g, "g0"))?;
        let a = AdaptiveCoupling { kappa, g0 };
        a.check()?;
        Ok(a)
    }

    /// `kappa` in `(0, 1e30]` and `g0` in `[0, 1e30]`.
    ///
    /// # Errors
    /// A message naming the parameter.
    pub fn check(&self) -> Result<(), String> {
        if !(self.kappa > 0.0 && self.kappa <= 1e30) {
            return Err(format!("kappa must be in (0, 1e30], got {}", self.kappa));
        }
        if !(self.g0 >= 0.0 && self.g0 <= 1e30) {
            return Err(format!("g0 must be in [0, 1e30], got {}", self.g0));
        }
        Ok(())
    }
}

/// No gain on this row (the plant's rows).
const NO_GAIN: u32 = u32::MAX;

/// The closed loop with adaptive coupling.
#[derive(Debug, Clone)]
pub struct AdaptiveLoop {
    /// The loop without consensus (`g = 0`).
    pub cl: ClosedLoop,
    /// The parameters.
    pub adaptive: AdaptiveCoupling,
    /// `W`: the consensus terms with unit gain, as §4 weights them.
    weighted: Csr,
    /// `Xi`: the disagreements `xi_li^(p)`, unweighted.
    xi: Csr,
    /// The gain `q` of each row of the loop (`NO_GAIN` on the plant's).
    row_gain: Vec<u32>,
    /// The number of gains, `sum_p |O_p|`.
    gains: usize,
}

impl AdaptiveLoop {
    /// Assembles the loop of MODEL.md §4a: as [`ClosedLoop::new`], with
    /// `opt.coupling` unused (the gains replace it).
    ///
    /// # Errors
    /// As [`ClosedLoop::new`], and [`AssemblyError::Mismatch`] for
    /// parameters out of range.
    pub fn new(
        sys: &BlockSystem,
        comm: &cover_graph::CommNetwork,
        cover: &Cover,
        k: &[Block],
        design: &[LeaderGains],
        opt: &LoopOptions,
        adaptive: AdaptiveCoupling,
    ) -> Result<Self, AssemblyError> {
        adaptive.check().map_err(AssemblyError::Mismatch)?;
        let without = LoopOptions {
            coupling: 0.0,
            ..opt.clone()
        };
        let cl = ClosedLoop::new(sys, comm, cover, k, design, &without)?;
        let (n, dim) = (cl.n, cl.dim());
        let eye = faer::Mat::<f64>::identity(n, n);
        let (mut tw, mut tx): (Triplets, Triplets) = (Vec::new(), Vec::new());
        let mut row_gain = vec![NO_GAIN; dim];
        let mut q = 0u32;
        for (p, s) in cl.sets.iter().enumerate() {
            for &l in s {
                for &i in s {
                    let r0 = cl.estimate_index(p, l, i).expect("a member's estimate");
                    row_gain[r0..r0 + n].fill(q);
                    // MODEL.md §4: g Pt_i^{-1} sum_j a_ij (x^_ji - x^_ii) for
                    // the leader, g sum_j a_lj (x^_ji - x^_li) for a follower
                    let w = if l == i {
                        &design[i as usize].pt_inv
                    } else {
                        &eye
                    };
                    for &j in comm.neighbors(l as usize) {
                        if let Some(c0) = cl.estimate_index(p, j, i) {
                            push_block(&mut tw, r0, c0, w, 1.0);
                            push_block(&mut tw, r0, r0, w, -1.0);
                            push_block(&mut tx, r0, c0, &eye, 1.0);
                            push_block(&mut tx, r0, r0, &eye, -1.0);
                        }
                    }
                }
                q += 1;
            }
        }
        Ok(AdaptiveLoop {
            weighted: Csr::from_triplets(dim, dim, tw),
            xi: Csr::from_triplets(dim, dim, tx),
            row_gain,
            gains: q as usize,
            cl,
            adaptive,
        })
    }

    /// The number of gains, `sum_p |O_p|`.
    pub fn gain_count(&self) -> usize {
        self.gains
    }

    /// Total state dimension: the loop's and the gains.
    pub fn dim(&self) -> usize {
        self.cl.dim() + self.gains
    }

    /// The initial state: [`ClosedLoop::initial_state`], then every gain
    /// at `g0`.
    pub fn initial_state(&self, x0: &[f64], xhat0: &[f64]) -> Vec<f64> {
        let mut z = self.cl.initial_state(x0, xhat0);
        z.resize(self.dim(), self.adaptive.g0);
        z
    }
}

/// The adaptive loop as an ODE.
pub struct AdaptiveOde<'a> {
    al: &'a AdaptiveLoop,
    inner: LoopOde<'a>,
    /// the inner loop's Jacobian, before it is scattered
    scratch: std::cell::RefCell<Vec<f64>>,
    col_ptr: Vec<usize>,
    row: Vec<usize>,
    /// where each entry of the inner Jacobian's pattern goes
    inner_pos: Vec<usize>,
    /// where each entry of `W` goes (`d z'_r / d z_c`)
    w_pos: Vec<usize>,
    /// where each entry of `Xi` goes (`d g_q' / d z_c`)
    xi_pos: Vec<usize>,
    /// where `d z'_r / d g_q(r)` goes, for every row with a gain
    gain_pos: Vec<usize>,
}

impl<'a> AdaptiveOde<'a> {
    /// Wraps an assembled adaptive loop.
    pub fn new(al: &'a AdaptiveLoop) -> Self {
        let inner = LoopOde::new(&al.cl);
        let dim = al.cl.dim();
        let total = al.dim();
        // (column, row) of every entry
        let mut e: Vec<(usize, usize)> = Vec::new();
        let (icp, ir) = inner.jacobian_pattern();
        for c in 0..dim {
            e.extend(ir[icp[c]..icp[c + 1]].iter().map(|&r| (c, r)));
        }
        let each = |m: &Csr, f: &mut dyn FnMut(usize, usize)| {
            for r in 0..m.nrows() {
                for &c in m.row(r).0 {
                    f(r, c as usize);
                }
            }
        };
        let rg = &al.row_gain;
        each(&al.weighted, &mut |r, c| e.push((c, r)));
        each(&al.xi, &mut |r, c| e.push((c, dim + rg[r] as usize)));
        e.extend(
            (0..dim)
                .filter(|&r| rg[r] != NO_GAIN)
                .map(|r| (dim + rg[r] as usize, r)),
        );
        e.extend((dim..total).map(|k| (k, k)));
        e.sort_unstable();
        e.dedup();
        let mut col_ptr = vec![0usize; total + 1];
        for &(c, _) in &e {
            col_ptr[c + 1] += 1;
        }
        for c in 0..total {
            col_ptr[c + 1] += col_ptr[c];
        }
        let row: Vec<usize> = e.iter().map(|&(_, r)| r).collect();
        let pos = |c: usize, r: usize| {
            col_ptr[c]
                + row[col_ptr[c]..col_ptr[c + 1]]
                    .binary_search(&r)
                    .expect("in pattern")
        };
        let mut inner_pos = Vec::with_capacity(ir.len());
        for c in 0..dim {
            inner_pos.extend(ir[icp[c]..icp[c + 1]].iter().map(|&r| pos(c, r)));
        }
        let (mut w_pos, mut xi_pos) = (Vec::new(), Vec::new());
        each(&al.weighted, &mut |r, c| w_pos.push(pos(c, r)));
        each(&al.xi, &mut |r, c| {
            xi_pos.push(pos(c, dim + rg[r] as usize))
        });
        let gain_pos = (0..dim)
            .filter(|&r| rg[r] != NO_GAIN)
            .map(|r| pos(dim + rg[r] as usize, r))
            .collect();
        AdaptiveOde {
            al,
            scratch: std::cell::RefCell::new(vec![0.0; ir.len()]),
            inner,
            col_ptr,
            row,
            inner_pos,
            w_pos,
            xi_pos,
            gain_pos,
        }
    }
}

impl OdeSystem for AdaptiveOde<'_> {
    fn dim(&self) -> usize {
        self.al.dim()
    }

    /// MODEL.md §4a, with the consensus of §4:
    ///
    /// ```text
    /// x^_li^(p)' = (§4 without consensus) + g_l^(p) W_li sum_{j in O_p} a_lj (x^_ji^(p) - x^_li^(p))
    /// g_l^(p)'   = kappa * sum_{i in O_p} ||xi_li^(p)||^2
    /// ```
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        let al = self.al;
        let dim = al.cl.dim();
        let (z, g) = y.split_at(dim);
        let (dz, dg) = dy.split_at_mut(dim);
        self.inner.rhs(t, z, dz);
        dg.fill(0.0);
        for (r, &q) in al.row_gain.iter().enumerate() {
            if q != NO_GAIN {
                dz[r] += g[q as usize] * al.weighted.row_product(r, z);
                let x = al.xi.row_product(r, z);
                dg[q as usize] += x * x;
            }
        }
        for v in dg.iter_mut() {
            *v *= al.adaptive.kappa;
        }
    }

    fn jacobian_pattern(&self) -> (&[usize], &[usize]) {
        (&self.col_ptr, &self.row)
    }

    /// The fixed loop's blocks (one per node: `x_i` and every estimate of
    /// it), and the gains of each set's members with the block of the
    /// set's first node.
    fn coupling_blocks(&self) -> Option<Vec<Vec<usize>>> {
        let mut b = self.al.cl.target_blocks();
        let mut q = self.al.cl.dim();
        for s in &self.al.cl.sets {
            for _ in s {
                b[s[0] as usize].push(q);
                q += 1;
            }
        }
        Some(b)
    }

    fn jacobian(&self, t: f64, y: &[f64], values: &mut [f64]) {
        let al = self.al;
        let dim = al.cl.dim();
        let (z, g) = y.split_at(dim);
        let mut s = self.scratch.borrow_mut();
        self.inner.jacobian(t, z, &mut s);
        values.fill(0.0);
        for (&p, &v) in self.inner_pos.iter().zip(s.iter()) {
            values[p] += v;
        }
        let (mut kw, mut kx, mut kg) = (0, 0, 0);
        for (r, &q) in al.row_gain.iter().enumerate() {
            let (cw, vw) = al.weighted.row(r);
            let (cx, vx) = al.xi.row(r);
            if q == NO_GAIN {
                // the plant's rows: no consensus
                debug_assert!(cw.is_empty() && cx.is_empty());
                continue;
            }
            let gq = g[q as usize];
            for &v in vw {
                values[self.w_pos[kw]] += gq * v;
                kw += 1;
            }
            values[self.gain_pos[kg]] += al.weighted.row_product(r, z);
            kg += 1;
            let twice = 2.0 * al.adaptive.kappa * al.xi.row_product(r, z);
            for &v in vx {
                values[self.xi_pos[kx]] += twice * v;
                kx += 1;
            }
        }
    }
}
