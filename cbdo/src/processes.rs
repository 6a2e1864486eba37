//! `cbdo agent` and `cbdo plant`: one process of a run over Zenoh, and
//! `cbdo run --transport zenoh`, which starts them on loopback itself.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use agent_runtime::zenoh_transport::{agent_process, hosted, plant_process, ZenohSettings};
use agent_runtime::RunOutput;
use clap::Args;
use closed_loop::design_file::Design;

use super::output::Staging;
use super::run::{centralized, read_design, write_outputs, SampledArgs};
use super::CliError;

/// Run one agent process of a run over Zenoh (for runs across machines).
///
/// Process Q of P (1..=P) hosts the agents N / P .. Q N / P of the
/// design. Every process of the run (this one, the other agent processes
/// and `cbdo plant`) must get the same design file, the same sampling and
/// fault options and the same --run-id; each listens on its own endpoint
/// and connects to the others'. The plant drives the run in lock-step and
/// writes the results; this process exits when the plant stops it, or
/// with an error when a peer sends nothing for --timeout seconds.
///
/// Example (three machines A, B, C; the plant on A):
///
///   A: cbdo plant d.json --period 1e-3 --processes 2 --listen tcp/A:7447 --connect tcp/B:7448 --connect tcp/C:7449 --run-id r1
///
///   B: cbdo agent d.json --period 1e-3 --index 1 --processes 2 --listen tcp/B:7448 --connect tcp/A:7447 --connect tcp/C:7449 --run-id r1
///
///   C: cbdo agent d.json --period 1e-3 --index 2 --processes 2 --listen tcp/C:7449 --connect tcp/A:7447 --connect tcp/B:7448 --run-id r1
#[derive(Debug, Args)]
pub struct AgentArgs {
    /// The design file.
    design: PathBuf,
    #[command(flatten)]
    s: SampledArgs,
    /// This process's number, 1..=--processes.
    #[arg(long)]
    index: usize,
    #[command(flatten)]
    net: NetArgs,
}

/// Run the plant process of a run over Zenoh and write its results (as
/// `cbdo run` does); see `cbdo agent --help` for the other processes.
#[derive(Debug, Args)]
pub struct PlantArgs {
    /// The design file.
    design: PathBuf,
    #[command(flatten)]
    s: SampledArgs,
    #[command(flatten)]
    net: NetArgs,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
}

/// Where a process of a run is and whom it talks to.
#[derive(Debug, Args)]
pub struct NetArgs {
    /// Agent processes of the run.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=64))]
    processes: u16,
    /// This process's Zenoh endpoint, e.g. tcp/127.0.0.1:7447.
    #[arg(long, value_name = "ENDPOINT")]
    listen: String,
    /// Another process's endpoint (repeat for each).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// The run's name, the same in all its processes.
    #[arg(long, default_value = "cbdo")]
    run_id: String,
    /// Seconds to wait for a process (to appear, or for a sample's frame).
    #[arg(long, default_value_t = 10.0)]
    timeout: f64,
}

impl NetArgs {
    fn settings(&self) -> Result<ZenohSettings, CliError> {
        if !(self.timeout.is_finite() && self.timeout > 0.0 && self.timeout < 1e6) {
            return Err(CliError::input(format!(
                "--timeout {}: must be a positive number of seconds below 1e6",
                self.timeout
            )));
        }
        if self.run_id.is_empty()
            || !self
                .run_id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(CliError::input(
                "--run-id: letters, digits, '-' and '_' only",
            ));
        }
        Ok(ZenohSettings {
            run_id: self.run_id.clone(),
            listen: vec![self.listen.clone()],
            connect: self.connect.clone(),
            timeout: Duration::from_secs_f64(self.timeout),
        })
    }
}

pub fn agent(a: AgentArgs) -> Result<ExitCode, CliError> {
    let design = read_design(&a.design)?;
    let z = a.net.settings()?;
    agent_process(
        &design,
        &a.s.settings(),
        &z,
        a.index,
        a.net.processes as usize,
    )
    .map_err(runtime_error)?;
    Ok(ExitCode::SUCCESS)
}

pub fn plant(a: PlantArgs) -> Result<ExitCode, CliError> {
    let design = read_design(&a.design)?;
    let z = a.net.settings()?;
    let procs = a.net.processes as usize;
    let files = Staging::in_dir(&a.out)?;
    let out =
        plant_process(&design, &a.s.settings(), &z, procs, &mut |_| {}).map_err(runtime_error)?;
    let reference = centralized(&design, &out)?;
    write_outputs(
        files,
        &a.out,
        "zenoh",
        procs + 1,
        &a.s,
        &design,
        &out,
        reference,
    )
}

fn runtime_error(e: agent_runtime::RuntimeError) -> CliError {
    match e {
        agent_runtime::RuntimeError::Input(_) => CliError::input(e),
        _ => CliError::runtime(e),
    }
}

/// The agent processes of a run, killed (and reaped) when dropped, so that
/// none is left behind whatever happens to the run.
struct Children(Vec<(usize, Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `count` free TCP ports on loopback (bound, then released).
fn free_ports(count: usize) -> Result<Vec<u16>, CliError> {
    let listeners: Vec<std::net::TcpListener> = (0..count)
        .map(|_| std::net::TcpListener::bind("127.0.0.1:0"))
        .collect::<Result<_, _>>()
        .map_err(|e| CliError::runtime(format!("no free port on loopback: {e}")))?;
    listeners
        .iter()
        .map(|l| l.local_addr().map(|a| a.port()))
        .collect::<Result<_, _>>()
        .map_err(|e| CliError::runtime(format!("no free port on loopback: {e}")))
}

/// `cbdo run --transport zenoh`: `procs` agent processes and this one as
/// the plant, over Zenoh on loopback.
pub(crate) fn run_zenoh(
    design_path: &Path,
    design: &Design,
    s: &SampledArgs,
    procs: usize,
    timeout: f64,
    progress: &mut dyn FnMut(f64),
) -> Result<RunOutput, CliError> {
    let nodes = design.sys.nodes();
    if procs > nodes {
        return Err(CliError::input(format!(
            "--processes {procs}: more agent processes than the design's {nodes} agents"
        )));
    }
    let ports = free_ports(procs + 1)?;
    let ep = |q: usize| format!("tcp/127.0.0.1:{}", ports[q]);
    let run_id = format!(
        "run-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos())
    );
    let exe = std::env::current_exe().map_err(|e| {
        CliError::runtime(format!("cannot find the cbdo program to start agents: {e}"))
    })?;
    let mut children = Children(Vec::new());
    for q in 1..=procs {
        let mut cmd = Command::new(&exe);
        cmd.arg("agent")
            .arg(design_path)
            .args(s.to_args())
            .arg(format!("--index={q}"))
            .arg(format!("--processes={procs}"))
            .arg(format!("--listen={}", ep(q)))
            .arg(format!("--run-id={run_id}"))
            .arg(format!("--timeout={timeout}"))
            .stdin(Stdio::null())
            .stdout(Stdio::null());
        for r in (0..=procs).filter(|&r| r != q) {
            cmd.arg(format!("--connect={}", ep(r)));
        }
        let child = cmd
            .spawn()
            .map_err(|e| CliError::runtime(format!("cannot start agent process {q}: {e}")))?;
        children.0.push((q, child));
    }
    let z = ZenohSettings {
        run_id,
        listen: vec![ep(0)],
        connect: (1..=procs).map(ep).collect(),
        timeout: Duration::from_secs_f64(timeout),
    };
    let out = plant_process(design, &s.settings(), &z, procs, progress);
    let out = match out {
        Ok(o) => o,
        Err(e) => {
            let dead = dead_children(&mut children, nodes, procs);
            return Err(CliError::runtime(format!("{e}{dead}")));
        }
    };
    // the agents exit once they have sent their counts
    let deadline = Instant::now() + Duration::from_secs_f64(timeout);
    for (q, c) in &mut children.0 {
        loop {
            match c.try_wait() {
                Ok(Some(st)) if st.success() => break,
                Ok(Some(st)) => {
                    return Err(CliError::runtime(format!(
                        "agent process {q} (agents {:?}) failed: {st}",
                        hosted(nodes, *q, procs)
                    )))
                }
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(5))
                }
                _ => {
                    return Err(CliError::runtime(format!(
                        "agent process {q} did not exit after the run"
                    )))
                }
            }
        }
    }
    Ok(out)
}

/// Which agent processes have exited, for the message of a failed run.
fn dead_children(children: &mut Children, nodes: usize, procs: usize) -> String {
    std::thread::sleep(Duration::from_millis(50));
    let mut s = String::new();
    for (q, c) in &mut children.0 {
        if let Ok(Some(st)) = c.try_wait() {
            s.push_str(&format!(
                "; agent process {q} (agents {:?}) exited: {st}",
                hosted(nodes, *q, procs)
            ));
        }
    }
    s
}
