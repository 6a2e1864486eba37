//! The assembled operators of MODEL.md §4–6 entry by entry against the
//! independent Python assembly (`bench-suite/python/scipy_closed_loop.py
//! --operators`, fixtures `tests/fixtures/scipy/*.operators.json`): `M`
//! and the product `G F`, mapped from the script's state layout to ours
//! through `ClosedLoop::estimate_index`. No integrator is involved, so the
//! tolerance is rounding (the two sum duplicate entries in different
//! orders).

use closed_loop::assembly::{ClosedLoop, Csr, LoopOptions};
use closed_loop::design_file::Design;
use std::collections::BTreeMap;
use std::path::Path;

type Entries = BTreeMap<(usize, usize), f64>;

fn fixture(name: &str) -> (Design, serde_json::Value) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/scipy");
    let read = |f: String| std::fs::read_to_string(dir.join(f)).unwrap();
    let design = Design::parse(&read(format!("{name}.json"))).unwrap();
    let ops = serde_json::from_str(&read(format!("{name}.operators.json"))).unwrap();
    (design, ops)
}

fn csr_entries(a: &Csr) -> Entries {
    let mut e = Entries::new();
    for r in 0..a.nrows() {
        let (cols, vals) = a.row(r);
        for (&c, &v) in cols.iter().zip(vals) {
            *e.entry((r, c as usize)).or_insert(0.0) += v;
        }
    }
    e.retain(|_, v| *v != 0.0);
    e
}

/// `G F` of our loop.
fn product(g: &Csr, f: &Csr) -> Entries {
    let mut e = Entries::new();
    for r in 0..g.nrows() {
        let (ks, gv) = g.row(r);
        for (&k, &gk) in ks.iter().zip(gv) {
            let (cs, fv) = f.row(k as usize);
            for (&c, &fc) in cs.iter().zip(fv) {
                *e.entry((r, c as usize)).or_insert(0.0) += gk * fc;
            }
        }
    }
    e.retain(|_, v| *v != 0.0);
    e
}

/// The script's triplets in our layout.
fn theirs(ops: &serde_json::Value, key: &str, map: &[usize]) -> Entries {
    let mut e = Entries::new();
    for t in ops[key].as_array().unwrap() {
        let t = t.as_array().unwrap();
        let (r, c) = (
            t[0].as_u64().unwrap() as usize,
            t[1].as_u64().unwrap() as usize,
        );
        *e.entry((map[r], map[c])).or_insert(0.0) += t[2].as_f64().unwrap();
    }
    e
}

fn compare(name: &str, what: &str, ours: &Entries, theirs: &Entries) {
    let scale = theirs.values().fold(0.0f64, |m, v| m.max(v.abs()));
    let keys: std::collections::BTreeSet<_> = ours.keys().chain(theirs.keys()).collect();
    for k in keys {
        let (a, b) = (
            ours.get(k).copied().unwrap_or(0.0),
            theirs.get(k).copied().unwrap_or(0.0),
        );
        assert!(
            (a - b).abs() <= 1e-14 * a.abs().max(b.abs()) + 1e-15 * scale,
            "{name}: {what} entry {k:?}: ours {a:e}, the script's {b:e}"
        );
    }
    assert!(ours.len() > 50, "{name}: {what} has {} entries", ours.len());
}

fn check(name: &str) {
    let (d, ops) = fixture(name);
    let opt = LoopOptions {
        saturation: d.saturation,
        coupling: d.coupling,
        leader_uses_applied_input: false,
    };
    let cl = ClosedLoop::new(&d.sys, &d.comm, &d.cover, &d.k, &d.gains, &opt).unwrap();
    let n = cl.n;
    // the script's index -> ours
    let mut map = vec![usize::MAX; cl.dim()];
    for (k, m) in map
        .iter_mut()
        .enumerate()
        .take(ops["plant"].as_u64().unwrap() as usize)
    {
        *m = k;
    }
    for e in ops["estimates"].as_array().unwrap() {
        let v: Vec<usize> = e
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as usize)
            .collect();
        let ours = cl.estimate_index(v[0], v[1] as u32, v[2] as u32).unwrap();
        for c in 0..n {
            map[v[3] + c] = ours + c;
        }
    }
    let mut seen = map.clone();
    seen.sort_unstable();
    assert!(
        seen.iter().copied().eq(0..cl.dim()),
        "{name}: the layouts are not a permutation of each other"
    );
    compare(name, "M", &csr_entries(&cl.m), &theirs(&ops, "M", &map));
    compare(
        name,
        "G F",
        &product(&cl.g, &cl.f),
        &theirs(&ops, "GF", &map),
    );
}

#[test]
fn strongly_coupled_directed_operators_match_the_python_assembly() {
    check("coupled12_theta5");
}

#[test]
fn multi_output_lqr_operators_match_the_python_assembly() {
    check("multi12_theta5");
}

#[test]
fn microgrid_operators_match_the_python_assembly() {
    check("paper12_theta5");
}
