//! The paper's example (MODEL.md §7) and, generally, a complete closed-loop
//! scenario: system, networks, cover, gains, initial state.

use cover_graph::{random_grid, rewire_communication, CommNetwork, PhysicalNetwork};
use cover_solver::{Cover, CoverProblem, CoverStrategy, PairMerge, PaperGreedy};
use observer_design::{
    decoupling_gains, design_nodes, microgrid_system, theorem1_bound, Block, BlockSystem,
    DesignError, HighGainSettings, MicrogridParameters, NodeDesign, Theorem1Bound,
    THETA_SEARCH_MAX,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::adaptive::AdaptiveLoop;
use crate::assembly::{centralized_matrix, AssemblyError, ClosedLoop, LeaderGains, LoopOptions};
use crate::design_file::Design;
use crate::integrate::{IntegrationError, Integrator};
use crate::simulate::{
    simulate_adaptive, simulate_linear, simulate_loop, SimulationResult, SimulationSettings,
};

/// Extra keys of a design file (name, value).
pub type ExtraKeys = Vec<(&'static str, serde_json::Value)>;

/// Which cover the observers use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoverKind {
    /// The paper's cover (MODEL.md §3).
    Paper,
    /// The traditional observer: one set of all nodes.
    Full,
    /// The pair-merge strategy (total objective): fewer observer states.
    PairMerge,
}

/// The controller of a design (MODEL.md §5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Controller {
    /// The example's decoupling design (MODEL.md §7).
    Decoupling,
    /// The centralized LQR with `Q = q I`, `R = r I`, truncated to each
    /// node's physical neighbours (dense: up to [`DENSE_LQR_STATES`]).
    Lqr {
        /// State weight.
        q: f64,
        /// Input weight.
        r: f64,
    },
    /// An LQR per node on its `hops`-hop neighbourhood, truncated the same
    /// way (any size).
    LocalizedLqr {
        /// Neighbourhood radius, in `[1, 20]`.
        hops: usize,
        /// State weight.
        q: f64,
        /// Input weight.
        r: f64,
    },
}

/// The largest system [`Controller::Lqr`] designs.
pub const DENSE_LQR_STATES: usize = 4000;

impl Controller {
    /// Parses `decoupling`, `lqr` or `localized-lqr:K` (`K` in `[1, 20]`),
    /// with the LQR weights `q` and `r`.
    ///
    /// # Errors
    /// A message saying what is wrong.
    pub fn parse(s: &str, q: f64, r: f64) -> Result<Self, String> {
        match s {
            "decoupling" => return Ok(Self::Decoupling),
            "lqr" => return Ok(Self::Lqr { q, r }),
            _ => {}
        }
        let k = s.strip_prefix("localized-lqr:").ok_or_else(|| {
            let shown = match s.char_indices().nth(40) {
                Some((i, _)) => format!("{}... ({} bytes)", &s[..i], s.len()),
                None => s.to_string(),
            };
            format!("expected decoupling, lqr or localized-lqr:K, got '{shown}'")
        })?;
        let hops = k
            .parse::<usize>()
            .ok()
            .filter(|k| (1..=20).contains(k))
            .ok_or("localized-lqr:K needs K, the hops, in [1, 20]")?;
        Ok(Self::LocalizedLqr { hops, q, r })
    }

    /// The name written in a design file's provenance.
    pub fn name(&self) -> String {
        match self {
            Self::Decoupling => "decoupling".into(),
            Self::Lqr { .. } => "lqr".into(),
            Self::LocalizedLqr { hops, .. } => format!("localized-lqr:{hops}"),
        }
    }
}

/// A complete scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The system.
    pub sys: BlockSystem,
    /// The physical network.
    pub phys: PhysicalNetwork,
    /// The communication network.
    pub comm: CommNetwork,
    /// The cover.
    pub cover: Cover,
    /// The controller gains `K_ij` (`u = K x` convention).
    pub k: Vec<Block>,
    /// Plant initial state (node-major).
    pub x0: Vec<f64>,
    /// Every estimate of node `i` starts at `xhat0[i n ..]`.
    pub xhat0: Vec<f64>,
    /// Saturation level `M`.
    pub saturation: f64,
    /// Horizon.
    pub t_end: f64,
}

/// Errors of a scenario.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// Design failure.
    #[error(transparent)]
    Design(#[from] DesignError),
    /// Assembly failure.
    #[error(transparent)]
    Assembly(#[from] AssemblyError),
    /// Integration failure.
    #[error(transparent)]
    Integration(#[from] IntegrationError),
    /// Cover failure.
    #[error(transparent)]
    Cover(#[from] cover_solver::CoverError),
    /// Graph failure.
    #[error(transparent)]
    Graph(#[from] cover_graph::GraphError),
    /// A controller that cannot be designed for this system.
    #[error("{0}")]
    Controller(String),
}

/// `x(0) ~ U[0, 1]` per entry, seeded (ChaCha8).
pub fn random_x0(dim: usize, seed: u64) -> Vec<f64> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    (0..dim).map(|_| r.random_range(0.0..1.0)).collect()
}

/// The paper's example on given networks: the microgrid system (parameters
/// from `seed`), the decoupling controller, `x(0) ~ U[0, 1]` (from
/// `seed + 1`), every estimate at 2, `M = 5`, 10 s.
///
/// # Errors
/// [`ScenarioError`] from the cover or the design.
pub fn example_on(
    phys: PhysicalNetwork,
    comm: CommNetwork,
    cover: CoverKind,
    seed: u64,
) -> Result<Scenario, ScenarioError> {
    let nodes = phys.nodes();
    let par = MicrogridParameters::random(nodes, seed);
    let sys = microgrid_system(&phys, &par)?;
    let k = decoupling_gains(&sys, &par, None)?;
    let cover = match cover {
        CoverKind::Paper => {
            PaperGreedy::default()
                .solve(&CoverProblem::new(&phys, &comm)?)?
                .cover
        }
        CoverKind::Full => Cover::full(nodes),
        CoverKind::PairMerge => {
            PairMerge::default()
                .solve(&CoverProblem::new(&phys, &comm)?)?
                .cover
        }
    };
    Ok(Scenario {
        x0: random_x0(2 * nodes, seed.wrapping_add(1)),
        xhat0: vec![2.0; 2 * nodes],
        sys,
        phys,
        comm,
        cover,
        k,
        saturation: 5.0,
        t_end: 10.0,
    })
}

/// The paper's example on a generated microgrid-like network of `nodes`
/// nodes (mean degree 3) with a communication network at `similarity`.
///
/// # Errors
/// As [`example_on`].
pub fn example(
    nodes: usize,
    similarity: f64,
    cover: CoverKind,
    seed: u64,
) -> Result<Scenario, ScenarioError> {
    let pe = random_grid(nodes, 3.0, seed);
    let ce = rewire_communication(nodes, &pe, similarity, seed.wrapping_add(7));
    let phys = PhysicalNetwork::from_edges(nodes, &pe, false)?;
    let comm = CommNetwork::from_edges(nodes, &ce)?;
    example_on(phys, comm, cover, seed)
}

/// One run of a scenario at one `theta`: the distributed loop and the
/// centralized reference.
#[derive(Debug, Clone)]
pub struct Run {
    /// `theta`.
    pub theta: f64,
    /// `gamma`.
    pub gamma: f64,
    /// The distributed loop.
    pub distributed: SimulationResult,
    /// The centralized reference `u = K x`.
    pub centralized: SimulationResult,
    /// State dimension of the closed loop.
    pub dim: usize,
}

impl Run {
    /// `I_xr - I_xc`.
    pub fn gap(&self) -> f64 {
        self.distributed.i_x - self.centralized.i_x
    }
}

impl Scenario {
    /// Replaces the gains by `controller`'s (MODEL.md §5); for the
    /// truncated LQR, returns what the truncation costs.
    ///
    /// # Errors
    /// [`ScenarioError::Controller`] for a dense LQR beyond
    /// [`DENSE_LQR_STATES`] or a failed design, named with the controller.
    pub fn use_controller(
        &mut self,
        controller: Controller,
    ) -> Result<Option<observer_design::TruncationReport>, ScenarioError> {
        let sys = &self.sys;
        let fail = |e: DesignError| {
            ScenarioError::Controller(format!("--controller {}: {e}", controller.name()))
        };
        match controller {
            Controller::Decoupling => Ok(None),
            Controller::Lqr { q, r } => {
                let states = sys.n() * sys.nodes();
                if states > DENSE_LQR_STATES {
                    return Err(ScenarioError::Controller(format!(
                        "--controller lqr is a dense design, for up to {DENSE_LQR_STATES} states; \
                         this system has {states}: use --controller localized-lqr:K"
                    )));
                }
                let (k, rep) = observer_design::truncated_lqr(sys, q, r).map_err(fail)?;
                self.k = k;
                Ok(Some(rep))
            }
            Controller::LocalizedLqr { hops, q, r } => {
                self.k = observer_design::localized_lqr(sys, hops, q, r).map_err(fail)?;
                Ok(None)
            }
        }
    }

    /// The per-node design at `theta` (gamma = 100 theta^2 unless given).
    ///
    /// # Errors
    /// [`DesignError`].
    pub fn design(
        &self,
        theta: f64,
        gamma: Option<f64>,
    ) -> Result<(Vec<NodeDesign>, f64), DesignError> {
        let s = HighGainSettings {
            theta,
            gamma,
            ..Default::default()
        };
        let d = design_nodes(&self.sys, &s)?;
        Ok((d, s.coupling(self.sys.n())))
    }

    /// The complete design at `theta` (MODEL.md §8), with the design
    /// parameters and Theorem 1's condition ([`theorem1_keys`]) as extra
    /// keys.
    ///
    /// # Errors
    /// Design errors.
    pub fn design_file(
        &self,
        theta: f64,
        gamma: Option<f64>,
    ) -> Result<(Design, ExtraKeys), ScenarioError> {
        let design = self.complete_design(theta, gamma)?;
        let mut extra = vec![
            ("theta", serde_json::json!(theta)),
            (
                "gamma",
                serde_json::json!(self.settings(theta, gamma).gamma()),
            ),
        ];
        extra.extend(theorem1_keys(&self.theorem1(theta, gamma)?));
        Ok((design, extra))
    }

    /// Theorem 1's condition at `theta` (MODEL.md §4).
    ///
    /// # Errors
    /// Design errors.
    pub fn theorem1(&self, theta: f64, gamma: Option<f64>) -> Result<Theorem1Bound, DesignError> {
        let settings = self.settings(theta, gamma);
        theorem1_bound(&self.sys, &self.k, &self.comm, self.cover.sets(), &settings)
    }

    fn settings(&self, theta: f64, gamma: Option<f64>) -> HighGainSettings {
        HighGainSettings {
            theta,
            gamma,
            ..Default::default()
        }
    }

    /// The design file's content at `theta`, without the extra keys.
    fn complete_design(&self, theta: f64, gamma: Option<f64>) -> Result<Design, ScenarioError> {
        let (d, g) = self.design(theta, gamma)?;
        let gains: Vec<LeaderGains> = d
            .into_iter()
            .map(|d| LeaderGains {
                l: d.l,
                pt_inv: d.pt_inv,
            })
            .collect();
        Ok(Design {
            sys: self.sys.clone(),
            k: self.k.clone(),
            comm: self.comm.clone(),
            cover: self.cover.clone(),
            gains,
            coupling: g,
            saturation: self.saturation,
            x0: self.x0.clone(),
            xhat0: self.xhat0.clone(),
            t_end: self.t_end,
            adaptive: None,
            layout: None,
        })
    }

    /// The assembled closed loop at `theta` (gamma = 100 theta^2).
    ///
    /// # Errors
    /// Design or assembly errors.
    pub fn assemble(&self, theta: f64) -> Result<ClosedLoop, ScenarioError> {
        let d = self.complete_design(theta, None)?;
        let opt = LoopOptions {
            saturation: d.saturation,
            coupling: d.coupling,
            leader_uses_applied_input: false,
        };
        Ok(ClosedLoop::new(
            &d.sys, &d.comm, &d.cover, &d.k, &d.gains, &opt,
        )?)
    }

    /// Runs the distributed loop and the centralized reference at `theta`.
    ///
    /// # Errors
    /// Design, assembly or integration errors.
    pub fn run(
        &self,
        theta: f64,
        integrator: &dyn Integrator,
        samples: usize,
    ) -> Result<Run, ScenarioError> {
        let design = self.complete_design(theta, None)?;
        let mut r = run_design(&design, integrator, samples)?;
        r.theta = theta;
        r.gamma = 100.0 * theta * theta;
        Ok(r)
    }
}

/// What truncating the LQR cost ([`Scenario::use_controller`]), as the
/// design file's extra key `lqr_truncation`.
pub fn truncation_key(
    rep: &observer_design::TruncationReport,
) -> (&'static str, serde_json::Value) {
    (
        "lqr_truncation",
        serde_json::json!({
            "full_cost": rep.full_cost,
            "truncated_cost": rep.truncated_cost,
            "cost_increase_pct": rep.cost_increase_pct,
            "full_abscissa": rep.full_abscissa,
            "truncated_abscissa": rep.truncated_abscissa,
            "dropped_ratio": rep.dropped_ratio,
        }),
    )
}

/// Theorem 1's condition as extra keys of a design file (MODEL.md §4, §8):
/// `lambda_op`, `theta_min`, `gamma_min`, `gamma_margin` (`null` where
/// there is none) and `theorem1`, the constants.
pub fn theorem1_keys(b: &Theorem1Bound) -> ExtraKeys {
    let finite = |v: Option<f64>| v.filter(|x| x.is_finite());
    let c = &b.constants;
    vec![
        ("lambda_op", serde_json::json!(c.lam_o)),
        ("theta_min", serde_json::json!(finite(b.theta_min))),
        ("gamma_min", serde_json::json!(finite(b.gamma_min))),
        ("gamma_margin", serde_json::json!(finite(b.gamma_margin))),
        (
            "theorem1",
            serde_json::json!({
                "lam_o": c.lam_o,
                "lam_a": c.lam_a,
                "lam_bar": c.lam_bar,
                "norm_a": c.norm_a,
                "norm_b": c.norm_b,
                "rho": c.rho,
                "lam_p1": finite(Some(b.lam_p1)),
                "d": finite(Some(b.d)),
                "theta_search_max": THETA_SEARCH_MAX,
            }),
        ),
    ]
}

/// Simulates a design: the distributed loop and the centralized reference
/// `u = K x` from the same `x(0)`. (`theta`, `gamma` of the result are NaN:
/// a design file fixes `g`, not them.)
///
/// # Errors
/// Assembly or integration errors.
pub fn run_design(
    design: &Design,
    integrator: &dyn Integrator,
    samples: usize,
) -> Result<Run, ScenarioError> {
    let (distributed, dim) = run_distributed(design, integrator, samples)?;
    let centralized = run_centralized(design, integrator, samples, distributed.t_stop)?;
    Ok(Run {
        theta: f64::NAN,
        gamma: f64::NAN,
        distributed,
        centralized,
        dim,
    })
}

/// The first half of [`run_design`]: the cover-based loop (MODEL.md §4–6)
/// at `samples` times, and its state count.
///
/// # Errors
/// Assembly or integration errors.
pub fn run_distributed(
    design: &Design,
    integrator: &dyn Integrator,
    samples: usize,
) -> Result<(SimulationResult, usize), ScenarioError> {
    let d = design;
    let opt = LoopOptions {
        saturation: d.saturation,
        coupling: d.coupling,
        leader_uses_applied_input: false,
    };
    let s = run_settings(d.t_end, samples);
    Ok(if let Some(a) = d.adaptive {
        let al = AdaptiveLoop::new(&d.sys, &d.comm, &d.cover, &d.k, &d.gains, &opt, a)?;
        let z0 = al.initial_state(&d.x0, &d.xhat0);
        (simulate_adaptive(&al, &z0, &s, integrator)?, al.cl.dim())
    } else {
        let cl = ClosedLoop::new(&d.sys, &d.comm, &d.cover, &d.k, &d.gains, &opt)?;
        let z0 = cl.initial_state(&d.x0, &d.xhat0);
        (simulate_loop(&cl, &z0, &s, integrator)?, cl.dim())
    })
}

/// The second half of [`run_design`]: the centralized reference `u = K x`
/// from the same `x(0)` over `[0, t_stop]`, the interval the distributed
/// run reached, on the grid of `samples` times over the design's horizon.
///
/// # Errors
/// Integration errors.
pub fn run_centralized(
    design: &Design,
    integrator: &dyn Integrator,
    samples: usize,
    t_stop: f64,
) -> Result<SimulationResult, ScenarioError> {
    let sc = SimulationSettings {
        t_end: t_stop.max(f64::MIN_POSITIVE),
        ..run_settings(design.t_end, samples)
    };
    Ok(simulate_linear(
        centralized_matrix(&design.sys, &design.k),
        design.sys.n(),
        &design.x0,
        &sc,
        integrator,
    )?)
}

/// A design run's settings: `samples` times over `t_end`, blow-up at 1e6.
fn run_settings(t_end: f64, samples: usize) -> SimulationSettings {
    SimulationSettings {
        t_end,
        samples,
        blowup: 1e6,
    }
}
