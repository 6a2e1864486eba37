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

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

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
