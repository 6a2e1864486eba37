//! Agents and groups of agents (one process's share), MODEL.md §9.

use crate::discrete;
use crate::faults::FaultModel;
use crate::model::AgentModel;

/// One message: agent `from`'s estimates `x^_ji^(p)` (`i ∈ O_p`
/// ascending) for `to`, stamped with the sample `stamp`, usable from the
/// sample `usable` on (the fault model's delay).
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    /// The cover set.
    pub p: u32,
    /// The sender.
    pub from: u32,
    /// The receiver.
    pub to: u32,
    /// The sample it was sent at.
    pub stamp: u64,
    /// The sample from which it is usable.
    pub usable: u64,
    /// `n |O_p|` values.
    pub values: Vec<f64>,
}

/// How an agent's continuous observer becomes a sampled one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObserverKind {
    /// MODEL.md §9: the exact zero-order hold of the continuous observer.
    #[default]
    Emulation,
    /// MODEL.md §9a: a correction step, then the model's exact prediction.
    Discrete,
}

/// One running agent: its model, `[Phi | Psi]`, its estimates `z_l` and
/// the newest message held from each neighbour and set (`w_l`).
#[derive(Debug, Clone)]
pub struct Agent {
    model: AgentModel,
    pp: Vec<f64>,
    z: Vec<f64>,
    w: Vec<f64>,
    /// The stamp of the message held in each input slot (`None`: the
    /// initial estimates).
    stamps: Vec<Option<u64>>,
    r: Vec<f64>,
    next: Vec<f64>,
    saturation: f64,
}

impl Agent {
    /// The agent of `model` sampled at period `h`, at its initial state.
    pub fn new(model: AgentModel, h: f64, saturation: f64, observer: ObserverKind) -> Self {
        let pp = match observer {
            ObserverKind::Emulation => discrete::zoh(&model.f, h),
            ObserverKind::Discrete => {
                discrete::redesign(&model.f, &model.f_input, &model.f_correction, h)
            }
        };
        let d = model.dim();
        let w = model.initial_input();
        Agent {
            pp,
            z: model.z0.clone(),
            stamps: vec![None; model.inputs.len()],
            w,
            r: vec![0.0; d],
            next: vec![0.0; d],
            saturation,
            model,
        }
    }

    /// The agent's id.
    pub fn id(&self) -> usize {
        self.model.id
    }

    /// Its model.
    pub fn model(&self) -> &AgentModel {
        &self.model
    }

    /// Its estimates `z_l`.
    pub fn state(&self) -> &[f64] {
        &self.z
    }

    /// Bytes of the agent's run-time data (`[Phi | Psi]`, `G_l`, states).
    pub fn memory_bytes(&self) -> usize {
        8 * (self.pp.len() + self.z.len() + self.w.len() + self.r.len() + self.next.len())
            + 16 * self.model.g.len()
            + 8 * self.stamps.len()
    }

    /// Cold restart: estimates and held messages back to their initial
    /// values.
    pub fn reset(&mut self) {
        self.z.copy_from_slice(&self.model.z0);
        self.w = self.model.initial_input();
        self.stamps.iter_mut().for_each(|s| *s = None);
    }

    /// `u_l = sum_j K_lj sat_M(x-_lj)` from the current estimates
    /// (MODEL.md §5, §9).
    pub fn control(&self) -> Vec<f64> {
        let (n, m) = (self.model.n, self.model.m_in);
        let mut u = vec![0.0; m];
        let mut fused = vec![0.0; n];
        for t in &self.model.control {
            let w = 1.0 / t.estimates.len() as f64;
            for (c, f) in fused.iter_mut().enumerate() {
                let s: f64 = t.estimates.iter().map(|&e| w * self.z[e + c]).sum();
                *f = s.clamp(-self.saturation, self.saturation);
            }
            for (r, ur) in u.iter_mut().enumerate() {
                for (c, f) in fused.iter().enumerate() {
                    *ur += t.k[(r, c)] * f;
                }
            }
        }
        u
    }

    /// The messages of sample `k` (MODEL.md §9): for every set `O_p ∈ P_l`
    /// and every communication neighbour in it, the agent's estimates of
    /// the set, as `(p, to, values)`.
    pub fn messages(&self, neighbours: &[u32]) -> Vec<(u32, u32, &[f64])> {
        let mut out = Vec::new();
        for s in &self.model.sets {
            let vals = &self.z[s.offset..s.offset + self.model.n * s.members.len()];
            for &j in neighbours {
                if s.members.binary_search(&j).is_ok() {
                    out.push((s.p as u32, j, vals));
                }
            }
        }
        out
    }

    /// Holds `env` if it is newer than what its slot holds.
    pub fn receive(&mut self, env: &Envelope) {
        let Some(k) = self.slot_index(env.p as usize, env.from) else {
            return;
        };
        if self.stamps[k].is_some_and(|s| s >= env.stamp) {
            return;
        }
        let s = &self.model.inputs[k];
        if env.values.len() == s.len {
            self.w[s.offset..s.offset + s.len].copy_from_slice(&env.values);
            self.stamps[k] = Some(env.stamp);
        }
    }

    /// The stamp of the message held from `from` for set `p` (`None`: none
    /// yet, or no such neighbour).
    pub fn held_stamp(&self, p: usize, from: u32) -> Option<u64> {
        self.slot_index(p, from).and_then(|k| self.stamps[k])
    }

    fn slot_index(&self, p: usize, from: u32) -> Option<usize> {
        self.model
            .inputs
            .binary_search_by(|s| (s.p, s.from).cmp(&(p, from)))
            .ok()
    }

    /// `z_l(t_{k+1}) = Phi_l z_l(t_k) + Psi_l (G_l w_l[k] + H_l y_l(t_k))`.
    pub fn update(&mut self, y: &[f64]) {
        self.r.iter_mut().for_each(|v| *v = 0.0);
        for &(row, col, v) in &self.model.g {
            self.r[row as usize] += v * self.w[col as usize];
        }
        let (n, p) = (self.model.n, self.model.p_out);
        for &row in &self.model.h_rows {
            for c in 0..n {
                let mut s = 0.0;
                for q in 0..p {
                    s += self.model.l_gain[(c, q)] * y[q];
                }
                self.r[row + c] += s;
            }
        }
        discrete::apply(&self.pp, &self.z, &self.r, &mut self.next);
        std::mem::swap(&mut self.z, &mut self.next);
    }

    /// `sum ||x^_li^(p) - x_i||^2` over the agent's estimates, in state order.
    pub fn squared_error(&self, x: &[f64]) -> f64 {
        let n = self.model.n;
        let mut acc = 0.0;
        for s in &self.model.sets {
            for (b, &i) in s.members.iter().enumerate() {
                let e = s.offset + b * n;
                for c in 0..n {
                    let d = self.z[e + c] - x[i as usize * n + c];
                    acc += d * d;
                }
            }
        }
        acc
    }

    /// The largest magnitude of its estimates (NaN counts as infinite).
    pub fn largest(&self) -> f64 {
        self.z.iter().fold(0.0f64, |a, v| {
            if v.is_nan() {
                f64::INFINITY
            } else {
                a.max(v.abs())
            }
        })
    }
}

/// Message counts of a group.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Traffic {
    /// Messages sent (by agents that were up), lost ones included.
    pub sent: u64,
    /// Messages the network lost.
    pub lost: u64,
    /// Messages that became usable while their receiver was down.
    pub dropped_down: u64,
    /// Payload bytes sent (`8 n |O_p|` a message), per hosted agent.
    pub bytes: Vec<(usize, u64)>,
}

/// The agents of one process, with the fault model and the messages in
/// flight towards them.
#[derive(Debug, Clone)]
pub struct AgentGroup {
    agents: Vec<Agent>,
    neighbours: Vec<Vec<u32>>,
    faults: FaultModel,
    pending: Vec<Envelope>,
    traffic: Traffic,
}

impl AgentGroup {
    /// A group of agents with their communication neighbours.
    pub fn new(agents: Vec<Agent>, neighbours: Vec<Vec<u32>>, faults: FaultModel) -> Self {
        let bytes = agents.iter().map(|a| (a.id(), 0)).collect();
        AgentGroup {
            agents,
            neighbours,
            faults,
            pending: Vec::new(),
            traffic: Traffic {
                bytes,
                ..Traffic::default()
            },
        }
    }

    /// The hosted agents.
    pub fn agents(&self) -> &[Agent] {
        &self.agents
    }

    /// The message counts so far.
    pub fn traffic(&self) -> &Traffic {
        &self.traffic
    }

    /// Puts back message counts taken earlier (a process that exchanged
    /// a sample's messages before it learnt that the run had stopped there).
    pub fn restore_traffic(&mut self, t: Traffic) {
        self.traffic = t;
    }

    /// Starts sample `k`: cold restarts happen now.
    pub fn begin(&mut self, k: u64) {
        for a in &mut self.agents {
            if self.faults.restart_at(a.id(), k) == Some(false) {
                a.reset();
            }
        }
    }

    /// The controls `u_l(t_k)` of the agents that are up at `k`.
    pub fn controls(&self, k: u64) -> Vec<(usize, Vec<f64>)> {
        self.agents
            .iter()
            .filter(|a| !self.faults.is_down(a.id(), k))
            .map(|a| (a.id(), a.control()))
            .collect()
    }

    /// The messages stamped `k` of the agents that are up, minus those the
    /// network loses, each with the sample it is usable from.
    pub fn outgoing(&mut self, k: u64) -> Vec<Envelope> {
        let mut out = Vec::new();
        for (idx, (a, nb)) in self.agents.iter().zip(&self.neighbours).enumerate() {
            if self.faults.is_down(a.id(), k) {
                continue;
            }
            for (p, to, vals) in a.messages(nb) {
                self.traffic.sent += 1;
                self.traffic.bytes[idx].1 += 8 * vals.len() as u64;
                match self.faults.fate(p as usize, a.id(), to as usize, k) {
                    None => self.traffic.lost += 1,
                    Some(usable) => out.push(Envelope {
                        p,
                        from: a.id() as u32,
                        to,
                        stamp: k,
                        usable,
                        values: vals.to_vec(),
                    }),
                }
            }
        }
        out
    }

    /// Takes the messages for this group's agents and hands every message
    /// usable at `k` to its receiver (lost to a receiver that is down).
    pub fn deliver(&mut self, k: u64, incoming: Vec<Envelope>) {
        self.pending.extend(incoming);
        let mut keep = Vec::with_capacity(self.pending.len());
        for env in std::mem::take(&mut self.pending) {
            if env.usable > k {
                keep.push(env);
                continue;
            }
            let Ok(idx) = self
                .agents
                .binary_search_by_key(&(env.to as usize), Agent::id)
            else {
                continue;
            };
            if self.faults.is_down(env.to as usize, k) {
                self.traffic.dropped_down += 1;
            } else {
                self.agents[idx].receive(&env);
            }
        }
        self.pending = keep;
    }

    /// Updates every agent that is up at `k`, `y(l)` giving `y_l(t_k)`.
    pub fn update(&mut self, k: u64, y: &dyn Fn(usize) -> Vec<f64>) {
        for a in &mut self.agents {
            if !self.faults.is_down(a.id(), k) {
                let yl = y(a.id());
                a.update(&yl);
            }
        }
    }
}
