//! The design file (MODEL.md §8): one JSON object that fixes a closed-loop
//! simulation completely, so another tool can re-simulate it.
//!
//! Required keys (matrices are row-major nested arrays, node ids 0-based):
//!
//! | key | content |
//! |---|---|
//! | `format` | `"cbdo-design/1"` |
//! | `nodes`, `n`, `m`, `p` | sizes |
//! | `A` | `[{"i", "j", "value": n x n}]`, the non-zero blocks `A_ij` |
//! | `B`, `C` | per node, `n x m` and `p x n` |
//! | `K` | `[{"i", "j", "value": m x n}]`, the non-zero gain blocks (`u = K x` convention), `j ∈ N_i ∪ {i}` |
//! | `comm_edges` | `[[u, v]]`, the communication network |
//! | `cover` | `[[sorted node ids]]` |
//! | `L`, `Pt_inv` | per node, the leader's `L_i` (n x p) and `Pt_i^{-1}` (n x n) |
//! | `coupling` | `g = gamma theta^(n-1)` |
//! | `saturation` | `M` |
//! | `x0` | `N n` values, node-major |
//! | `xhat0` | a number (every estimate starts there) or `N n` values (every estimate of node `i` starts at node `i`'s entries) |
//! | `t_end` | horizon |
//!
//! Extra keys written by `cbdo design` (ignored by readers that do not know
//! them): `theta`, `gamma`, `lambda_op`, `theta_min`, `gamma_min`,
//! `gamma_margin`, `theorem1` (MODEL.md §4, §8), `provenance`.
//!
//! Numbers are finite and at most 1e100 in magnitude; `t_end` is at most
//! 1e9 and `coupling` not negative.
//!
//! Reading checks everything and names the key of the first problem:
//! missing keys, wrong shapes, non-finite numbers, indices out of range, a
//! communication network that is disconnected or self-looped, a cover that
//! is not valid for the networks.

use cover_graph::{CommNetwork, EdgeList};
use cover_solver::{validate, Cover, CoverProblem};
use faer::Mat;
use observer_design::{Block, BlockSystem};
use serde_json::{json, Value};

use crate::adaptive::AdaptiveCoupling;
use crate::assembly::LeaderGains;

/// The format tag.
pub const FORMAT: &str = "cbdo-design/1";

/// The largest magnitude of a number in a design file.
pub const MAX_ENTRY: f64 = 1e100;

/// The largest `t_end` of a design file (as `cbdo design --t-end`).
pub const MAX_T_END: f64 = 1e9;

/// The largest `n`, `m` or `p` a design file may declare.
pub const MAX_DIM: usize = 1000;

/// The largest node count a design file may declare.
pub const MAX_NODES: usize = 10_000_000;

/// A design file's content, checked.
#[derive(Debug, Clone)]
pub struct Design {
    /// The system.
    pub sys: BlockSystem,
    /// Controller gains.
    pub k: Vec<Block>,
    /// The communication network.
    pub comm: CommNetwork,
    /// The cover.
    pub cover: Cover,
    /// Per-node leader gains.
    pub gains: Vec<LeaderGains>,
    /// `g`.
    pub coupling: f64,
    /// `M`.
    pub saturation: f64,
    /// Plant initial state.
    pub x0: Vec<f64>,
    /// Estimates' initial value per node entry.
    pub xhat0: Vec<f64>,
    /// Horizon.
    pub t_end: f64,
    /// The adaptive coupling of MODEL.md §4a (optional key `adaptive`):
    /// when present, the gains `g_l^(p)` replace `coupling` in the
    /// simulation.
    pub adaptive: Option<AdaptiveCoupling>,
    /// Where drawings put the nodes (optional key `layout`: one `[x, y]`
    /// in `[0, 1]²` per node, written by `cbdo design`): a report of the
    /// design draws the networks there instead of laying them out again.
    pub layout: Option<Vec<(f64, f64)>>,
}

/// A problem in a design file, with the key path where it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("key {key}: {message}")]
pub struct DesignFileError {
    /// JSON path of the problem, e.g. `"A"[3].value`.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

fn err(key: impl Into<String>, message: impl Into<String>) -> DesignFileError {
    DesignFileError {
        key: key.into(),
        message: message.into(),
    }
}

/// Where a value sits in the file, for an error message: a key path, or
/// a closure that writes one (called only for an error: a design file
/// has hundreds of thousands of entries, and formatting each one's path
/// took more time than reading the file).
trait At {
    fn at(&self) -> String;
}

impl At for &str {
    fn at(&self) -> String {
        (*self).to_string()
    }
}

impl At for &String {
    fn at(&self) -> String {
        (*self).clone()
    }
}

impl<F: Fn() -> String> At for F {
    fn at(&self) -> String {
        self()
    }
}

fn get<'a>(o: &'a Value, key: &str) -> Result<&'a Value, DesignFileError> {
    o.get(key)
        .ok_or_else(|| err(format!("\"{key}\""), "missing"))
}

fn num(v: &Value, path: impl At) -> Result<f64, DesignFileError> {
    let x = v
        .as_f64()
        .ok_or_else(|| err(path.at(), format!("expected a number, got {}", short(v))))?;
    if !x.is_finite() {
        return Err(err(path.at(), "not a finite number"));
    }
    if x.abs() > MAX_ENTRY {
        return Err(err(
            path.at(),
            format!("{x:e} is beyond {MAX_ENTRY:e} in magnitude (its products overflow)"),
        ));
    }
    Ok(x)
}

fn uint(v: &Value, path: impl At) -> Result<usize, DesignFileError> {
    v.as_u64().map(|x| x as usize).ok_or_else(|| {
        err(
            path.at(),
            format!("expected a non-negative integer, got {}", short(v)),
        )
    })
}

/// At most 40 characters of a value's text (cut on a character boundary).
fn short(v: &Value) -> String {
    let s = v.to_string();
    match s.char_indices().nth(40) {
        Some((i, _)) => format!("{}...", &s[..i]),
        None => s,
    }
}

fn arr(v: &Value, path: impl At) -> Result<&Vec<Value>, DesignFileError> {
    v.as_array()
        .ok_or_else(|| err(path.at(), format!("expected an array, got {}", short(v))))
}

fn matrix(v: &Value, rows: usize, cols: usize, path: impl At) -> Result<Mat<f64>, DesignFileError> {
    let r = arr(v, || path.at())?;
    if r.len() != rows {
        return Err(err(
            path.at(),
            format!("expected a {rows}x{cols} matrix, got {} rows", r.len()),
        ));
    }
    // every row's length before the matrix is allocated
    let mut rows_v = Vec::with_capacity(r.len());
    for (i, row) in r.iter().enumerate() {
        let c = arr(row, || format!("{}[{i}]", path.at()))?;
        if c.len() != cols {
            return Err(err(
                format!("{}[{i}]", path.at()),
                format!("expected {cols} columns, got {}", c.len()),
            ));
        }
        rows_v.push(c);
    }
    let mut m = Mat::zeros(rows, cols);
    for (i, c) in rows_v.into_iter().enumerate() {
        for (j, x) in c.iter().enumerate() {
            m[(i, j)] = num(x, || format!("{}[{i}][{j}]", path.at()))?;
        }
    }
    Ok(m)
}

fn blocks(
    o: &Value,
    key: &str,
    rows: usize,
    cols: usize,
    nodes: usize,
) -> Result<Vec<Block>, DesignFileError> {
    let a = arr(get(o, key)?, || format!("\"{key}\""))?;
    a.iter()
        .enumerate()
        .map(|(k, b)| {
            let path = || format!("\"{key}\"[{k}]");
            let field = |f: &'static str| move || format!("{}.{f}", path());
            let i = uint(
                b.get("i").ok_or_else(|| err(field("i")(), "missing"))?,
                field("i"),
            )?;
            let j = uint(
                b.get("j").ok_or_else(|| err(field("j")(), "missing"))?,
                field("j"),
            )?;
            if i >= nodes || j >= nodes {
                return Err(err(
                    path(),
                    format!("block index ({i}, {j}) out of range for {nodes} nodes"),
                ));
            }
            let value = matrix(
                b.get("value")
                    .ok_or_else(|| err(field("value")(), "missing"))?,
                rows,
                cols,
                field("value"),
            )?;
            Ok(Block { i, j, value })
        })
        .collect()
}

fn per_node(
    o: &Value,
    key: &str,
    nodes: usize,
    rows: usize,
    cols: usize,
) -> Result<Vec<Mat<f64>>, DesignFileError> {
    let a = arr(get(o, key)?, || format!("\"{key}\""))?;
    if a.len() != nodes {
        return Err(err(
            format!("\"{key}\""),
            format!("expected {nodes} matrices (one per node), got {}", a.len()),
        ));
    }
    a.iter()
        .enumerate()
        .map(|(i, v)| matrix(v, rows, cols, || format!("\"{key}\"[{i}]")))
        .collect()
}

/// The optional key `adaptive`: `{"kappa": K, "g0": G}` (`g0` may be
/// left out: 0), nothing else.
fn adaptive(v: &Value) -> Result<AdaptiveCoupling, DesignFileError> {
    const KEY: &str = "\"adaptive\"";
    let o = v.as_object().ok_or_else(|| {
        err(
            KEY,
            format!("expected an object {{\"kappa\", \"g0\"}}, got {}", short(v)),
        )
    })?;
    if let Some(k) = o.keys().find(|k| *k != "kappa" && *k != "g0") {
        return Err(err(
            format!("{KEY}.{k}"),
            "unknown key (expected kappa, g0)",
        ));
    }
    let kappa = o
        .get("kappa")
        .ok_or_else(|| err(format!("{KEY}.kappa"), "missing"))?;
    let kappa = num(kappa, || format!("{KEY}.kappa"))?;
    let g0 = match o.get("g0") {
        Some(g) => num(g, || format!("{KEY}.g0"))?,
        None => 0.0,
    };
    let a = AdaptiveCoupling { kappa, g0 };
    a.check().map_err(|m| {
        let key = if m.starts_with("kappa") {
            "kappa"
        } else {
            "g0"
        };
        err(format!("{KEY}.{key}"), m)
    })?;
    Ok(a)
}

/// The optional key `layout`: one `[x, y]` in `[0, 1]²` per node.
fn layout(v: &Value, nodes: usize) -> Result<Vec<(f64, f64)>, DesignFileError> {
    const KEY: &str = "\"layout\"";
    let a = arr(v, KEY)?;
    if a.len() != nodes {
        return Err(err(
            KEY,
            format!("expected {nodes} positions (one per node), got {}", a.len()),
        ));
    }
    let unit = |x: &Value, k: usize, c: usize| {
        let x = num(x, || format!("{KEY}[{k}][{c}]"))?;
        if (0.0..=1.0).contains(&x) {
            Ok(x)
        } else {
            Err(err(
                format!("{KEY}[{k}][{c}]"),
                format!("{x} is outside [0, 1]"),
            ))
        }
    };
    a.iter()
        .enumerate()
        .map(
            |(k, p)| match arr(p, || format!("{KEY}[{k}]"))?.as_slice() {
                [x, y] => Ok((unit(x, k, 0)?, unit(y, k, 1)?)),
                other => Err(err(
                    format!("{KEY}[{k}]"),
                    format!("expected [x, y], got {} values", other.len()),
                )),
            },
        )
        .collect()
}

fn vector(v: &Value, len: usize, path: &str) -> Result<Vec<f64>, DesignFileError> {
    let a = arr(v, path)?;
    if a.len() != len {
        return Err(err(path, format!("expected {len} values, got {}", a.len())));
    }
    a.iter()
        .enumerate()
        .map(|(k, x)| num(x, || format!("{path}[{k}]")))
        .collect()
}

/// A JSON value that refuses an object with a repeated key (at any
/// depth), which `serde_json::Value` would keep the last of: the file is
/// read once, checked as it is read.
struct StrictValue(Value);

impl<'de> serde::Deserialize<'de> for StrictValue {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(StrictVisitor).map(StrictValue)
    }
}

struct StrictVisitor;

impl<'de> serde::de::Visitor<'de> for StrictVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_map<M: serde::de::MapAccess<'de>>(self, mut map: M) -> Result<Value, M::Error> {
        let mut out = serde_json::Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if out.contains_key(&key) {
                let shown = short(&Value::String(key));
                return Err(serde::de::Error::custom(format!(
                    "the key {shown} appears twice"
                )));
            }
            let StrictValue(v) = map.next_value()?;
            out.insert(key, v);
        }
        Ok(Value::Object(out))
    }

    fn visit_seq<S: serde::de::SeqAccess<'de>>(self, mut seq: S) -> Result<Value, S::Error> {
        let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0));
        while let Some(StrictValue(v)) = seq.next_element()? {
            out.push(v);
        }
        Ok(Value::Array(out))
    }

    // the scalars as `serde_json::Value` holds them
    fn visit_bool<E>(self, b: bool) -> Result<Value, E> {
        Ok(Value::Bool(b))
    }
    fn visit_i64<E>(self, x: i64) -> Result<Value, E> {
        Ok(Value::from(x))
    }
    fn visit_u64<E>(self, x: u64) -> Result<Value, E> {
        Ok(Value::from(x))
    }
    fn visit_f64<E>(self, x: f64) -> Result<Value, E> {
        Ok(serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, s: &str) -> Result<Value, E> {
        Ok(Value::String(s.to_string()))
    }
    fn visit_string<E>(self, s: String) -> Result<Value, E> {
        Ok(Value::String(s))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
}

/// Whole drawings of the networks are made up to this many nodes (beyond,
/// they are unreadable and slow to lay out).
pub const DRAWING_NODES_MAX: usize = 2000;

/// Where a drawing of both networks puts the nodes: a force-directed
/// layout (`cover_graph::layout`, seed 1) of the physical and the
/// communication edges together, each pair once; `None` beyond
/// [`DRAWING_NODES_MAX`] nodes. What the reports draw, and what a design
/// file's `layout` key keeps.
pub fn network_layout(
    nodes: usize,
    physical: &[(u32, u32)],
    comm: &[(u32, u32)],
) -> Option<Vec<(f64, f64)>> {
    if nodes > DRAWING_NODES_MAX {
        return None;
    }
    let both: Vec<(u32, u32)> = edge_pairs(physical)
        .into_iter()
        .chain(edge_pairs(comm))
        .collect();
    let settings = cover_graph::layout::LayoutSettings {
        seed: 1,
        ..Default::default()
    };
    Some(cover_graph::layout::layout(nodes, &both, &settings))
}

/// Undirected edges as node pairs `(low, high)`.
pub type EdgePairs = Vec<(u32, u32)>;

/// Each undirected pair once, as `(low, high)`, sorted.
pub fn edge_pairs(e: &[(u32, u32)]) -> EdgePairs {
    let mut v: Vec<(u32, u32)> = e
        .iter()
        .filter(|(a, b)| a != b)
        .map(|&(a, b)| (a.min(b), a.max(b)))
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

impl Design {
    /// The design's physical edges (its off-diagonal `A_ij` blocks, each
    /// pair once) and its communication edges.
    pub fn edges(&self) -> (EdgePairs, EdgePairs) {
        let physical: Vec<(u32, u32)> = self
            .sys
            .a_blocks()
            .iter()
            .map(|b| (b.i as u32, b.j as u32))
            .collect();
        (edge_pairs(&physical), self.comm.edges())
    }

    /// [`network_layout`] of the design's networks: what `cbdo design` and
    /// the Python package's `design` keep as the key `layout`.
    pub fn drawing_layout(&self) -> Option<Vec<(f64, f64)>> {
        let (physical, comm) = self.edges();
        network_layout(self.sys.nodes(), &physical, &comm)
    }

    /// Parses and checks a design file's JSON text.
    ///
    /// # Errors
    /// [`DesignFileError`] naming the key of the first problem.
    pub fn parse(text: &str) -> Result<Self, DesignFileError> {
        // a repeated key would silently keep its last value: refused
        let StrictValue(o) = serde_json::from_str(text)
            .map_err(|e| err("(file)", format!("not valid JSON: {e}")))?;
        if !o.is_object() {
            return Err(err("(file)", "expected a JSON object"));
        }
        let f = get(&o, "format")?;
        if f.as_str() != Some(FORMAT) {
            return Err(err(
                "\"format\"",
                format!("expected \"{FORMAT}\", got {}", short(f)),
            ));
        }
        let nodes = uint(get(&o, "nodes")?, "\"nodes\"")?;
        let n = uint(get(&o, "n")?, "\"n\"")?;
        let m = uint(get(&o, "m")?, "\"m\"")?;
        let p = uint(get(&o, "p")?, "\"p\"")?;
        if nodes == 0 || n == 0 || m == 0 || p == 0 {
            return Err(err("\"nodes\"", "nodes, n, m and p must be positive"));
        }
        // declared sizes against the contents, before any matrix is made
        for (key, v, limit) in [
            ("n", n, MAX_DIM),
            ("m", m, MAX_DIM),
            ("p", p, MAX_DIM),
            ("nodes", nodes, MAX_NODES),
        ] {
            if v > limit {
                return Err(err(
                    format!("\"{key}\""),
                    format!("{v} is beyond the limit {limit}"),
                ));
            }
        }
        for key in ["B", "C", "L", "Pt_inv"] {
            let len = arr(get(&o, key)?, || format!("\"{key}\""))?.len();
            if len != nodes {
                return Err(err(
                    format!("\"{key}\""),
                    format!("expected {nodes} blocks (\"nodes\"), got {len}"),
                ));
            }
        }
        let a = blocks(&o, "A", n, n, nodes)?;
        // the blocks list the non-zero A_ij: an explicit zero block between
        // two nodes would make them neighbours for nothing
        if let Some(idx) = a
            .iter()
            .position(|b| b.i != b.j && b.value.norm_max() == 0.0)
        {
            return Err(err(
                format!("\"A\"[{idx}]"),
                format!(
                    "A_({},{}) is all zero: leave it out (\"A\" lists the non-zero blocks)",
                    a[idx].i, a[idx].j
                ),
            ));
        }
        let b = per_node(&o, "B", nodes, n, m)?;
        let c = per_node(&o, "C", nodes, p, n)?;
        let sys = BlockSystem::new(n, m, p, a, b, c).map_err(|e| err("\"A\"", e.to_string()))?;
        let k = blocks(&o, "K", m, n, nodes)?;
        let phys = sys.physical_network();
        for (idx, blk) in k.iter().enumerate() {
            if blk.i != blk.j
                && phys
                    .neighbors(blk.i)
                    .binary_search(&(blk.j as u32))
                    .is_err()
            {
                return Err(err(
                    format!("\"K\"[{idx}]"),
                    format!("K_({},{}) couples nodes that are not physical neighbours (A_({},{}) is zero)", blk.i, blk.j, blk.i, blk.j),
                ));
            }
        }
        let ce = arr(get(&o, "comm_edges")?, "\"comm_edges\"")?;
        let mut edges = Vec::with_capacity(ce.len());
        for (k, e) in ce.iter().enumerate() {
            let path = format!("\"comm_edges\"[{k}]");
            let pair = arr(e, &path)?;
            if pair.len() != 2 {
                return Err(err(path, "expected a pair [u, v]"));
            }
            let (u, v) = (uint(&pair[0], &path)?, uint(&pair[1], &path)?);
            if u >= nodes || v >= nodes {
                return Err(err(path, format!("node id out of range for {nodes} nodes")));
            }
            edges.push((u as u32, v as u32));
        }
        let comm = CommNetwork::from_edges(nodes, &EdgeList { edges })
            .map_err(|e| err("\"comm_edges\"", e.to_string()))?;
        let cv = arr(get(&o, "cover")?, "\"cover\"")?;
        let mut sets = Vec::with_capacity(cv.len());
        for (q, s) in cv.iter().enumerate() {
            let path = format!("\"cover\"[{q}]");
            let ids = arr(s, &path)?;
            let mut set = Vec::with_capacity(ids.len());
            for x in ids {
                let id = uint(x, &path)?;
                if id >= nodes {
                    return Err(err(path, format!("node id {id} out of range")));
                }
                set.push(id as u32);
            }
            if set.is_empty() {
                return Err(err(path, "empty cover set"));
            }
            sets.push(set);
        }
        // a repeated set would multiply the observers for nothing
        let mut seen = std::collections::HashMap::with_capacity(sets.len());
        for (q, s) in sets.iter().enumerate() {
            let mut key = s.clone();
            key.sort_unstable();
            if let Some(first) = seen.insert(key, q) {
                return Err(err(
                    format!("\"cover\"[{q}]"),
                    format!("the same set as \"cover\"[{first}]"),
                ));
            }
        }
        let cover = Cover::from_sets(nodes, sets).map_err(|e| err("\"cover\"", e.to_string()))?;
        let problem =
            CoverProblem::new(&phys, &comm).map_err(|e| err("\"cover\"", e.to_string()))?;
        let violations = validate(&problem, &cover);
        if let Some(v) = violations.first() {
            return Err(err(
                "\"cover\"",
                format!(
                    "not valid for the networks ({} violation(s)); first: {v}",
                    violations.len()
                ),
            ));
        }
        let ls = per_node(&o, "L", nodes, n, p)?;
        let pts = per_node(&o, "Pt_inv", nodes, n, n)?;
        let gains = ls
            .into_iter()
            .zip(pts)
            .map(|(l, pt_inv)| LeaderGains { l, pt_inv })
            .collect();
        let coupling = num(get(&o, "coupling")?, "\"coupling\"")?;
        if coupling < 0.0 {
            return Err(err("\"coupling\"", "must not be negative"));
        }
        let saturation = num(get(&o, "saturation")?, "\"saturation\"")?;
        if saturation <= 0.0 {
            return Err(err("\"saturation\"", "must be positive"));
        }
        let x0 = vector(get(&o, "x0")?, nodes * n, "\"x0\"")?;
        let xh = get(&o, "xhat0")?;
        let xhat0 = if xh.is_number() {
            vec![num(xh, "\"xhat0\"")?; nodes * n]
        } else {
            vector(xh, nodes * n, "\"xhat0\"")?
        };
        let t_end = num(get(&o, "t_end")?, "\"t_end\"")?;
        if t_end <= 0.0 || t_end > MAX_T_END {
            return Err(err("\"t_end\"", format!("must be in (0, {MAX_T_END:e}]")));
        }
        let adaptive = match o.get("adaptive") {
            None => None,
            Some(v) => Some(adaptive(v)?),
        };
        let layout = match o.get("layout") {
            None => None,
            Some(v) => Some(layout(v, nodes)?),
        };
        Ok(Design {
            sys,
            k,
            comm,
            cover,
            gains,
            coupling,
            saturation,
            x0,
            xhat0,
            t_end,
            adaptive,
            layout,
        })
    }

    /// The design as JSON (the required keys), plus `extra` keys.
    pub fn to_json(&self, extra: &[(&str, Value)]) -> Value {
        let mat = |m: &Mat<f64>| -> Value {
            Value::Array(
                (0..m.nrows())
                    .map(|i| Value::Array((0..m.ncols()).map(|j| json!(m[(i, j)])).collect()))
                    .collect(),
            )
        };
        let blocks = |b: &[Block]| -> Value {
            Value::Array(
                b.iter()
                    .map(|b| json!({"i": b.i, "j": b.j, "value": mat(&b.value)}))
                    .collect(),
            )
        };
        let s = &self.sys;
        let mut o = json!({
            "format": FORMAT,
            "nodes": s.nodes(), "n": s.n(), "m": s.m(), "p": s.p(),
            "A": blocks(s.a_blocks()),
            "B": Value::Array(s.b_all().iter().map(mat).collect()),
            "C": Value::Array(s.c_all().iter().map(mat).collect()),
            "K": blocks(&self.k),
            "comm_edges": self.comm.edges().iter().map(|&(u, v)| json!([u, v])).collect::<Vec<_>>(),
            "cover": self.cover.sets(),
            "L": Value::Array(self.gains.iter().map(|g| mat(&g.l)).collect()),
            "Pt_inv": Value::Array(self.gains.iter().map(|g| mat(&g.pt_inv)).collect()),
            "coupling": self.coupling,
            "saturation": self.saturation,
            "x0": self.x0,
            "xhat0": if self.xhat0.iter().all(|&v| v.to_bits() == self.xhat0[0].to_bits()) { json!(self.xhat0[0]) } else { json!(self.xhat0) },
            "t_end": self.t_end,
        });
        if let (Some(a), Some(map)) = (&self.adaptive, o.as_object_mut()) {
            map.insert("adaptive".into(), json!({"kappa": a.kappa, "g0": a.g0}));
        }
        if let (Some(l), Some(map)) = (&self.layout, o.as_object_mut()) {
            let pts: Vec<Value> = l.iter().map(|&(x, y)| json!([x, y])).collect();
            map.insert("layout".into(), Value::Array(pts));
        }
        if let Some(map) = o.as_object_mut() {
            for (k, v) in extra {
                map.insert((*k).to_string(), v.clone());
            }
        }
        o
    }
}
