//! Network faults and crashes (MODEL.md §9), seeded and decided per
//! message from the message's own stamp, so that every transport and every
//! split into processes sees the same faults.
//!
//! * A message stamped `k` from `j` to `l` for set `p` is lost with
//!   probability `loss`, independently, and otherwise usable from sample
//!   `k + d + e` on: `d = round(delay / h)`, `e` uniform on
//!   `0 ..= round(jitter / h)`. Both draws come from a counter-based hash
//!   of `(seed, p, j, l, k)` (SplitMix64's finalizer): no generator state
//!   is shared, so the draws do not depend on the order messages are sent.
//! * Agent `j` crashed on `[t1, t2)` is down at the samples
//!   `round(t1 / h) <= k < round(t2 / h)`: it neither updates nor sends
//!   nor receives (a message that becomes usable while its receiver is
//!   down is lost to it), and the plant holds its last input. At
//!   `round(t2 / h)` it restarts: cold with its estimates and held
//!   messages reset to `xhat0`, warm with both kept.

use crate::RuntimeError;

/// What the user asks for (seconds and probabilities).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultSpec {
    /// Fixed delay in seconds (rounded to the nearest sample).
    pub delay: f64,
    /// Extra delay, uniform on `[0, jitter]` seconds, in whole samples.
    pub jitter: f64,
    /// Probability that a message is lost, in `[0, 1)`.
    pub loss: f64,
    /// Agent crashes.
    pub crashes: Vec<Crash>,
    /// Seed of the draws.
    pub seed: u64,
}

/// Agent `agent` down on `[t1, t2)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Crash {
    /// The agent.
    pub agent: usize,
    /// Crash time.
    pub t1: f64,
    /// Restart time.
    pub t2: f64,
    /// Whether it restarts with its estimates kept.
    pub warm: bool,
}

impl std::str::FromStr for Crash {
    type Err = String;

    /// `J@T1..T2`, `J@T1..T2:warm` or `J@T1..T2:cold` (the default).
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("'{}': expected J@T1..T2 or J@T1..T2:warm", clip(s));
        let (body, warm) = match s.rsplit_once(':') {
            Some((b, "warm")) => (b, true),
            Some((b, "cold")) => (b, false),
            Some(_) => return Err(bad()),
            None => (s, false),
        };
        let (j, span) = body.split_once('@').ok_or_else(bad)?;
        let (t1, t2) = span.split_once("..").ok_or_else(bad)?;
        let agent = j.trim().parse().map_err(|_| bad())?;
        let t1: f64 = t1.trim().parse().map_err(|_| bad())?;
        let t2: f64 = t2.trim().parse().map_err(|_| bad())?;
        if !(t1.is_finite() && t2.is_finite() && t1 >= 0.0 && t2 > t1) {
            return Err(format!(
                "'{}': the crash interval needs 0 <= T1 < T2, finite",
                clip(s)
            ));
        }
        Ok(Crash {
            agent,
            t1,
            t2,
            warm,
        })
    }
}

/// At most 60 characters of a user's token.
pub(crate) fn clip(s: &str) -> String {
    if s.chars().count() > 60 {
        format!("{}...", s.chars().take(60).collect::<String>())
    } else {
        s.to_string()
    }
}

/// The faults in samples, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultModel {
    delay: u64,
    jitter: u64,
    loss: f64,
    seed: u64,
    /// `(agent, first down sample, restart sample, warm)`, by agent then time.
    crashes: Vec<(usize, u64, u64, bool)>,
}

impl FaultModel {
    /// The faults of `spec` at period `h` for `agents` agents.
    ///
    /// # Errors
    /// [`RuntimeError::Input`] for a negative or non-finite delay or
    /// jitter, a loss outside `[0, 1)`, a crash of an agent that does not
    /// exist, or two crashes of one agent that overlap.
    pub fn new(spec: &FaultSpec, h: f64, agents: usize) -> Result<Self, RuntimeError> {
        let input = |s: String| Err(RuntimeError::Input(s));
        if !(spec.delay.is_finite() && spec.delay >= 0.0) {
            return input(format!(
                "--delay {}: must be a finite number >= 0 (seconds)",
                spec.delay
            ));
        }
        if !(spec.jitter.is_finite() && spec.jitter >= 0.0) {
            return input(format!(
                "--jitter {}: must be a finite number >= 0 (seconds)",
                spec.jitter
            ));
        }
        if !(spec.loss >= 0.0 && spec.loss < 1.0) {
            return input(format!("--loss {}: must be in [0, 1)", spec.loss));
        }
        let samples = |t: f64| (t / h).round() as u64;
        let mut crashes: Vec<(usize, u64, u64, bool)> = Vec::new();
        for c in &spec.crashes {
            if c.agent >= agents {
                return input(format!(
                    "--crash {}@{}..{}: there are {agents} agents (ids 0..{})",
                    c.agent,
                    c.t1,
                    c.t2,
                    agents.saturating_sub(1)
                ));
            }
            crashes.push((
                c.agent,
                samples(c.t1),
                samples(c.t2).max(samples(c.t1) + 1),
                c.warm,
            ));
        }
        crashes.sort_unstable_by_key(|&(a, k1, _, _)| (a, k1));
        for w in crashes.windows(2) {
            if w[0].0 == w[1].0 && w[1].1 < w[0].2 {
                return input(format!(
                    "--crash: two crashes of agent {} overlap (samples {}..{} and {}..{} at this period)",
                    w[0].0, w[0].1, w[0].2, w[1].1, w[1].2
                ));
            }
        }
        Ok(FaultModel {
            delay: samples(spec.delay),
            jitter: samples(spec.jitter),
            loss: spec.loss,
            seed: spec.seed,
            crashes,
        })
    }

    /// The sample from which the message `(p, from -> to, stamped k)` is
    /// usable, or `None` if it is lost.
    pub fn fate(&self, p: usize, from: usize, to: usize, k: u64) -> Option<u64> {
        let key = [p as u64, from as u64, to as u64, k];
        if self.loss > 0.0 && unit(hash(self.seed, &key, 1)) < self.loss {
            return None;
        }
        let extra = if self.jitter > 0 {
            (unit(hash(self.seed, &key, 2)) * (self.jitter + 1) as f64) as u64
        } else {
            0
        };
        Some(k + self.delay + extra.min(self.jitter))
    }

    /// Whether `agent` is down at sample `k`.
    pub fn is_down(&self, agent: usize, k: u64) -> bool {
        self.crash_at(agent, k).is_some()
    }

    fn crash_at(&self, agent: usize, k: u64) -> Option<&(usize, u64, u64, bool)> {
        self.crashes
            .iter()
            .find(|&&(a, k1, k2, _)| a == agent && k1 <= k && k < k2)
    }

    /// `Some(warm)` when `agent` restarts at sample `k`.
    pub fn restart_at(&self, agent: usize, k: u64) -> Option<bool> {
        self.crashes
            .iter()
            .find(|&&(a, _, k2, _)| a == agent && k2 == k)
            .map(|&(_, _, _, warm)| warm)
    }

    /// The delay in whole samples (without jitter).
    pub fn delay_samples(&self) -> u64 {
        self.delay
    }
}

/// SplitMix64's finalizer over the seed, the key and a stream tag.
fn hash(seed: u64, key: &[u64; 4], stream: u64) -> u64 {
    let mut h = seed ^ stream.wrapping_mul(0xA076_1D64_78BD_642F);
    for &k in key {
        h = mix(h ^ k.wrapping_add(0x9E37_79B9_7F4A_7C15));
    }
    h
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform number in `[0, 1)` from the top 53 bits.
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crash_specs_parse_and_bad_ones_say_why() {
        let c: Crash = "3@1.5..2:warm".parse().unwrap();
        assert_eq!((c.agent, c.t1, c.t2, c.warm), (3, 1.5, 2.0, true));
        let c: Crash = "0@0..1".parse().unwrap();
        assert!(!c.warm);
        for bad in ["3@2..1", "x@1..2", "3@1-2", "3@1..2:hot", "3@nan..2"] {
            assert!(bad.parse::<Crash>().is_err(), "{bad}");
        }
    }

    #[test]
    fn overlapping_crashes_and_unknown_agents_are_refused() {
        let spec = |crashes: Vec<Crash>| FaultSpec {
            crashes,
            ..FaultSpec::default()
        };
        let c = |s: &str| s.parse::<Crash>().unwrap();
        assert!(FaultModel::new(&spec(vec![c("1@1..3"), c("1@2..4")]), 0.01, 5).is_err());
        assert!(FaultModel::new(&spec(vec![c("1@1..3"), c("1@3..4")]), 0.01, 5).is_ok());
        assert!(FaultModel::new(&spec(vec![c("5@1..3")]), 0.01, 5).is_err());
        let m = FaultModel::new(&spec(vec![c("1@1..3")]), 0.01, 5).unwrap();
        assert!(!m.is_down(1, 99) && m.is_down(1, 100) && m.is_down(1, 299) && !m.is_down(1, 300));
        assert_eq!(m.restart_at(1, 300), Some(false));
    }

    #[test]
    fn the_loss_rate_is_the_one_asked_for() {
        let spec = FaultSpec {
            loss: 0.3,
            jitter: 0.02,
            seed: 9,
            ..FaultSpec::default()
        };
        let m = FaultModel::new(&spec, 0.01, 10).unwrap();
        let total = 200_000u64;
        let mut lost = 0u64;
        let mut extra = [0u64; 3];
        for k in 0..total {
            match m.fate((k % 7) as usize, (k % 10) as usize, 3, k / 7) {
                None => lost += 1,
                Some(at) => extra[(at - k / 7) as usize] += 1,
            }
        }
        let rate = lost as f64 / total as f64;
        // 4.5 standard deviations of a binomial rate at 200,000 draws
        assert!(
            (rate - 0.3).abs() < 4.5 * (0.3f64 * 0.7 / total as f64).sqrt(),
            "{rate}"
        );
        // jitter of 2 samples: 0, 1 and 2 extra samples equally often
        let kept = (total - lost) as f64;
        for e in extra {
            assert!((e as f64 / kept - 1.0 / 3.0).abs() < 0.01, "{extra:?}");
        }
    }
}
