//! Fuzzing the edge-list reader on stable Rust: byte-level mutations of the
//! shipped grids (`data/grids`, the seed corpus), every one of which must
//! end in `Ok` or a `Parse` error naming a line that exists, never a panic,
//! and with a message of bounded size.
//!
//! `CBDO_FUZZ_CASES` sets the number of cases (default 256, what CI runs
//! on every test run; `.ci/run` runs 4,096).

use cover_graph::{EdgeList, GraphError};
use proptest::prelude::*;

fn corpus() -> Vec<Vec<u8>> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/grids");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    files.sort();
    // the small grids: mutations of a 70,000-line file test nothing more
    files
        .into_iter()
        .map(|p| std::fs::read(p).unwrap())
        .filter(|b| b.len() < 20_000)
        .collect()
}

fn cases() -> u32 {
    std::env::var("CBDO_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

/// One mutation: at a position (a fraction of the length), insert, delete
/// or replace bytes drawn from a biased alphabet.
#[derive(Debug, Clone)]
enum Mutation {
    Insert(f64, Vec<u8>),
    Delete(f64, usize),
    Replace(f64, u8),
    Duplicate(f64, usize),
}

fn byte() -> impl Strategy<Value = u8> {
    prop_oneof![
        prop::sample::select(b"0123456789,# \t\r\n-.e+x".to_vec()),
        any::<u8>(),
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (0.0..1.0f64, prop::collection::vec(byte(), 1..12))
            .prop_map(|(p, b)| Mutation::Insert(p, b)),
        (0.0..1.0f64, 1usize..40).prop_map(|(p, n)| Mutation::Delete(p, n)),
        (0.0..1.0f64, byte()).prop_map(|(p, b)| Mutation::Replace(p, b)),
        (0.0..1.0f64, 1usize..200).prop_map(|(p, n)| Mutation::Duplicate(p, n)),
    ]
}

fn apply(mut b: Vec<u8>, muts: &[Mutation]) -> Vec<u8> {
    for m in muts {
        let at = |p: f64, len: usize| ((p * len as f64) as usize).min(len);
        match m {
            Mutation::Insert(p, bytes) => {
                let i = at(*p, b.len());
                b.splice(i..i, bytes.iter().copied());
            }
            Mutation::Delete(p, n) => {
                let i = at(*p, b.len());
                let j = (i + n).min(b.len());
                b.drain(i..j);
            }
            Mutation::Replace(p, x) => {
                if !b.is_empty() {
                    let i = at(*p, b.len() - 1);
                    b[i] = *x;
                }
            }
            Mutation::Duplicate(p, n) => {
                let i = at(*p, b.len());
                let j = (i + n).min(b.len());
                let chunk = b[i..j].to_vec();
                b.splice(j..j, chunk);
            }
        }
    }
    b
}

/// The format's rules read plainly, line by line (MODEL.md's edge lists,
/// as `EdgeList::parse_bytes` documents them): the edges, or the number of
/// the first line that breaks them.
fn reference(text: &[u8]) -> Result<Vec<(u32, u32)>, usize> {
    let text = text.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(text);
    let mut lines = Vec::new();
    let mut start = 0;
    let mut k = 0;
    while k < text.len() {
        if text[k] == b'\n' || text[k] == b'\r' {
            lines.push(&text[start..k]);
            k += if text[k] == b'\r' && text.get(k + 1) == Some(&b'\n') {
                2
            } else {
                1
            };
            start = k;
        } else {
            k += 1;
        }
    }
    lines.push(&text[start..]);
    let space = |b: &u8| matches!(b, b' ' | b'\t' | b'\r');
    let mut edges = Vec::new();
    for (no, line) in lines.iter().enumerate() {
        let line = &line[..line.iter().position(|&b| b == b'#').unwrap_or(line.len())];
        let mut rest: &[u8] = line;
        while rest.first().is_some_and(space) {
            rest = &rest[1..];
        }
        if rest.is_empty() {
            continue;
        }
        // an id: digits, then the end, a space or a comma
        let id = |r: &[u8]| -> Option<(u32, usize)> {
            let n = r.iter().take_while(|b| b.is_ascii_digit()).count();
            let ok = n > 0 && r.get(n).is_none_or(|b| space(b) || *b == b',');
            let v = r[..n].iter().try_fold(0u64, |v, &d| {
                let v = v * 10 + u64::from(d - b'0');
                (v < u64::from(u32::MAX)).then_some(v)
            })?;
            ok.then_some((v as u32, n))
        };
        let bad = no + 1;
        let (a, n) = id(rest).ok_or(bad)?;
        rest = &rest[n..];
        while rest.first().is_some_and(space) {
            rest = &rest[1..];
        }
        if rest.first() == Some(&b',') {
            rest = &rest[1..];
            while rest.first().is_some_and(space) {
                rest = &rest[1..];
            }
        }
        let (b, n) = id(rest).ok_or(bad)?;
        rest = &rest[n..];
        if !rest.iter().all(space) {
            return Err(bad);
        }
        edges.push((a, b));
    }
    Ok(edges)
}

/// What `parse_bytes` gives, in the reference's terms.
fn parsed(text: &[u8]) -> Result<Vec<(u32, u32)>, usize> {
    match EdgeList::parse_bytes(text, "f.csv") {
        Ok(list) => Ok(list.edges),
        Err(GraphError::Parse { line, .. }) => Err(line),
        Err(e) => panic!("unexpected error kind: {e}"),
    }
}

/// Texts from the bytes the format gives meaning to (and `x`), with ids
/// near the largest allowed.
fn text() -> impl Strategy<Value = Vec<u8>> {
    let fixed: Vec<Vec<u8>> = [
        &b"0"[..],
        b"7",
        b"12",
        b",",
        b" ",
        b"\t",
        b"\r",
        b"\n",
        b"\r\n",
        b"#",
        b"x",
        b"4294967294",
        b"4294967295",
        b"00000000000001",
        b"3,4\n",
        b"\xEF\xBB\xBF",
    ]
    .iter()
    .map(|b| b.to_vec())
    .collect();
    let piece = prop_oneof![
        prop::sample::select(fixed),
        (0u32..1000, 0u32..1000).prop_map(|(a, b)| format!("{a},{b}\n").into_bytes()),
    ];
    prop::collection::vec(piece, 0..40).prop_map(|p| p.concat())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    /// The reader gives what the format's rules give, line for line: the
    /// edges, or the first wrong line.
    #[test]
    fn texts_read_as_the_rules_say(t in text()) {
        prop_assert_eq!(parsed(&t), reference(&t), "{:?}", String::from_utf8_lossy(&t));
    }

    #[test]
    fn mutated_grids_read_as_the_rules_say(
        file in 0usize..64,
        muts in prop::collection::vec(mutation(), 1..6),
    ) {
        let corpus = corpus();
        let text = apply(corpus[file % corpus.len()].clone(), &muts);
        prop_assert_eq!(parsed(&text), reference(&text));
    }

    #[test]
    fn mutated_grids_parse_or_name_a_line(
        file in 0usize..64,
        muts in prop::collection::vec(mutation(), 1..6),
    ) {
        let corpus = corpus();
        let text = apply(corpus[file % corpus.len()].clone(), &muts);
        match EdgeList::parse_bytes(&text, "f.csv") {
            Ok(list) => {
                // every edge is made of ids the text holds
                prop_assert!(list.edges.len() <= text.len());
            }
            Err(GraphError::Parse { origin, line, message }) => {
                let lines = 1 + text.iter().filter(|&&c| c == b'\n' || c == b'\r').count();
                prop_assert_eq!(origin, "f.csv");
                prop_assert!(line >= 1 && line <= lines, "line {} of {}", line, lines);
                prop_assert!(message.len() < 300, "{}", message.len());
            }
            Err(e) => prop_assert!(false, "unexpected error kind: {e}"),
        }
    }
}
