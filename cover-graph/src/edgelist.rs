//! Edge-list reading and writing.
//!
//! # Format
//!
//! One edge per line: two non-negative integers separated by a comma and/or
//! white space (`3,4`, `3 4`, `3, 4`). `#` starts a comment that runs to the
//! end of the line; blank lines are ignored; ids are 0-based. Windows line
//! endings are accepted. Anything else is an error that names the origin
//! (usually the file), the 1-based line and what is wrong.
//!
//! The parser works on the bytes of the whole text and allocates nothing per
//! line, so large lists (millions of edges) read at memory speed.

use std::io::Write;
use std::path::Path;

use crate::GraphError;

/// A list of edges `(s, t)` as read from a file, in file order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EdgeList {
    /// The edges in file order (repeats kept; the networks merge them).
    pub edges: Vec<(u32, u32)>,
}

impl EdgeList {
    /// The largest node id used, or `None` for an empty list.
    pub fn max_id(&self) -> Option<u32> {
        self.edges.iter().map(|&(a, b)| a.max(b)).max()
    }

    /// Parses an edge list from text. `origin` names the text in errors
    /// (usually the file name).
    ///
    /// # Errors
    /// [`GraphError::Parse`] with the line number and what is wrong.
    ///
    /// # Example
    /// ```
    /// let list = cover_graph::EdgeList::parse("# a triangle\n0,1\n1 2\n2, 0\n", "tri.csv").unwrap();
    /// assert_eq!(list.edges, vec![(0, 1), (1, 2), (2, 0)]);
    /// let err = cover_graph::EdgeList::parse("0,1\n1,x\n", "bad.csv").unwrap_err();
    /// assert_eq!(err.to_string(), "bad.csv:2: expected a non-negative integer node id, found 'x'");
    /// ```
    pub fn parse(text: &str, origin: &str) -> Result<Self, GraphError> {
        Self::parse_bytes(text.as_bytes(), origin)
    }

    /// [`EdgeList::parse`] on bytes: lines end at `\n`, `\r\n` or a lone
    /// `\r`; a leading UTF-8 byte-order mark is skipped; bytes that are not
    /// UTF-8 are harmless in a comment and named with their line elsewhere.
    ///
    /// # Errors
    /// As [`EdgeList::parse`].
    pub fn parse_bytes(bytes: &[u8], origin: &str) -> Result<Self, GraphError> {
        let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        let mut edges = Vec::with_capacity(bytes.len() / 8);
        let mut rest = bytes;
        let mut idx = 0;
        loop {
            // the usual line, `s,t` and its end, in one pass; anything
            // else (spaces, comments, errors) by the general rules below
            if let Some((e, next)) = plain_line(rest) {
                edges.push(e);
                rest = next;
                idx += 1;
                continue;
            }
            let (line, next) = next_line(rest);
            let line = match line.iter().position(|&b| b == b'#') {
                Some(p) => &line[..p],
                None => line,
            };
            if let Some(e) = parse_line(line).map_err(|message| GraphError::Parse {
                origin: origin.to_string(),
                line: idx + 1,
                message,
            })? {
                edges.push(e);
            }
            idx += 1;
            match next {
                Some(next) => rest = next,
                None => break,
            }
        }
        Ok(EdgeList { edges })
    }

    /// Reads and parses an edge-list file.
    ///
    /// # Errors
    /// [`GraphError::Io`] if the file cannot be read, [`GraphError::Parse`]
    /// for a malformed line (see [`EdgeList::parse_bytes`]).
    pub fn read(path: impl AsRef<Path>) -> Result<Self, GraphError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| GraphError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_bytes(&bytes, &path.display().to_string())
    }

    /// Writes the list in the format above, one `s,t` line per edge, after
    /// the optional comment lines of `header`.
    ///
    /// # Errors
    /// [`GraphError::Io`] if the file cannot be written.
    pub fn write(&self, path: impl AsRef<Path>, header: &[&str]) -> Result<(), GraphError> {
        let path = path.as_ref();
        let io = |source| GraphError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut w = std::io::BufWriter::new(file);
        self.write_to(&mut w, header).map_err(io)?;
        w.flush().map_err(io)
    }

    /// Writes the list to any writer (see [`EdgeList::write`]).
    ///
    /// # Errors
    /// Whatever the writer returns.
    pub fn write_to(&self, w: &mut impl Write, header: &[&str]) -> std::io::Result<()> {
        for h in header {
            for line in h.lines() {
                writeln!(w, "# {line}")?;
            }
        }
        for &(a, b) in &self.edges {
            writeln!(w, "{a},{b}")?;
        }
        Ok(())
    }
}

/// The first line of `bytes`, ended by `\n`, `\r\n` or a lone `\r`, and
/// the text after its end; `None` for that text when the line runs to the
/// end (it is the last: the lines of `"0,1\n"` are `0,1` and an empty one).
fn next_line(bytes: &[u8]) -> (&[u8], Option<&[u8]>) {
    match bytes.iter().position(|&c| c == b'\n' || c == b'\r') {
        Some(p) => {
            let skip = if bytes[p] == b'\r' && bytes.get(p + 1) == Some(&b'\n') {
                2
            } else {
                1
            };
            (&bytes[..p], Some(&bytes[p + skip..]))
        }
        None => (bytes, None),
    }
}

/// A line of exactly `s,t` (decimal ids below `u32::MAX`, no spaces, no
/// comment) with its end (`\n`, `\r\n`, or the end of the text): the edge
/// and the text after the line. `None` for any other line, which the
/// general rules then read (and report, if it is wrong).
#[inline]
fn plain_line(bytes: &[u8]) -> Option<((u32, u32), &[u8])> {
    let (a, k) = plain_id(bytes, 0)?;
    if bytes.get(k) != Some(&b',') {
        return None;
    }
    let (b, k) = plain_id(bytes, k + 1)?;
    match bytes.get(k) {
        Some(b'\n') => Some(((a, b), &bytes[k + 1..])),
        Some(b'\r') if bytes.get(k + 1) == Some(&b'\n') => Some(((a, b), &bytes[k + 2..])),
        // the last line, without an end: the text after it is one empty line
        None => Some(((a, b), &bytes[k..])),
        _ => None,
    }
}

/// The decimal id starting at `bytes[k]` (1 to 10 digits, at most
/// `u32::MAX - 1`) and the position after it.
#[inline]
fn plain_id(bytes: &[u8], mut k: usize) -> Option<(u32, usize)> {
    let start = k;
    let mut v: u64 = 0;
    while let Some(&d) = bytes.get(k) {
        if !d.is_ascii_digit() || k - start == 10 {
            break;
        }
        v = v * 10 + u64::from(d - b'0');
        k += 1;
    }
    let digits = k - start;
    (digits > 0 && v < u64::from(u32::MAX) && bytes.get(k).is_none_or(|d| !d.is_ascii_digit()))
        .then_some((v as u32, k))
}

/// At most 40 characters of `bytes` as text, for messages.
fn cut(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    match s.char_indices().nth(40) {
        Some((i, _)) => format!("{}... ({} bytes)", &s[..i], bytes.len()),
        None => s.into_owned(),
    }
}

fn is_space(b: u8) -> bool {
    b == b' ' || b == b'\t' || b == b'\r'
}

/// Parses one comment-free line: `None` for a blank line.
fn parse_line(line: &[u8]) -> Result<Option<(u32, u32)>, String> {
    let mut pos = 0;
    let skip = |pos: &mut usize| {
        while *pos < line.len() && is_space(line[*pos]) {
            *pos += 1;
        }
    };
    skip(&mut pos);
    if pos == line.len() {
        return Ok(None);
    }
    let a = parse_id(line, &mut pos)?;
    skip(&mut pos);
    if pos < line.len() && line[pos] == b',' {
        pos += 1;
        skip(&mut pos);
    }
    if pos == line.len() {
        return Err(format!("expected two node ids, found one ({a})"));
    }
    let b = parse_id(line, &mut pos)?;
    skip(&mut pos);
    if pos < line.len() {
        return Err(format!(
            "expected two node ids, found more: '{}'",
            cut(line).trim()
        ));
    }
    Ok(Some((a, b)))
}

fn parse_id(line: &[u8], pos: &mut usize) -> Result<u32, String> {
    let start = *pos;
    let mut v: u64 = 0;
    while *pos < line.len() && line[*pos].is_ascii_digit() {
        v = v * 10 + u64::from(line[*pos] - b'0');
        if v > u64::from(u32::MAX - 1) {
            return Err(format!(
                "node id {} is too large (at most {})",
                token(line, start),
                u32::MAX - 1
            ));
        }
        *pos += 1;
    }
    if *pos == start || (*pos < line.len() && !is_space(line[*pos]) && line[*pos] != b',') {
        return Err(format!(
            "expected a non-negative integer node id, found '{}'",
            token(line, start)
        ));
    }
    Ok(v as u32)
}

fn token(line: &[u8], start: usize) -> String {
    let end = line[start..]
        .iter()
        .position(|&b| is_space(b) || b == b',')
        .map_or(line.len(), |p| start + p.max(1));
    cut(&line[start..end])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        EdgeList::parse(text, "f.csv").unwrap_err().to_string()
    }

    #[test]
    fn accepts_separators_comments_and_blank_lines() {
        let l = EdgeList::parse("# header\n\n0,1\n 2 3 \n4, 5 # tail\r\n6\t,7\n\n", "x").unwrap();
        assert_eq!(l.edges, vec![(0, 1), (2, 3), (4, 5), (6, 7)]);
        assert_eq!(l.max_id(), Some(7));
    }

    #[test]
    fn reports_line_and_problem() {
        assert_eq!(
            err("0,1\n\n3\n"),
            "f.csv:3: expected two node ids, found one (3)"
        );
        assert_eq!(
            err("0,1,2\n"),
            "f.csv:1: expected two node ids, found more: '0,1,2'"
        );
        assert_eq!(
            err("-1,2\n"),
            "f.csv:1: expected a non-negative integer node id, found '-1'"
        );
        assert_eq!(
            err("1.5,2\n"),
            "f.csv:1: expected a non-negative integer node id, found '1.5'"
        );
        assert_eq!(
            err("1,,2\n"),
            "f.csv:1: expected a non-negative integer node id, found ','"
        );
        assert!(err("1,99999999999\n").starts_with("f.csv:1: node id 99999999999 is too large"));
    }

    #[test]
    fn reads_every_line_ending_a_bom_and_latin1_comments() {
        let bytes = |b: &[u8]| EdgeList::parse_bytes(b, "f.csv");
        // CR only, CRLF, LF: the same edges, and line numbers count lines
        for text in [
            &b"0,1\r1,2\r\r2,3"[..],
            b"0,1\r\n1,2\r\n\r\n2,3",
            b"0,1\n1,2\n\n2,3",
        ] {
            assert_eq!(bytes(text).unwrap().edges, vec![(0, 1), (1, 2), (2, 3)]);
        }
        let e = bytes(b"0,1\r\n\r\nx,2\r\n").unwrap_err().to_string();
        assert!(e.starts_with("f.csv:3:"), "{e}");
        let e = bytes(b"0,1\r\rx,2\r").unwrap_err().to_string();
        assert!(e.starts_with("f.csv:3:"), "{e}");
        // a byte-order mark is skipped
        assert_eq!(bytes(b"\xEF\xBB\xBF0,1\n").unwrap().edges, vec![(0, 1)]);
        // a Latin-1 byte in a comment is harmless; in data, named by line
        assert_eq!(bytes(b"# caf\xE9\n0,1\n").unwrap().edges, vec![(0, 1)]);
        let e = bytes(b"0,1\n1,\xE9\n").unwrap_err().to_string();
        assert!(
            e.starts_with("f.csv:2: expected a non-negative integer"),
            "{e}"
        );
    }

    #[test]
    fn a_huge_token_is_cut_in_the_message() {
        let line = format!("0,{}\n", "x".repeat(1 << 20));
        let e = err(&line);
        assert!(e.len() < 200 && e.contains("bytes)"), "{}", e.len());
        let line = format!("0,1,{}\n", "é".repeat(1 << 20));
        assert!(err(&line).len() < 250);
    }

    #[test]
    fn round_trips_through_writer() {
        let l = EdgeList {
            edges: vec![(0, 1), (5, 2)],
        };
        let mut buf = Vec::new();
        l.write_to(&mut buf, &["made by a test"]).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert_eq!(text, "# made by a test\n0,1\n5,2\n");
        assert_eq!(EdgeList::parse(&text, "x").unwrap(), l);
    }

    #[test]
    fn missing_file_is_an_io_error() {
        let e = EdgeList::read("/nonexistent/dir/file.csv").unwrap_err();
        assert!(matches!(e, GraphError::Io { .. }), "{e}");
    }
}
