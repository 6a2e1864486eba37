//! The ranges of the numeric options, checked when the command line is
//! parsed (exit code 2, before anything is read, allocated or written).
//! Every value is finite; the bounds are in each option's `--help`.

/// A number, finite. The offending text is cut to 40 characters.
fn number(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number: '{}'", cut(s)))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be finite, got {}", cut(s)))
    }
}

/// At most 40 characters of `s` (on a character boundary), for messages.
pub fn cut(s: &str) -> String {
    match s.char_indices().nth(40) {
        Some((i, _)) => format!("{}... ({} bytes)", &s[..i], s.len()),
        None => s.to_string(),
    }
}

/// A finite number `> 0`.
pub fn positive(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be positive, got {v}"))
    }
}

/// A finite number in `[1, 1e8]` (the observer gain theta; Theorem 1's
/// search ends at 1e8).
pub fn theta(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if (1.0..=1e8).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be in [1, 1e8], got {v}"))
    }
}

/// A finite number in `(0, 1e30]` (the consensus weight gamma).
pub fn gamma(s: &str) -> Result<f64, String> {
    let v = positive(s)?;
    if v <= 1e30 {
        Ok(v)
    } else {
        Err(format!("must be at most 1e30, got {v:e}"))
    }
}

/// A finite horizon or level in `(0, 1e9]`.
pub fn bounded_positive(s: &str) -> Result<f64, String> {
    let v = positive(s)?;
    if v <= 1e9 {
        Ok(v)
    } else {
        Err(format!("must be at most 1e9, got {v:e}"))
    }
}

/// A tolerance in `(0, 1)`.
pub fn tolerance(s: &str) -> Result<f64, String> {
    let v = positive(s)?;
    if v < 1.0 {
        Ok(v)
    } else {
        Err(format!("must be below 1, got {v}"))
    }
}

/// A fraction in `[0, 1]`.
pub fn fraction(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be in [0, 1], got {v}"))
    }
}

/// A sample count in `[2, 10^7]` (each sample is a row of every output).
pub fn samples(s: &str) -> Result<usize, String> {
    let v: u64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a whole number: '{}'", cut(s)))?;
    if (2..=10_000_000).contains(&v) {
        Ok(v as usize)
    } else {
        Err(format!("must be in [2, 10000000], got {v}"))
    }
}

/// A node count in `[1, 10^7]`.
pub fn nodes(s: &str) -> Result<usize, String> {
    let v: u64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a whole number: '{}'", cut(s)))?;
    if (1..=10_000_000).contains(&v) {
        Ok(v as usize)
    } else {
        Err(format!("must be in [1, 10000000], got {v}"))
    }
}

/// A state dimension in `[1, 1000]`.
pub fn dimension(s: &str) -> Result<usize, String> {
    let v: u64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a whole number: '{}'", cut(s)))?;
    if (1..=1000).contains(&v) {
        Ok(v as usize)
    } else {
        Err(format!("must be in [1, 1000], got {v}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_refuse_what_they_should() {
        for bad in ["inf", "-inf", "nan", "NaN", "0", "-1", "1e309", "x"] {
            assert!(positive(bad).is_err(), "{bad}");
        }
        assert_eq!(positive("2.5"), Ok(2.5));
        assert!(theta("0.5").is_err() && theta("1e9").is_err() && theta("1").is_ok());
        assert!(gamma("1e308").is_err() && gamma("1e4").is_ok());
        assert!(tolerance("1").is_err() && tolerance("1e-8").is_ok());
        assert!(fraction("1.01").is_err() && fraction("0").is_ok() && fraction("1").is_ok());
        assert!(samples("18446744073709551615").is_err() && samples("1").is_err());
        assert!(samples("1000000000000").is_err() && samples("201") == Ok(201));
        assert!(nodes("4294967295").is_err() && nodes("0").is_err() && nodes("47") == Ok(47));
        assert!(dimension("18446744073709551615").is_err() && dimension("2") == Ok(2));
        // a long token is cut on a character boundary
        let long = "é".repeat(100_000);
        let m = positive(&long).unwrap_err();
        assert!(m.len() < 200, "{}", m.len());
    }

    proptest::proptest! {
        /// Any text: a value in range or a short message, never a panic.
        #[test]
        fn any_text_is_answered(s in "\\PC{0,80}|[-+0-9.eEinfa]{0,30}") {
            let answers = [
                positive(&s).map(|v| v > 0.0 && v.is_finite()),
                theta(&s).map(|v| (1.0..=1e8).contains(&v)),
                gamma(&s).map(|v| v > 0.0 && v <= 1e30),
                tolerance(&s).map(|v| v > 0.0 && v < 1.0),
                fraction(&s).map(|v| (0.0..=1.0).contains(&v)),
            ];
            for a in answers {
                match a {
                    Ok(in_range) => proptest::prop_assert!(in_range),
                    Err(m) => proptest::prop_assert!(m.len() < 200),
                }
            }
            for a in [samples(&s), nodes(&s), dimension(&s)] {
                if let Err(m) = a {
                    proptest::prop_assert!(m.len() < 200);
                }
            }
        }
    }
}
