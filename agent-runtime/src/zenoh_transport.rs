//! The Zenoh transport (feature `zenoh`): one plant process and `K` agent
//! processes, on one machine or many, in lock-step, so that a run equals
//! the in-process run ([`crate::run`]) bit for bit (MODEL.md §9).
//!
//! Process `0` is the plant (and the collector of the results); process
//! `q = 1..=K` hosts the agents `(q-1) N / K .. q N / K`. Every process is a
//! Zenoh peer that listens on its own endpoint and connects to the others'
//! (explicit TCP endpoints; no multicast scouting), subscribes to
//! `cbdo/RUN/to/q` and publishes to the others' keys with congestion
//! control `Block` (nothing is dropped by Zenoh: loss is the fault
//! model's alone). At each sample `k`:
//!
//! 1. the plant sends `Y(k)`: the plant state `x(t_k)` (the agents read only
//!    their `y_l = C_l x_l` from it; the rest serves the observer-error
//!    record);
//! 2. each agent process restarts its cold crashes, and sends `U(k)`: its
//!    agents' controls, largest estimate and squared estimate error;
//! 3. the plant checks divergence, records, applies the controls and
//!    advances; meanwhile each agent process sends `M(k)` to every other
//!    agent process (its agents' messages stamped `k` for theirs, one
//!    batch, possibly empty: loss and delay stay per message), waits for
//!    theirs, holds the usable ones and updates its agents.
//!
//! In real-time mode (`RunSettings::realtime`) the plant sends a start
//! signal `T`, and every process paces sample `k` at `k h` after it: the
//! plant waits for controls until `0.8 h` into the sample (a late process
//! keeps its previous inputs), an agent process for the plant's output until
//! `0.5 h` (else it uses the previous one) and for its peers' messages until
//! `0.9 h`; a message is usable from the sample it arrived in, so its
//! measured latency is its delay (on top of the fault model's). Such a run
//! depends on timing, by design; [`RealtimeReport`] says what happened. On
//! several machines the start signal's own latency shifts each process's
//! clock by that much.
//!
//! At the end (`t_end`, or divergence at `k`) the plant sends `S(k)`; an
//! agent process that had already exchanged sample `k`'s messages takes
//! back their counts (the in-process run stops before them) and answers
//! `F` with its message counts and memory.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use closed_loop::design_file::Design;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::agent::{AgentGroup, Envelope};
use crate::plant::{node_output, Plant};
use crate::runtime::{
    build_group, combine_errors, plant_largest, Grid, RealtimeReport, RunOutput, RunSettings,
    RunStatus,
};
use crate::RuntimeError;

/// Where a process is and whom it talks to.
#[derive(Debug, Clone, PartialEq)]
pub struct ZenohSettings {
    /// A name shared by the processes of one run (keys `cbdo/RUN/...`).
    pub run_id: String,
    /// This process's endpoint, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// The other processes' endpoints.
    pub connect: Vec<String>,
    /// How long to wait for a peer (connection, or a sample's frame).
    pub timeout: Duration,
}

/// The agents of agent process `q` (`1..=procs`) among `nodes`.
pub fn hosted(nodes: usize, q: usize, procs: usize) -> std::ops::Range<usize> {
    (q - 1) * nodes / procs..q * nodes / procs
}

const TAG_Y: u8 = b'Y';
const TAG_U: u8 = b'U';
const TAG_M: u8 = b'M';
const TAG_S: u8 = b'S';
const TAG_F: u8 = b'F';
const TAG_T: u8 = b'T';

/// One frame: tag, sender process, sample, body.
struct Frame {
    tag: u8,
    from: usize,
    k: u64,
    body: Vec<u8>,
}

/// A process's Zenoh session, its subscription and a publisher per peer.
struct Link {
    _session: Session,
    sub: Subscriber<FifoChannelHandler<Sample>>,
    pubs: Vec<Option<Publisher<'static>>>,
    me: usize,
    stash: VecDeque<Frame>,
    timeout: Duration,
}

fn zerr(what: &str, e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Transport(format!("zenoh: {what}: {e}"))
}

impl Link {
    /// Opens the session, declares the subscription and the publishers, and
    /// waits (up to the time-out) until every peer has subscribed.
    fn open(z: &ZenohSettings, me: usize, procs: usize) -> Result<Self, RuntimeError> {
        let mut cfg = zenoh::Config::default();
        let list = |v: &[String]| serde_list(v);
        for (key, value) in [
            ("mode", "\"peer\"".to_string()),
            ("scouting/multicast/enabled", "false".to_string()),
            ("listen/endpoints", list(&z.listen)),
            ("connect/endpoints", list(&z.connect)),
        ] {
            cfg.insert_json5(key, &value)
                .map_err(|e| zerr(&format!("config {key} = {value}"), e))?;
        }
        let session = zenoh::open(cfg).wait().map_err(|e| zerr("open", e))?;
        let sub = session
            .declare_subscriber(format!("cbdo/{}/to/{me}", z.run_id))
            .with(zenoh::handlers::FifoChannel::new(1 << 16))
            .wait()
            .map_err(|e| zerr("subscribe", e))?;
        let mut pubs = Vec::with_capacity(procs + 1);
        for q in 0..=procs {
            if q == me {
                pubs.push(None);
                continue;
            }
            let p = session
                .declare_publisher(format!("cbdo/{}/to/{q}", z.run_id))
                .congestion_control(CongestionControl::Block)
                .express(true)
                .wait()
                .map_err(|e| zerr("publisher", e))?;
            pubs.push(Some(p));
        }
        let start = Instant::now();
        for (q, p) in pubs.iter().enumerate() {
            let Some(p) = p else { continue };
            loop {
                let st = p
                    .matching_status()
                    .wait()
                    .map_err(|e| zerr("matching", e))?;
                if st.matching() {
                    break;
                }
                if start.elapsed() > z.timeout {
                    return Err(RuntimeError::Transport(format!(
                        "process {q} of run '{}' did not appear within the time-out of {:.1} s \
                         (endpoints: listening on {}, connecting to {}): is it running and reachable?",
                        z.run_id,
                        z.timeout.as_secs_f64(),
                        z.listen.join(", "),
                        z.connect.join(", ")
                    )));
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        Ok(Link {
            _session: session,
            sub,
            pubs,
            me,
            stash: VecDeque::new(),
            timeout: z.timeout,
        })
    }

    fn send(&self, to: usize, tag: u8, k: u64, body: &[u8]) -> Result<(), RuntimeError> {
        let mut b = Vec::with_capacity(13 + body.len());
        b.push(tag);
        b.extend_from_slice(&(self.me as u32).to_le_bytes());
        b.extend_from_slice(&k.to_le_bytes());
        b.extend_from_slice(body);
        self.pubs[to]
            .as_ref()
            .expect("a peer")
            .put(b)
            .wait()
            .map_err(|e| zerr("put", e))
    }

    /// The next frame with `tag` from `from` (any sample if `k` is `None`),
    /// keeping the others for later.
    fn wait(&mut self, tag: u8, from: usize, k: Option<u64>) -> Result<Frame, RuntimeError> {
        let fits = |f: &Frame| f.tag == tag && f.from == from && k.is_none_or(|k| f.k == k);
        if let Some(pos) = self.stash.iter().position(fits) {
            return Ok(self.stash.remove(pos).expect("found"));
        }
        let deadline = Instant::now() + self.timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let s = self
                .sub
                .recv_timeout(left)
                .map_err(|e| zerr("receive", e))?
                .ok_or_else(|| {
                    RuntimeError::Transport(format!(
                        "process {from} sent nothing for {:.1} s (waiting for its frame '{}' of sample {}): it died or is unreachable",
                        self.timeout.as_secs_f64(),
                        tag as char,
                        k.map_or("?".into(), |k| k.to_string())
                    ))
                })?;
            let bytes = s.payload().to_bytes();
            let f = parse_frame(&bytes)?;
            if fits(&f) {
                return Ok(f);
            }
            self.stash.push_back(f);
        }
    }
}

fn serde_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|s| format!("\"{s}\"")).collect();
    format!("[{}]", items.join(","))
}

fn parse_frame(b: &[u8]) -> Result<Frame, RuntimeError> {
    if b.len() < 13 {
        return Err(RuntimeError::Transport(
            "a frame shorter than its header".into(),
        ));
    }
    Ok(Frame {
        tag: b[0],
        from: u32::from_le_bytes(b[1..5].try_into().expect("4 bytes")) as usize,
        k: u64::from_le_bytes(b[5..13].try_into().expect("8 bytes")),
        body: b[13..].to_vec(),
    })
}

/// Little-endian writer and reader of frame bodies.
#[derive(Default)]
struct Buf(Vec<u8>);

impl Buf {
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
}

struct Rd<'a>(&'a [u8]);

impl Rd<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], RuntimeError> {
        if self.0.len() < n {
            return Err(RuntimeError::Transport("a truncated frame".into()));
        }
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        Ok(a)
    }
    fn u32(&mut self) -> Result<u32, RuntimeError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    fn u64(&mut self) -> Result<u64, RuntimeError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    fn f64s(&mut self) -> Result<Vec<f64>, RuntimeError> {
        let n = self.u32()? as usize;
        let b = self.take(8 * n)?;
        Ok(b.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8")))
            .collect())
    }
}

fn put_envelopes(b: &mut Buf, envs: &[Envelope]) {
    b.u32(envs.len() as u32);
    for e in envs {
        b.u32(e.p);
        b.u32(e.from);
        b.u32(e.to);
        b.u64(e.stamp);
        b.u64(e.usable);
        b.f64s(&e.values);
    }
}

fn get_envelopes(r: &mut Rd<'_>) -> Result<Vec<Envelope>, RuntimeError> {
    let n = r.u32()? as usize;
    let mut v = Vec::with_capacity(n);
    for _ in 0..n {
        v.push(Envelope {
            p: r.u32()?,
            from: r.u32()?,
            to: r.u32()?,
            stamp: r.u64()?,
            usable: r.u64()?,
            values: r.f64s()?,
        });
    }
    Ok(v)
}

/// The `U(k)` body of a group: its largest estimate, its agents' squared
/// errors against `x(t_k)`, and the controls of the agents that are up.
fn u_body(group: &AgentGroup, k: u64, x: &[f64]) -> Vec<u8> {
    let mut b = Buf::default();
    let largest = group
        .agents()
        .iter()
        .map(|a| a.largest())
        .fold(0.0, f64::max);
    b.0.extend_from_slice(&largest.to_le_bytes());
    let sq: Vec<f64> = group.agents().iter().map(|a| a.squared_error(x)).collect();
    b.f64s(&sq);
    let controls = group.controls(k);
    b.u32(controls.len() as u32);
    for (l, u) in &controls {
        b.u32(*l as u32);
        b.f64s(u);
    }
    b.0
}

/// Reads a `U` body of the process hosting `agents` into the plant's tallies.
fn read_u(
    body: &[u8],
    agents: std::ops::Range<usize>,
    largest: &mut f64,
    sq: &mut [f64],
    controls: &mut Vec<(usize, Vec<f64>)>,
) -> Result<(), RuntimeError> {
    let mut r = Rd(body);
    *largest = largest.max(f64::from_le_bytes(r.take(8)?.try_into().expect("8")));
    for (l, e) in agents.zip(r.f64s()?) {
        sq[l] = e;
    }
    for _ in 0..r.u32()? {
        let l = r.u32()? as usize;
        controls.push((l, r.f64s()?));
    }
    Ok(())
}

/// Sends the group's messages stamped `k` to the other agent processes
/// (one batch each, possibly empty) and returns those for its own agents.
fn send_messages(
    link: &Link,
    group: &mut AgentGroup,
    k: u64,
    procs: usize,
    owner: &dyn Fn(usize) -> usize,
) -> Result<Vec<Envelope>, RuntimeError> {
    let mut by_proc: Vec<Vec<Envelope>> = vec![Vec::new(); procs + 1];
    for e in group.outgoing(k) {
        by_proc[owner(e.to as usize)].push(e);
    }
    for (r, envs) in by_proc.iter().enumerate() {
        if r != 0 && r != link.me {
            let mut b = Buf::default();
            put_envelopes(&mut b, envs);
            link.send(r, TAG_M, k, &b.0)?;
        }
    }
    Ok(std::mem::take(&mut by_proc[link.me]))
}

/// The `F` body: message counts, memory and the real-time measurements.
fn f_body(group: &AgentGroup, rt: &RealtimeReport, latency_sum: u64) -> Vec<u8> {
    let t = group.traffic();
    let mut b = Buf::default();
    b.u64(t.sent);
    b.u64(t.lost);
    b.u64(t.dropped_down);
    b.u32(t.bytes.len() as u32);
    for (a, (id, bytes)) in group.agents().iter().zip(&t.bytes) {
        b.u32(*id as u32);
        b.u64(*bytes);
        b.u64(a.memory_bytes() as u64);
    }
    b.u64(rt.messages);
    b.u64(latency_sum);
    b.u64(rt.max_latency_samples);
    b.u64(rt.late_outputs);
    b.0
}

/// Adds an `F` body to the plant's output; returns the latency sum.
fn read_f(
    body: &[u8],
    out: &mut RunOutput,
    mem: &mut Vec<usize>,
    rt: &mut RealtimeReport,
) -> Result<u64, RuntimeError> {
    let mut r = Rd(body);
    out.traffic.sent += r.u64()?;
    out.traffic.lost += r.u64()?;
    out.traffic.dropped_down += r.u64()?;
    for _ in 0..r.u32()? {
        let id = r.u32()? as usize;
        out.traffic.bytes.push((id, r.u64()?));
        mem.push(r.u64()? as usize);
    }
    rt.messages += r.u64()?;
    let sum = r.u64()?;
    rt.max_latency_samples = rt.max_latency_samples.max(r.u64()?);
    rt.late_outputs += r.u64()?;
    Ok(sum)
}

/// Runs agent process `q` (`1..=procs`) of a run until the plant stops it:
/// lock-step, or paced by the clock in real-time mode.
///
/// # Errors
/// Bad settings, an unreachable or dead peer.
pub fn agent_process(
    design: &Design,
    settings: &RunSettings,
    z: &ZenohSettings,
    q: usize,
    procs: usize,
) -> Result<(), RuntimeError> {
    if q == 0 || q > procs {
        return Err(RuntimeError::Input(format!(
            "--index {q}: agent processes are numbered 1..={procs}"
        )));
    }
    let nodes = design.sys.nodes();
    let (grid, mut group) = build_group(design, settings, hosted(nodes, q, procs))?;
    let owner = |agent: usize| {
        (1..=procs)
            .find(|&r| hosted(nodes, r, procs).contains(&agent))
            .expect("an owner")
    };
    let mut link = Link::open(z, q, procs)?;
    let (rt, latency_sum) = if settings.realtime {
        agent_realtime(&mut link, design, &grid, &mut group, procs, &owner)?
    } else {
        agent_lock_step(&mut link, design, &grid, &mut group, procs, &owner)?;
        (RealtimeReport::default(), 0)
    };
    link.send(0, TAG_F, grid.steps, &f_body(&group, &rt, latency_sum))
}

/// The lock-step loop of an agent process (see the module documentation).
fn agent_lock_step(
    link: &mut Link,
    design: &Design,
    grid: &Grid,
    group: &mut AgentGroup,
    procs: usize,
    owner: &dyn Fn(usize) -> usize,
) -> Result<(), RuntimeError> {
    let n = design.sys.n();
    let mut before = group.traffic().clone();
    let mut exchanged = None;
    loop {
        let f = link.wait_plant()?;
        if f.tag == TAG_S {
            if exchanged == Some(f.k) {
                group.restore_traffic(before);
            }
            return Ok(());
        }
        let k = f.k;
        let x = Rd(&f.body).f64s()?;
        group.begin(k);
        link.send(0, TAG_U, k, &u_body(group, k, &x))?;
        if k == grid.steps {
            continue;
        }
        before = group.traffic().clone();
        let mut incoming = send_messages(link, group, k, procs, owner)?;
        let me = link.me;
        for r in (1..=procs).filter(|&r| r != me) {
            let f = link.wait(TAG_M, r, Some(k))?;
            incoming.extend(get_envelopes(&mut Rd(&f.body))?);
        }
        group.deliver(k, incoming);
        group.update(k, &|l| {
            node_output(&design.sys.c_all()[l], &x[l * n..(l + 1) * n])
        });
        exchanged = Some(k);
    }
}

/// The real-time loop of an agent process (MODEL.md §9): sample `k` starts
/// at `k h` after the plant's start signal; the plant's output is awaited
/// until half the period (else the previous one is used), the peers'
/// messages until nine tenths of it; a message is usable from the sample it
/// arrived in (its measured latency is its delay, on top of the fault
/// model's). Returns the measurements and the latency sum.
fn agent_realtime(
    link: &mut Link,
    design: &Design,
    grid: &Grid,
    group: &mut AgentGroup,
    procs: usize,
    owner: &dyn Fn(usize) -> usize,
) -> Result<(RealtimeReport, u64), RuntimeError> {
    let n = design.sys.n();
    link.wait(TAG_T, 0, None)?;
    let epoch = Instant::now();
    let at = |s: f64| epoch + Duration::from_secs_f64(s * grid.h);
    let mut x = design.x0.clone();
    let mut rt = RealtimeReport::default();
    let mut latency_sum = 0u64;
    let mut stopped = false;
    for k in 0..=grid.steps {
        if link
            .take_until(Instant::now(), &|f| f.from == 0 && f.tag == TAG_S)?
            .is_some()
        {
            stopped = true;
            break;
        }
        let y = link.take_until(at(k as f64 + 0.5), &|f| {
            f.from == 0 && f.tag == TAG_Y && f.k == k
        })?;
        match y {
            Some(f) => x = Rd(&f.body).f64s()?,
            None => rt.late_outputs += 1,
        }
        link.stash.retain(|f| !(f.tag == TAG_Y && f.k <= k));
        group.begin(k);
        link.send(0, TAG_U, k, &u_body(group, k, &x))?;
        if k == grid.steps {
            break;
        }
        let mut incoming = send_messages(link, group, k, procs, owner)?;
        let until = at(k as f64 + 0.9);
        while let Some(f) = link.take_until(until, &|f| f.tag == TAG_M)? {
            incoming.extend(get_envelopes(&mut Rd(&f.body))?);
        }
        for e in &mut incoming {
            let latency = k - e.stamp.min(k);
            rt.messages += 1;
            latency_sum += latency;
            rt.max_latency_samples = rt.max_latency_samples.max(latency);
            e.usable = e.usable.max(k);
        }
        group.deliver(k, incoming);
        group.update(k, &|l| {
            node_output(&design.sys.c_all()[l], &x[l * n..(l + 1) * n])
        });
    }
    if !stopped {
        link.wait(TAG_S, 0, None)?;
    }
    Ok((rt, latency_sum))
}

impl Link {
    /// The next frame that `fits` (from the stash first), waiting until
    /// `deadline`; `None` if none came by then. Other frames are stashed.
    fn take_until(
        &mut self,
        deadline: Instant,
        fits: &dyn Fn(&Frame) -> bool,
    ) -> Result<Option<Frame>, RuntimeError> {
        if let Some(pos) = self.stash.iter().position(fits) {
            return Ok(self.stash.remove(pos));
        }
        loop {
            let Some(s) = self
                .sub
                .recv_deadline(deadline)
                .map_err(|e| zerr("receive", e))?
            else {
                return Ok(None);
            };
            let f = parse_frame(&s.payload().to_bytes())?;
            if fits(&f) {
                return Ok(Some(f));
            }
            self.stash.push_back(f);
        }
    }

    /// The plant's next `Y` or `S` frame.
    fn wait_plant(&mut self) -> Result<Frame, RuntimeError> {
        if let Some(pos) = self
            .stash
            .iter()
            .position(|f| f.from == 0 && (f.tag == TAG_Y || f.tag == TAG_S))
        {
            return Ok(self.stash.remove(pos).expect("found"));
        }
        loop {
            let s = self
                .sub
                .recv_timeout(self.timeout)
                .map_err(|e| zerr("receive", e))?
                .ok_or_else(|| {
                    RuntimeError::Transport(format!(
                        "the plant (process 0) sent nothing for {:.1} s: it died or is unreachable",
                        self.timeout.as_secs_f64()
                    ))
                })?;
            let f = parse_frame(&s.payload().to_bytes())?;
            if f.from == 0 && (f.tag == TAG_Y || f.tag == TAG_S) {
                return Ok(f);
            }
            self.stash.push_back(f);
        }
    }
}

/// Records sample `k` (as [`crate::run`] does) and says whether the run
/// stops there (diverged, or `t_end`).
fn record(
    out: &mut RunOutput,
    grid: &Grid,
    k: u64,
    x: &[f64],
    largest: f64,
    sq: &[f64],
    blowup: f64,
) -> bool {
    let t = grid.time(k);
    let diverged = plant_largest(x) > blowup || largest > blowup;
    if k % grid.stride == 0 || k == grid.steps || diverged {
        out.times.push(t);
        out.plant.push(x.to_vec());
        out.observer_error.push(combine_errors(sq.iter().copied()));
    }
    out.t_stop = t;
    if diverged {
        out.status = RunStatus::Diverged { t };
    }
    diverged || k == grid.steps
}

/// Runs the plant process (process 0) of a run with `procs` agent
/// processes, and collects the results, as [`crate::run`] gives them
/// (lock-step), or paced by the clock in real-time mode.
///
/// # Errors
/// Bad settings, an unreachable or dead peer.
pub fn plant_process(
    design: &Design,
    settings: &RunSettings,
    z: &ZenohSettings,
    procs: usize,
    progress: &mut dyn FnMut(f64),
) -> Result<RunOutput, RuntimeError> {
    let grid = Grid::new(design.t_end, settings)?;
    crate::faults::FaultModel::new(&settings.faults, grid.h, design.sys.nodes())?;
    let mut plant = Plant::new(design);
    let mut link = Link::open(z, 0, procs)?;
    let nodes = design.sys.nodes();
    let mut out = RunOutput::new();
    let start = Instant::now();
    let mut rt = RealtimeReport::default();
    let k_stop = if settings.realtime {
        for q in 1..=procs {
            link.send(q, TAG_T, 0, &[])?;
        }
        plant_realtime(
            &mut link, &grid, settings, &mut plant, procs, nodes, &mut out, &mut rt, progress,
        )?
    } else {
        plant_lock_step(
            &mut link, &grid, settings, &mut plant, procs, nodes, &mut out, progress,
        )?
    };
    out.elapsed_s = start.elapsed().as_secs_f64();
    for q in 1..=procs {
        link.send(q, TAG_S, k_stop, &[])?;
    }
    let mut mem = Vec::new();
    let mut latency_sum = 0;
    for q in 1..=procs {
        let f = link.wait(TAG_F, q, None)?;
        latency_sum += read_f(&f.body, &mut out, &mut mem, &mut rt)?;
    }
    out.traffic.bytes.sort_by_key(|b| b.0);
    out.i_xr = plant.performance_index();
    out.set_memory(&mem);
    if settings.realtime {
        rt.mean_latency_samples = latency_sum as f64 / rt.messages.max(1) as f64;
        out.realtime = Some(rt);
    }
    Ok(out)
}

/// The plant's lock-step loop; returns the last sample.
#[allow(clippy::too_many_arguments)]
fn plant_lock_step(
    link: &mut Link,
    grid: &Grid,
    settings: &RunSettings,
    plant: &mut Plant,
    procs: usize,
    nodes: usize,
    out: &mut RunOutput,
    progress: &mut dyn FnMut(f64),
) -> Result<u64, RuntimeError> {
    let mut sq = vec![0.0; nodes];
    for k in 0..=grid.steps {
        let mut b = Buf::default();
        b.f64s(plant.state());
        for q in 1..=procs {
            link.send(q, TAG_Y, k, &b.0)?;
        }
        let mut largest = 0.0f64;
        let mut controls: Vec<(usize, Vec<f64>)> = Vec::new();
        for q in 1..=procs {
            let f = link.wait(TAG_U, q, Some(k))?;
            read_u(
                &f.body,
                hosted(nodes, q, procs),
                &mut largest,
                &mut sq,
                &mut controls,
            )?;
        }
        if record(out, grid, k, plant.state(), largest, &sq, settings.blowup) {
            return Ok(k);
        }
        controls.sort_by_key(|c| c.0);
        for (l, u) in &controls {
            plant.set_input(*l, u);
        }
        plant.advance(grid.h);
        out.samples_done = k + 1;
        if k % 1024 == 0 {
            progress(grid.time(k));
        }
    }
    Ok(grid.steps)
}

/// The plant's real-time loop: sample `k` at `k h` after the start signal;
/// the agent processes' controls are awaited until eight tenths of the
/// period (a process that is late keeps its previous inputs); a sample whose
/// work ends after its period is a missed deadline. Returns the last sample.
#[allow(clippy::too_many_arguments)]
fn plant_realtime(
    link: &mut Link,
    grid: &Grid,
    settings: &RunSettings,
    plant: &mut Plant,
    procs: usize,
    nodes: usize,
    out: &mut RunOutput,
    rt: &mut RealtimeReport,
    progress: &mut dyn FnMut(f64),
) -> Result<u64, RuntimeError> {
    let epoch = Instant::now();
    let at = |s: f64| epoch + Duration::from_secs_f64(s * grid.h);
    let mut sq = vec![0.0; nodes];
    for k in 0..=grid.steps {
        std::thread::sleep(at(k as f64).saturating_duration_since(Instant::now()));
        let mut b = Buf::default();
        b.f64s(plant.state());
        for q in 1..=procs {
            link.send(q, TAG_Y, k, &b.0)?;
        }
        let mut largest = 0.0f64;
        let mut controls: Vec<(usize, Vec<f64>)> = Vec::new();
        let mut got = vec![false; procs + 1];
        let until = at(k as f64 + 0.8);
        while got[1..].iter().any(|g| !g) {
            match link.take_until(until, &|f| f.tag == TAG_U)? {
                Some(f) if f.k == k => {
                    read_u(
                        &f.body,
                        hosted(nodes, f.from, procs),
                        &mut largest,
                        &mut sq,
                        &mut controls,
                    )?;
                    got[f.from] = true;
                }
                Some(_) => {} // a control of an earlier sample, too late
                None => break,
            }
        }
        rt.late_controls += got[1..].iter().filter(|g| !**g).count() as u64;
        if record(out, grid, k, plant.state(), largest, &sq, settings.blowup) {
            return Ok(k);
        }
        for (l, u) in &controls {
            plant.set_input(*l, u);
        }
        plant.advance(grid.h);
        out.samples_done = k + 1;
        if Instant::now() > at(k as f64 + 1.0) {
            out.missed_deadlines += 1;
        }
        if k % 1024 == 0 {
            progress(grid.time(k));
        }
    }
    Ok(grid.steps)
}
