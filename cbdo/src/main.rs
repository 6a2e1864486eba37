//! `cbdo`: the command-line program of the cover-based distributed observer.

/// `println!` that ignores a closed stdout (`cbdo ... | head`) instead of
/// panicking on the broken pipe.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

mod cover;
mod demo;
mod design;
mod draw;
mod generate;
mod output;
mod processes;
mod ranges;
mod report;
mod run;
mod simulate;

use std::path::Path;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};

/// The cover-based distributed observer for large-scale linear systems.
///
/// Every agent of a large network of coupled subsystems estimates only the
/// nodes of its cover sets instead of the whole state.
///
/// Start with `cbdo demo` (the paper's microgrid example end to end, results
/// and plots in out/). `cbdo cover` computes the cover of a (physical,
/// communication) network pair and says how good it is, `cbdo draw` draws
/// it (the networks, the cover sets, one agent's view); `cbdo design` and
/// `cbdo simulate` build and run a closed loop on your networks.
///
/// Edge lists: one edge per line, two 0-based node ids separated by a comma
/// and/or spaces; `#` starts a comment. Example files ship in
/// `data/grids/` (real power grids, with the reference covers).
///
/// Exit codes: 0 success; 2 bad input or options, or an output that
/// cannot be written (the file, key or option is named); 3 a simulation
/// that diverged (its outputs up to then are written); 4 a numerical
/// failure of a solver or integrator (named); 5 a distributed run that
/// failed (an agent or plant process that died, a message layer that
/// failed). Outputs are all or nothing: on failure, what was there before
/// is left as it was.
///
/// Memory: on Linux with glibc, the commands that simulate (demo, design,
/// simulate, run, agent, plant) start themselves again once with
/// GLIBC_TUNABLES=glibc.malloc.hugetlb=1, which puts their heap on
/// transparent huge pages (7-20 % faster on loops of 1,000 nodes and
/// more); set GLIBC_TUNABLES yourself (even to nothing) to turn that off.
/// cover, draw and generate do not: their work is over in milliseconds,
/// and the restart would be a tenth of it.
#[derive(Debug, Parser)]
#[command(name = "cbdo", version, about, long_about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    Demo(demo::DemoArgs),
    Cover(cover::CoverArgs),
    Design(design::DesignArgs),
    Draw(draw::DrawArgs),
    Simulate(simulate::SimulateArgs),
    Run(run::RunArgs),
    Agent(processes::AgentArgs),
    Plant(processes::PlantArgs),
    Generate(generate::GenerateArgs),
}

/// An error of the program, with its exit code.
#[derive(Debug)]
pub struct CliError {
    message: String,
    code: u8,
}

impl CliError {
    /// Bad input (files, arguments): exit code 2.
    pub fn input(e: impl std::fmt::Display) -> Self {
        CliError {
            message: e.to_string(),
            code: 2,
        }
    }

    /// A solver or integrator that failed (named in the message): exit
    /// code 4.
    pub fn numerical(e: impl std::fmt::Display) -> Self {
        CliError {
            message: e.to_string(),
            code: 4,
        }
    }

    /// A distributed run that failed (a process that died or could not
    /// start, a message layer that failed): exit code 5.
    pub fn runtime(e: impl std::fmt::Display) -> Self {
        CliError {
            message: e.to_string(),
            code: 5,
        }
    }

    /// The process exit code.
    pub fn exit_code(&self) -> u8 {
        self.code
    }
}

/// A design or scenario failure: exit code 2 where the user's numbers
/// cause it (a parameter out of range, a node that cannot be observed or
/// made Hurwitz at that theta, a bad shape or a non-finite entry, a cover
/// that cannot be made), 4 where a solver failed.
fn scenario_error(e: closed_loop::scenario::ScenarioError) -> CliError {
    use closed_loop::scenario::ScenarioError as S;
    use observer_design::DesignError as D;
    match &e {
        S::Design(
            D::InvalidParameter(_)
            | D::NotHurwitz { .. }
            | D::Unobservable { .. }
            | D::Shape { .. }
            | D::NonFinite { .. },
        )
        | S::Cover(_)
        | S::Graph(_) => CliError::input(e),
        _ => CliError::numerical(e),
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<ExitCode, CliError> {
    match cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Cover(a) => cover::run(a),
        Command::Generate(a) => generate::run(a),
        Command::Design(a) => design::run(a),
        Command::Draw(a) => draw::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Run(a) => run::run(a),
        Command::Agent(a) => processes::agent(a),
        Command::Plant(a) => processes::plant(a),
    }
}

/// A progress bar in simulated milliseconds up to `t_end` (drawn only on
/// a terminal), labelled `prefix`.
fn time_bar(t_end: f64, prefix: String) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new((t_end * 1e3).ceil() as u64);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {msg} {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(prefix);
    pb
}

/// Moves `pb` (a [`time_bar`]) to the simulated time `t`.
fn report_time(pb: &indicatif::ProgressBar, t: f64) {
    let p = (t * 1e3) as u64;
    if p > pb.position() {
        pb.set_position(p);
        pb.set_message(format!("t = {t:.3} s"));
    }
}

/// Above this coupling gain `g`, rounding errors of the estimates
/// (relative 2.2e-16), multiplied by `g` in the consensus terms, reach a
/// tenth of the states' rate of change: the error control then sees noise
/// and the steps shrink without end (measured: theta = 1e4 on a 3-node
/// loop, g = 1e14, took 759 steps; theta = 1e5, g = 1e17, 9,302 steps with
/// 4,331 rejected; theta = 1e6 over two million).
const ILL_CONDITIONED_COUPLING: f64 = 0.1 / f64::EPSILON;

/// Warns (on stderr) when the coupling gain is beyond what double
/// precision can simulate efficiently.
fn warn_coupling(g: f64) {
    if g > ILL_CONDITIONED_COUPLING {
        eprintln!(
            "warning: coupling gain g = {g:.2e}: rounding errors of the estimates are amplified \
             by g (g * 2.2e-16 = {:.1e}), so the integrator will need very small steps; \
             g stays below {ILL_CONDITIONED_COUPLING:.1e} up to theta = 1e4 (g = 100 theta^3 in \
             the example)",
            g * f64::EPSILON
        );
    }
}

/// The memory a closed-loop run needs, estimated from its size: about
/// 1.5 kB per closed-loop state (the operator, its factors and the BDF's
/// history; measured 1.0-1.4 kB at 1,000 and 10,000 nodes), 8 bytes per
/// state for each of `basis` further vectors (the exponential spans'
/// Krylov basis: 41), 16 bytes per recorded plant value (the distributed
/// and the centralized run), and 16 MB for the program.
fn estimated_bytes(states: usize, basis: usize, plant_states: usize, samples: usize) -> f64 {
    (1.5e3 + 8.0 * basis as f64) * states as f64
        + 16.0 * plant_states as f64 * samples as f64
        + 16e6
}

/// The memory available now (Linux: `MemAvailable`), `None` elsewhere.
fn available_bytes() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Refuses (exit code 2) a run whose estimate exceeds `--max-memory` (MB)
/// or, without it, the memory available.
fn check_memory(estimate: f64, max_mb: Option<f64>, what: &str) -> Result<(), CliError> {
    let (limit, whose) = match max_mb {
        Some(mb) => (mb * 1e6, "--max-memory".to_string()),
        None => match available_bytes() {
            Some(b) => (b, "the memory available".to_string()),
            None => return Ok(()),
        },
    };
    if estimate > limit {
        return Err(CliError::input(format!(
            "{what} needs about {:.0} MB, more than {whose} ({:.0} MB); \
             lower --samples or the network's size, or raise --max-memory MB",
            estimate / 1e6,
            limit / 1e6
        )));
    }
    Ok(())
}

/// The (physical, communication) networks of two edge-list files, over
/// `nodes` nodes if given (else the largest id + 1). Errors name the file
/// (and line); two empty lists are an error, not an empty network.
fn read_networks(
    physical: &Path,
    comm: &Path,
    nodes: Option<usize>,
    directed: bool,
) -> Result<(PhysicalNetwork, CommNetwork), CliError> {
    // the two files are read side by side; the physical file's error first
    let (pl, cl) = rayon::join(|| EdgeList::read(physical), || EdgeList::read(comm));
    let (pl, cl) = (pl.map_err(CliError::input)?, cl.map_err(CliError::input)?);
    let (po, co) = (physical.display().to_string(), comm.display().to_string());
    let pair = cover_graph::network_pair(
        cover_graph::NamedList {
            list: &pl,
            origin: &po,
        },
        cover_graph::NamedList {
            list: &cl,
            origin: &co,
        },
        nodes,
        directed,
    )
    .map_err(CliError::input)?;
    for w in &pair.warnings {
        eprintln!("warning: {w}");
    }
    Ok((pair.physical, pair.comm))
}

impl Command {
    /// Whether the command streams the large arrays of a simulation,
    /// where huge pages pay for the restart (see `Cli`'s "Memory").
    fn simulates(&self) -> bool {
        !matches!(
            self,
            Command::Cover(_) | Command::Draw(_) | Command::Generate(_)
        )
    }
}

/// Keeps freed memory in the heap for the next allocation, instead of
/// giving each large array (from 128 kB) its own fresh mapping that is
/// returned to the system when freed: a process that is over in tens of
/// milliseconds pays mostly for first touches of fresh pages (2-3 µs
/// each on a virtual machine), and the read's buffers, once freed, can
/// hold the cover's arrays. `cbdo cover` on a 25,000-node grid touches a
/// quarter fewer pages. glibc on Linux only; elsewhere nothing.
fn reuse_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_THRESHOLD: i32 = -3;
        // SAFETY: `mallopt` only sets two of glibc's allocator parameters
        // (to values it accepts: 32 MiB is its largest mmap threshold);
        // it is called before any other thread exists
        unsafe {
            mallopt(M_MMAP_THRESHOLD, 32 << 20);
            mallopt(M_TRIM_THRESHOLD, 256 << 20);
        }
    }
}

fn main() -> std::process::ExitCode {
    let args = Cli::parse();
    if args.command.simulates() {
        closed_loop::memory::prefer_huge_pages();
    } else {
        reuse_freed_memory();
    }
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(e.exit_code())
        }
    }
}
