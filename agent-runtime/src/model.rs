//! One agent's part of a design (MODEL.md §9): its state layout, the
//! local dynamics `z_l' = F_l z_l + G_l w_l + H_l y_l` and the sampled
//! update `z_l(t_{k+1}) = Phi_l z_l(t_k) + Psi_l (G_l w_l[k] + H_l y_l(t_k))`.
//!
//! `F_l`, `G_l` and the control map are cut out of the closed loop's
//! operator `M` ([`closed_loop::assembly::ClosedLoop`]): the rows of agent
//! `l`'s estimates, split by whose state each column is. So an agent's
//! continuous-time dynamics are, entry for entry, those that `cbdo
//! simulate` integrates; only the sampling differs.

use closed_loop::assembly::{ClosedLoop, LoopOptions};
use closed_loop::design_file::Design;
use faer::Mat;

use crate::RuntimeError;

/// One cover set of an agent: `O_p`, and where the agent's estimates
/// `x^_li^(p)` (`i ∈ O_p` ascending) sit in its state.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentSet {
    /// The set's index in the cover.
    pub p: usize,
    /// Its members, ascending.
    pub members: Vec<u32>,
    /// The position of the agent's first estimate of the set in `z_l`
    /// (`n |O_p|` entries follow).
    pub offset: usize,
}

/// Where a neighbour's message for one set goes in `w_l`: the estimates
/// `x^_ji^(p)` (`i ∈ O_p` ascending) of communication neighbour `j`.
#[derive(Debug, Clone, PartialEq)]
pub struct InputSlot {
    /// The set.
    pub p: usize,
    /// The sending neighbour.
    pub from: u32,
    /// The slot's first entry in `w_l`.
    pub offset: usize,
    /// `n |O_p|`.
    pub len: usize,
}

/// One gain block of the agent's applied control,
/// `K_lj sat_M(x-_lj)` with `x-_lj` the mean of the listed estimates.
#[derive(Debug, Clone)]
pub struct ControlTerm {
    /// `K_lj` (`m x n`).
    pub k: Mat<f64>,
    /// The positions in `z_l` of the estimates `x^_lj^(q)`, `q ∈ P_l`,
    /// `j ∈ O_q` (each `n` entries).
    pub estimates: Vec<usize>,
}

/// A sparse matrix by rows: `(row, column, value)` sorted by row.
pub type Triplets = Vec<(u32, u32, f64)>;

/// Agent `l`'s share of the design.
#[derive(Debug, Clone)]
pub struct AgentModel {
    /// The agent (node) id.
    pub id: usize,
    /// State dimension per node.
    pub n: usize,
    /// Output dimension per node.
    pub p_out: usize,
    /// The agent's cover sets `P_l`, in cover order.
    pub sets: Vec<AgentSet>,
    /// The neighbours' messages it uses, ordered by `(p, from)`.
    pub inputs: Vec<InputSlot>,
    /// `F_l` (dense, `n D(P_l)` square).
    pub f: Mat<f64>,
    /// `G_l`, sparse, `n D(P_l) x len(w_l)`.
    pub g: Triplets,
    /// `H_l = L_l` on the rows of the agent's own estimates `x^_ll^(p)`:
    /// `(offset in z_l, L_l)` per set.
    pub h_rows: Vec<usize>,
    /// `L_l` (`n x p`).
    pub l_gain: Mat<f64>,
    /// The applied control's terms.
    pub control: Vec<ControlTerm>,
    /// Input dimension per node.
    pub m_in: usize,
    /// The initial state `z_l(0)` (every estimate of node `i` at `xhat0_i`).
    pub z0: Vec<f64>,
    /// The corrections' own-state part of `F_l` (MODEL.md §9a): the
    /// leader's `-L_l C_l` and the consensus self terms `-g deg W`.
    pub f_correction: Mat<f64>,
    /// The control estimates' part of `F_l`: `B_i K_ij / N_{j,l}` on the
    /// agent's estimates of `j` (the observers' `u^_li`).
    pub f_input: Mat<f64>,
}

impl AgentModel {
    /// `n D(P_l)`.
    pub fn dim(&self) -> usize {
        self.f.nrows()
    }

    /// `len(w_l)`.
    pub fn input_dim(&self) -> usize {
        self.inputs.last().map_or(0, |s| s.offset + s.len)
    }

    /// The slot of the message from `from` for set `p`.
    pub fn slot(&self, p: usize, from: u32) -> Option<&InputSlot> {
        self.inputs
            .binary_search_by(|s| (s.p, s.from).cmp(&(p, from)))
            .ok()
            .map(|k| &self.inputs[k])
    }

    /// The initial value of the slot `s` (before any message: the sender's
    /// initial estimates, which are those of this agent's same set).
    pub fn initial_input(&self) -> Vec<f64> {
        let mut w = vec![0.0; self.input_dim()];
        for s in &self.inputs {
            let own = self.sets.iter().find(|a| a.p == s.p).expect("own set");
            w[s.offset..s.offset + s.len].copy_from_slice(&self.z0[own.offset..own.offset + s.len]);
        }
        w
    }
}

/// Who owns one estimate of the closed loop's state: agent, its local
/// index, and the set and node position the estimate belongs to.
#[derive(Debug, Clone, Copy)]
struct Owner {
    agent: u32,
    local: u32,
    set: u32,
    /// `b n + component`: the position inside the set's `n |O_p|` block.
    within: u32,
}

/// Every agent's model of a design (MODEL.md §9), cut out of the closed
/// loop `cbdo simulate` assembles.
///
/// # Errors
/// [`RuntimeError::Design`] when the closed loop cannot be assembled.
pub fn agent_models(design: &Design) -> Result<Vec<AgentModel>, RuntimeError> {
    if design.adaptive.is_some() {
        return Err(RuntimeError::Design(
            "the design has adaptive coupling (key \"adaptive\", MODEL.md §4a), whose agents are \
             not linear; the agent runtime runs fixed-coupling designs only (simulate this one \
             with cbdo simulate)"
                .into(),
        ));
    }
    let opt = LoopOptions {
        saturation: design.saturation,
        coupling: design.coupling,
        leader_uses_applied_input: false,
    };
    let cl = ClosedLoop::new(
        &design.sys,
        &design.comm,
        &design.cover,
        &design.k,
        &design.gains,
        &opt,
    )
    .map_err(|e| RuntimeError::Design(e.to_string()))?;
    let n = design.sys.n();
    let nodes = design.sys.nodes();
    let plant_dim = n * nodes;
    let sets = design.cover.sets();
    // the owner of every estimate of the loop's state
    let mut owner = vec![
        Owner {
            agent: u32::MAX,
            local: 0,
            set: 0,
            within: 0
        };
        cl.dim()
    ];
    let mut layouts: Vec<Vec<AgentSet>> = vec![Vec::new(); nodes];
    for (l, layout) in layouts.iter_mut().enumerate() {
        let mut off = 0usize;
        for &q in design.cover.memberships(l) {
            let s = &sets[q as usize];
            for (b, &i) in s.iter().enumerate() {
                let e = cl.estimate_index(q as usize, l as u32, i).expect("member");
                for c in 0..n {
                    owner[e + c] = Owner {
                        agent: l as u32,
                        local: (off + b * n + c) as u32,
                        set: q,
                        within: (b * n + c) as u32,
                    };
                }
            }
            layout.push(AgentSet {
                p: q as usize,
                members: s.clone(),
                offset: off,
            });
            off += n * s.len();
        }
    }
    let mut models = Vec::with_capacity(nodes);
    for (l, layout) in layouts.into_iter().enumerate() {
        models.push(cut_agent(design, &cl, &owner, l, layout, plant_dim)?);
    }
    Ok(models)
}

/// Agent `l`'s rows of `M`, split into `F_l` (its own estimates), `G_l`
/// (its neighbours') and the output injection (the plant's columns, which
/// are `L_l C_l` and become `L_l y_l`).
fn cut_agent(
    design: &Design,
    cl: &ClosedLoop,
    owner: &[Owner],
    l: usize,
    layout: Vec<AgentSet>,
    plant_dim: usize,
) -> Result<AgentModel, RuntimeError> {
    let n = design.sys.n();
    let dim: usize = layout.iter().map(|s| n * s.members.len()).sum();
    // the neighbours' slots: j ∈ C_l ∩ O_p, ordered by (p, j)
    let mut inputs = Vec::new();
    let mut woff = 0usize;
    for s in &layout {
        for &j in design.comm.neighbors(l) {
            if s.members.binary_search(&j).is_ok() {
                let len = n * s.members.len();
                inputs.push(InputSlot {
                    p: s.p,
                    from: j,
                    offset: woff,
                    len,
                });
                woff += len;
            }
        }
    }
    let mut model = AgentModel {
        id: l,
        n,
        p_out: design.sys.p(),
        sets: layout,
        inputs,
        f: Mat::zeros(dim, dim),
        g: Vec::new(),
        h_rows: Vec::new(),
        l_gain: design.gains[l].l.clone(),
        control: Vec::new(),
        m_in: design.sys.m(),
        z0: Vec::new(),
        f_correction: Mat::zeros(dim, dim),
        f_input: Mat::zeros(dim, dim),
    };
    let mut rows: Vec<(usize, usize)> = Vec::with_capacity(dim); // (global, local)
    for s in &model.sets {
        for (b, &i) in s.members.iter().enumerate() {
            let e = cl.estimate_index(s.p, l as u32, i).expect("member");
            for c in 0..n {
                rows.push((e + c, s.offset + b * n + c));
            }
            if i as usize == l {
                model.h_rows.push(s.offset + b * n);
            }
        }
    }
    for &(global, local) in &rows {
        let (cols, vals) = cl.m.row(global);
        for (&c, &v) in cols.iter().zip(vals) {
            let c = c as usize;
            if c < plant_dim {
                // L_l C_l x_l: only the leader's rows see the plant
                if c / n != l {
                    return Err(RuntimeError::Design(format!(
                        "agent {l}'s estimates read the state of node {}: only its own output may enter",
                        c / n
                    )));
                }
                continue;
            }
            let o = owner[c];
            if o.agent as usize == l {
                model.f[(local, o.local as usize)] += v;
            } else {
                let slot = model.slot(o.set as usize, o.agent).ok_or_else(|| {
                    RuntimeError::Design(format!(
                        "agent {l} uses agent {}'s estimates in set {} without a communication edge",
                        o.agent, o.set
                    ))
                })?;
                model
                    .g
                    .push((local as u32, (slot.offset + o.within as usize) as u32, v));
            }
        }
    }
    model.g.sort_unstable_by_key(|&(r, c, _)| (r, c));
    model.control = control_terms(design, &model);
    model.z0 = initial_state(design, &model);
    split_f(design, &mut model);
    Ok(model)
}

/// `u_l = sum_j K_lj sat_M(x-_lj)` (MODEL.md §5): for each gain block of
/// row `l`, the agent's estimates of `j` that are averaged.
fn control_terms(design: &Design, model: &AgentModel) -> Vec<ControlTerm> {
    let n = model.n;
    let mut terms = Vec::new();
    for blk in design.k.iter().filter(|b| b.i == model.id) {
        let mut estimates = Vec::new();
        for s in &model.sets {
            if let Ok(b) = s.members.binary_search(&(blk.j as u32)) {
                estimates.push(s.offset + b * n);
            }
        }
        terms.push(ControlTerm {
            k: blk.value.clone(),
            estimates,
        });
    }
    terms
}

/// Every estimate of node `i` at `xhat0_i` (the design file's `xhat0`).
fn initial_state(design: &Design, model: &AgentModel) -> Vec<f64> {
    let n = model.n;
    let mut z = vec![0.0; model.dim()];
    for s in &model.sets {
        for (b, &i) in s.members.iter().enumerate() {
            let i = i as usize;
            z[s.offset + b * n..s.offset + (b + 1) * n]
                .copy_from_slice(&design.xhat0[i * n..(i + 1) * n]);
        }
    }
    z
}

/// `F_l`'s parts for the sampled-data redesign (MODEL.md §9a), from the
/// design's gains as §4 writes them: the corrections acting on the agent's
/// own estimates (`-L_l C_l` on its estimates of itself, `-g deg W` on every
/// estimate, `W = Pt_l^{-1}` for the leader, `I` otherwise) and the control
/// estimates `u^_li = sum_j K_ij x-_lj` (`B_i K_ij / N_{j,l}` on each of its
/// estimates of `j`).
fn split_f(design: &Design, model: &mut AgentModel) {
    let (n, l) = (model.n, model.id);
    let g = design.coupling;
    let lc = &design.gains[l].l * design.sys.c(l);
    let eye = Mat::<f64>::identity(n, n);
    let mut corr = Mat::<f64>::zeros(model.dim(), model.dim());
    let mut inp = Mat::<f64>::zeros(model.dim(), model.dim());
    for s in &model.sets {
        let deg = design
            .comm
            .neighbors(l)
            .iter()
            .filter(|j| s.members.binary_search(j).is_ok())
            .count() as f64;
        for (b, &i) in s.members.iter().enumerate() {
            let r0 = s.offset + b * n;
            let leader = i as usize == l;
            let w = if leader {
                &design.gains[l].pt_inv
            } else {
                &eye
            };
            for r in 0..n {
                for c in 0..n {
                    corr[(r0 + r, r0 + c)] -= g * deg * w[(r, c)];
                    if leader {
                        corr[(r0 + r, r0 + c)] -= lc[(r, c)];
                    }
                }
            }
            for blk in design.k.iter().filter(|k| k.i == i as usize) {
                let est: Vec<usize> = model
                    .sets
                    .iter()
                    .filter_map(|q| {
                        q.members
                            .binary_search(&(blk.j as u32))
                            .ok()
                            .map(|bj| q.offset + bj * n)
                    })
                    .collect();
                if est.is_empty() {
                    continue;
                }
                let bk = design.sys.b(i as usize) * &blk.value;
                let wt = 1.0 / est.len() as f64;
                for &e in &est {
                    for r in 0..n {
                        for c in 0..n {
                            inp[(r0 + r, e + c)] += wt * bk[(r, c)];
                        }
                    }
                }
            }
        }
    }
    model.f_correction = corr;
    model.f_input = inp;
}
