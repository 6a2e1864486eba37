//! `cbdo design`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use closed_loop::adaptive::AdaptiveCoupling;
use closed_loop::scenario::{example_on, Controller, CoverKind, Scenario, ScenarioError};

use super::output::Staging;
use super::CliError;

/// Build the paper's example system on given networks and write a design
/// file.
///
/// The system is the frequency loop of droop-controlled microgrids
/// (MODEL.md §7: n = 2, parameters drawn from --seed), with the decoupling
/// controller, the per-node high-gain observers at --theta (gamma = 100
/// theta^2 unless --gamma), the cover (the paper's, --cover pair-merge for a smaller one, or --cover full for the
/// traditional observer), x(0) ~ U[0, 1], every estimate starting at 2,
/// M = 5 and a 10 s horizon. The file (JSON, format cbdo-design/1, MODEL.md
/// §8) holds every number a simulation needs; `cbdo simulate` runs it.
///
/// It also reports Theorem 1's condition (MODEL.md §4): theta_min, the least
/// theta for which some gamma satisfies it, and at --theta gamma_min and the
/// margin gamma / gamma_min (keys theta_min, gamma_min, gamma_margin and
/// theorem1 in the file). The condition is sufficient, not necessary: the
/// example converges at theta = 2, while its theta_min is about 1e6.
///
/// Example:
///
///   cbdo design --physical data/grids/case57.csv --comm data/grids/case57.comm.csv --theta 15 --out design.json
#[derive(Debug, Args)]
pub struct DesignArgs {
    /// Physical network edge list.
    #[arg(long, value_name = "FILE")]
    physical: PathBuf,
    /// Communication network edge list.
    #[arg(long, value_name = "FILE")]
    comm: PathBuf,
    /// Node count (default: largest id + 1).
    #[arg(long, value_name = "N")]
    nodes: Option<usize>,
    /// Observer gain theta, in [1, 1e8].
    #[arg(long, default_value_t = 15.0, value_parser = super::ranges::theta, allow_negative_numbers = true)]
    theta: f64,
    /// Consensus weight gamma, in (0, 1e30] (default 100 theta^2).
    #[arg(long, value_parser = super::ranges::gamma, allow_negative_numbers = true)]
    gamma: Option<f64>,
    /// Adaptive coupling (MODEL.md §4a), KAPPA or KAPPA:G0: every member of
    /// every cover set adapts a consensus gain of its own from its
    /// disagreement over the set (g' = KAPPA * sum ||xi||^2, from G0,
    /// default 0), in place of the network-wide g = gamma theta^(n-1).
    /// Written as the key "adaptive" of the file; the fixed g stays beside
    /// it for comparison. KAPPA in (0, 1e30], G0 in [0, 1e30]. The agent
    /// runtime (cbdo run) does not run such designs.
    #[arg(long, value_name = "KAPPA[:G0]", value_parser = AdaptiveCoupling::parse, allow_negative_numbers = true)]
    adaptive: Option<AdaptiveCoupling>,
    /// Seed of the system parameters (tau, k_P) and of x(0).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Cover: the paper's algorithm (paper), one set of all nodes (full: the
    /// traditional observer), or the pair-merge strategy (pair-merge: about
    /// 20 % fewer observer states than the paper's).
    #[arg(long, default_value = "paper", value_parser = ["paper", "full", "pair-merge"])]
    cover: String,
    /// Controller (MODEL.md §5): decoupling (the example's, §7), lqr (the
    /// centralized LQR with Q = q I, R = r I, truncated to each node's
    /// physical neighbours; its cost increase is reported; dense, up to
    /// 4,000 states) or localized-lqr:K (an LQR per node on its K-hop
    /// neighbourhood, truncated the same way; any size).
    #[arg(long, default_value = "decoupling", value_parser = parse_controller)]
    controller: String,
    /// The state weight q of the LQR controllers (Q = q I), in (0, 1e9].
    #[arg(long, default_value_t = 1.0, value_parser = super::ranges::bounded_positive, allow_negative_numbers = true)]
    lqr_q: f64,
    /// The input weight r of the LQR controllers (R = r I), in (0, 1e9].
    #[arg(long, default_value_t = 1.0, value_parser = super::ranges::bounded_positive, allow_negative_numbers = true)]
    lqr_r: f64,
    /// Saturation level M, in (0, 1e9].
    #[arg(long, default_value_t = 5.0, value_parser = super::ranges::bounded_positive, allow_negative_numbers = true)]
    saturation: f64,
    /// Horizon in seconds, in (0, 1e9].
    #[arg(long, default_value_t = 10.0, value_parser = super::ranges::bounded_positive, allow_negative_numbers = true)]
    t_end: f64,
    /// Output design file.
    #[arg(long, value_name = "DESIGN.json")]
    out: PathBuf,
}

fn parse_controller(s: &str) -> Result<String, String> {
    Controller::parse(s, 1.0, 1.0).map(|_| s.to_string())
}

/// Replaces the scenario's gains by the controller's; says what the
/// truncation costs. Returns the controller's name for the provenance and
/// the truncation's report.
fn set_controller(
    sc: &mut Scenario,
    a: &DesignArgs,
) -> Result<(String, Option<observer_design::TruncationReport>), CliError> {
    let c = Controller::parse(&a.controller, a.lqr_q, a.lqr_r).map_err(CliError::input)?;
    let report = sc.use_controller(c).map_err(|e| match e {
        ScenarioError::Controller(m) => CliError::input(m),
        e => super::scenario_error(e),
    })?;
    if let Some(rep) = &report {
        say!(
            "LQR (Q = {} I, R = {} I) truncated to the physical neighbours: cost {:.4e} -> {:.4e} \
             ({:+.3} %), abscissa {:.4} -> {:.4}, largest dropped entry {:.2e} of the largest kept",
            a.lqr_q,
            a.lqr_r,
            rep.full_cost,
            rep.truncated_cost,
            rep.cost_increase_pct,
            rep.full_abscissa,
            rep.truncated_abscissa,
            rep.dropped_ratio
        );
    }
    Ok((c.name(), report))
}

pub fn run(a: DesignArgs) -> Result<ExitCode, CliError> {
    let (phys, comm) = super::read_networks(&a.physical, &a.comm, a.nodes, false)?;
    let n = phys.nodes();
    if a.theta.is_nan() || a.theta < 1.0 {
        return Err(CliError::input(format!(
            "--theta must be at least 1, got {}",
            a.theta
        )));
    }
    if !(a.saturation > 0.0 && a.t_end > 0.0) {
        return Err(CliError::input("--saturation and --t-end must be positive"));
    }
    let kind = match a.cover.as_str() {
        "full" => CoverKind::Full,
        "pair-merge" => CoverKind::PairMerge,
        _ => CoverKind::Paper,
    };
    let mut sc = example_on(phys, comm, kind, a.seed).map_err(super::scenario_error)?;
    sc.saturation = a.saturation;
    sc.t_end = a.t_end;
    let (controller, truncation) = set_controller(&mut sc, &a)?;
    let (mut design, mut extra) = sc
        .design_file(a.theta, a.gamma)
        .map_err(super::scenario_error)?;
    design.adaptive = a.adaptive;
    // the report's drawing, laid out once here for every run of the design
    design.layout = design.drawing_layout();
    extra.push((
        "provenance",
        serde_json::json!({
            "tool": format!("cbdo {}", env!("CARGO_PKG_VERSION")),
            "system": "microgrid frequency loop (MODEL.md section 7)",
            "physical": a.physical.display().to_string(),
            "comm": a.comm.display().to_string(),
            "seed": a.seed,
            "cover": a.cover,
            "controller": controller,
        }),
    ));
    extra.extend(
        truncation
            .as_ref()
            .map(closed_loop::scenario::truncation_key),
    );
    super::warn_coupling(design.coupling);
    let json = design.to_json(&extra);
    let text = serde_json::to_string(&json).map_err(CliError::numerical)?;
    let mut files = Staging::files();
    files.write(a.out.clone(), text)?;
    files.commit()?;
    let states = closed_loop::assembly::state_count(&design.sys, &design.cover);
    say!(
        "wrote {}: {} nodes, {} cover sets, {} closed-loop states, theta = {}, gamma = {:.4e}, g = {:.4e}",
        a.out.display(),
        n,
        design.cover.sets().len(),
        states,
        a.theta,
        a.gamma.unwrap_or(100.0 * a.theta * a.theta),
        design.coupling
    );
    say!("{}", theorem1_line(&extra));
    if let Some(ad) = a.adaptive {
        say!(
            "adaptive coupling: kappa = {}, g0 = {} ({} gains, one per member of each cover set)",
            ad.kappa,
            ad.g0,
            design.cover.sets().iter().map(Vec::len).sum::<usize>()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Theorem 1's condition (MODEL.md §4) in one sentence, from the design
/// file's extra keys.
pub fn theorem1_line(extra: &closed_loop::scenario::ExtraKeys) -> String {
    let key = |k: &str| {
        extra
            .iter()
            .find(|(name, _)| *name == k)
            .and_then(|(_, v)| v.as_f64())
    };
    let at = match (key("gamma_min"), key("gamma_margin")) {
        (Some(g), Some(m)) => {
            format!("holds for gamma > {g:.4e} here (margin gamma / gamma_min = {m:.3})")
        }
        _ => "cannot hold at this theta for any gamma".to_string(),
    };
    let min = match key("theta_min") {
        Some(t) => format!("theta_min = {t:.4e}"),
        None => format!(
            "no theta up to {:e} satisfies it",
            observer_design::THETA_SEARCH_MAX
        ),
    };
    format!("Theorem 1's condition (sufficient, not necessary): {min}; it {at}")
}
