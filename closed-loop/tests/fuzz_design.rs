//! Fuzzing the design-file reader (MODEL.md §8) on stable Rust: mutations
//! of a shipped design (`tests/fixtures/scipy/paper12_theta5.json`, the
//! seed corpus), at the byte level and at the JSON level (a number made
//! huge, negative, fractional or a string; a key removed; an array cut or
//! grown). Every case must end in `Ok` or an error naming a key, of
//! bounded size, never a panic; an accepted design must assemble or be
//! refused with an error.
//!
//! `CBDO_FUZZ_CASES` sets the number of cases, half for each test (default
//! 256; `.ci/run` runs 4,096).

use closed_loop::assembly::{ClosedLoop, LoopOptions};
use closed_loop::design_file::Design;
use proptest::prelude::*;
use serde_json::Value;

fn seed() -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/scipy/paper12_theta5.json");
    std::fs::read_to_string(p).unwrap()
}

fn cases() -> u32 {
    std::env::var("CBDO_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse::<u32>().ok())
        .map(|c| c / 2)
        .unwrap_or(128)
}

/// Every path to a leaf or container of `v`, depth-first.
fn paths(v: &Value, here: &mut Vec<PathStep>, out: &mut Vec<Vec<PathStep>>) {
    out.push(here.clone());
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                here.push(PathStep::Key(k.clone()));
                paths(x, here, out);
                here.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                here.push(PathStep::Index(i));
                paths(x, here, out);
                here.pop();
            }
        }
        _ => {}
    }
}

#[derive(Debug, Clone)]
enum PathStep {
    Key(String),
    Index(usize),
}

fn at<'a>(v: &'a mut Value, path: &[PathStep]) -> &'a mut Value {
    path.iter().fold(v, |v, s| match s {
        PathStep::Key(k) => &mut v[k.as_str()],
        PathStep::Index(i) => &mut v[*i],
    })
}

/// What a JSON-level mutation puts in place.
fn replacement() -> impl Strategy<Value = Option<Value>> {
    prop_oneof![
        Just(None), // remove (a key) or cut (an array element)
        Just(Some(serde_json::json!(1e308))),
        Just(Some(serde_json::json!(-1))),
        Just(Some(serde_json::json!(0))),
        Just(Some(serde_json::json!(2.5))),
        Just(Some(serde_json::json!(u64::MAX))),
        Just(Some(serde_json::json!(1u64 << 40))),
        Just(Some(serde_json::json!("é".repeat(50)))),
        Just(Some(serde_json::json!([]))),
        Just(Some(serde_json::json!([[1.0, 2.0], [3.0]]))),
        Just(Some(serde_json::json!({}))),
        Just(Some(Value::Null)),
    ]
}

fn mutate_json(text: &str, picks: &[(f64, Option<Value>)]) -> String {
    let mut v: Value = serde_json::from_str(text).unwrap();
    for (p, r) in picks {
        let mut all = Vec::new();
        paths(&v, &mut Vec::new(), &mut all);
        let path = &all[((p * all.len() as f64) as usize).min(all.len() - 1)];
        if path.is_empty() {
            continue;
        }
        let (last, parent) = path.split_last().unwrap();
        let parent = at(&mut v, parent);
        match (r, last) {
            (Some(x), _) => *at(parent, std::slice::from_ref(last)) = x.clone(),
            (None, PathStep::Key(k)) => {
                if let Value::Object(m) = parent {
                    m.remove(k);
                }
            }
            (None, PathStep::Index(i)) => {
                if let Value::Array(a) = parent {
                    a.remove(*i);
                }
            }
        }
    }
    v.to_string()
}

fn mutate_bytes(text: &str, picks: &[(f64, u8)]) -> Vec<u8> {
    let mut b = text.as_bytes().to_vec();
    for &(p, x) in picks {
        let i = ((p * b.len() as f64) as usize).min(b.len() - 1);
        match x % 3 {
            0 => b[i] = x,
            1 => {
                b.remove(i);
            }
            _ => b.insert(i, b"0123456789-.,[]{}\"e"[x as usize % 19]),
        }
    }
    b
}

/// Parse, and assemble what parses: `Ok` or a bounded error, never a panic.
fn check(text: &str) -> Result<(), TestCaseError> {
    match Design::parse(text) {
        Ok(d) => {
            let opt = LoopOptions {
                saturation: d.saturation,
                coupling: d.coupling,
                leader_uses_applied_input: false,
            };
            // refused or built: both are answers
            let _ = ClosedLoop::new(&d.sys, &d.comm, &d.cover, &d.k, &d.gains, &opt);
        }
        Err(e) => {
            let m = e.to_string();
            prop_assert!(
                m.len() < 600,
                "{} bytes: {}",
                m.len(),
                &m[..200.min(m.len())]
            );
            prop_assert!(m.contains("key ") || m.contains("JSON"), "{m}");
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn json_level_mutations_are_answered(picks in prop::collection::vec((0.0..1.0f64, replacement()), 1..4)) {
        check(&mutate_json(&seed(), &picks))?;
    }

    #[test]
    fn byte_level_mutations_are_answered(picks in prop::collection::vec((0.0..1.0f64, any::<u8>()), 1..8)) {
        let b = mutate_bytes(&seed(), &picks);
        // the reader takes text; invalid UTF-8 is the caller's error
        if let Ok(text) = String::from_utf8(b) {
            check(&text)?;
        }
    }
}
