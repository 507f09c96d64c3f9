//! Reading LLM answers, which are untrusted text: the policy accepts a single digit 0..4, the
//! scorer a number clipped to 0..10. Anything else is a fallback (IDLE, score 0), exactly as
//! the authors did, and is reported as such so runs can count it. qwen3-style `<think>` blocks
//! are stripped first. No input makes these functions panic.

/// A parsed answer, or the fallback with the reason.
#[derive(Debug, Clone, PartialEq)]
pub enum Parsed<T> {
    Ok(T),
    Fallback { value: T, reason: String },
}

impl<T: Copy> Parsed<T> {
    pub fn value(&self) -> T {
        match self {
            Parsed::Ok(v) | Parsed::Fallback { value: v, .. } => *v,
        }
    }

    pub fn is_fallback(&self) -> bool {
        matches!(self, Parsed::Fallback { .. })
    }
}

/// Answers longer than this are not searched (a runaway generation is a fallback).
pub const MAX_ANSWER_CHARS: usize = 4096;

/// Removes `<think>...</think>` blocks (and an unterminated trailing one).
pub fn strip_think(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    loop {
        match rest.find("<think>") {
            None => {
                out.push_str(rest);
                break;
            }
            Some(i) => {
                out.push_str(&rest[..i]);
                match rest[i..].find("</think>") {
                    Some(j) => rest = &rest[i + j + "</think>".len()..],
                    None => break,
                }
            }
        }
    }
    out
}

fn short(text: &str) -> String {
    let t: String = text.chars().take(60).collect();
    if text.chars().count() > 60 {
        format!("{t:?}...")
    } else {
        format!("{t:?}")
    }
}

/// Reads an answer with `read` after the checks every reading shares: a runaway answer is a
/// fallback, `<think>` blocks are stripped; `read`'s error is the fallback's reason.
fn read_answer<T>(
    text: &str,
    fallback: T,
    read: impl FnOnce(&str) -> Result<T, String>,
) -> Parsed<T> {
    let n = text.chars().count();
    let result = if n > MAX_ANSWER_CHARS {
        Err(format!("answer of {n} characters"))
    } else {
        read(&strip_think(text))
    };
    match result {
        Ok(v) => Parsed::Ok(v),
        Err(reason) => Parsed::Fallback {
            value: fallback,
            reason,
        },
    }
}

/// The policy's answer: exactly one digit 0..4 (surrounding whitespace and a trailing period
/// allowed); else IDLE (1).
pub fn parse_action(text: &str) -> Parsed<usize> {
    read_answer(text, 1, |t| {
        let t = t.trim().trim_end_matches('.').trim();
        match t.as_bytes() {
            [d @ b'0'..=b'4'] => Ok(usize::from(d - b'0')),
            _ => Err(format!("not a single digit 0-4: {}", short(t))),
        }
    })
}

/// The scorer's answer: the first number in the text ("8", "7.5", "Score: 8", "10/10"),
/// clipped to 0..10; else 0.
pub fn parse_score(text: &str) -> Parsed<f64> {
    read_answer(text, 0.0, first_number)
}

fn first_number(t: &str) -> Result<f64, String> {
    let bytes = t.as_bytes();
    let Some(start) = bytes.iter().position(u8::is_ascii_digit) else {
        return Err(format!("no number in {}", short(t.trim())));
    };
    let mut end = start;
    let mut seen_dot = false;
    while end < bytes.len() {
        match bytes[end] {
            b'0'..=b'9' => end += 1,
            b'.' if !seen_dot && bytes.get(end + 1).is_some_and(u8::is_ascii_digit) => {
                seen_dot = true;
                end += 1;
            }
            _ => break,
        }
    }
    match t[start..end].parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v.clamp(0.0, 10.0)),
        _ => Err(format!("unreadable number in {}", short(t.trim()))),
    }
}

/// Python's `float()` of an already stripped string: an optional sign, digits with single
/// underscores between them, a fraction, an exponent, or inf / infinity / nan.
fn python_float(t: &str) -> Option<f64> {
    let body = t.strip_prefix(['+', '-']).unwrap_or(t);
    let lower = body.to_ascii_lowercase();
    match lower.as_str() {
        "nan" => return Some(f64::NAN),
        "inf" | "infinity" if t.starts_with('-') => return Some(f64::NEG_INFINITY),
        "inf" | "infinity" => return Some(f64::INFINITY),
        _ => {}
    }
    let b = body.as_bytes();
    let digit = |i: usize| b.get(i).is_some_and(u8::is_ascii_digit);
    let mut clean = String::with_capacity(t.len());
    if t.starts_with('-') {
        clean.push('-');
    }
    let mut seen_digit = false;
    for (i, &c) in b.iter().enumerate() {
        match c {
            b'0'..=b'9' => {
                seen_digit = true;
                clean.push(c as char);
            }
            b'_' if i > 0 && digit(i - 1) && digit(i + 1) => {}
            b'.' | b'e' | b'E' | b'+' | b'-' => clean.push(c as char),
            _ => return None,
        }
    }
    if !seen_digit {
        return None;
    }
    clean.parse::<f64>().ok()
}

/// The authors' score reading: the whole answer, stripped, as one float (Python's `float()`),
/// clipped to 0..10; anything else is 0. A NaN is also 0 here (in Python it would have
/// passed the clipping and poisoned the reward).
pub fn parse_score_paper(text: &str) -> Parsed<f64> {
    read_answer(text, 0.0, |t| {
        let t = t.trim();
        match python_float(t) {
            Some(v) if !v.is_nan() => Ok(v.clamp(0.0, 10.0)),
            _ => Err(format!("not one number: {}", short(t))),
        }
    })
}

/// The authors' action reading: the whole answer, stripped, as one integer (Python's
/// `int()`: a sign, leading zeros and underscores allowed) in 0..4; else IDLE (1).
pub fn parse_action_paper(text: &str) -> Parsed<usize> {
    read_answer(text, 1, python_action)
}

fn python_action(t: &str) -> Result<usize, String> {
    let t = t.trim();
    let body = t.strip_prefix(['+', '-']).unwrap_or(t);
    let b = body.as_bytes();
    let well_formed = !b.is_empty()
        && b.first().is_some_and(u8::is_ascii_digit)
        && b.last().is_some_and(u8::is_ascii_digit)
        && b.iter().all(|c| c.is_ascii_digit() || *c == b'_')
        && !body.contains("__");
    let value = well_formed
        .then(|| body.replace('_', "").trim_start_matches('0').to_owned())
        .map(|d| if d.is_empty() { "0".to_owned() } else { d });
    match value.as_deref() {
        Some(d @ ("0" | "1" | "2" | "3" | "4")) if !(t.starts_with('-') && d != "0") => {
            Ok(usize::from(d.as_bytes()[0] - b'0'))
        }
        _ => Err(format!("not an integer 0-4: {}", short(t))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores() {
        assert_eq!(parse_score("10"), Parsed::Ok(10.0));
        assert_eq!(parse_score("7.5"), Parsed::Ok(7.5));
        assert_eq!(parse_score("Score: 8"), Parsed::Ok(8.0));
        assert_eq!(parse_score(" 9/10 "), Parsed::Ok(9.0));
        assert_eq!(parse_score("42"), Parsed::Ok(10.0), "clipped");
        assert_eq!(parse_score("<think>maybe 3</think>6"), Parsed::Ok(6.0));
        assert_eq!(parse_score("8."), Parsed::Ok(8.0));
        assert!(parse_score("").is_fallback());
        assert_eq!(parse_score("").value(), 0.0);
        assert!(parse_score("excellent").is_fallback());
        assert!(parse_score(&"9".repeat(10_000)).is_fallback());
        let long = format!("{}5", "x".repeat(4000));
        assert_eq!(parse_score(&long), Parsed::Ok(5.0));
        assert_eq!(
            parse_score("99999999999999999999999999999999"),
            Parsed::Ok(10.0)
        );
    }

    #[test]
    fn actions() {
        assert_eq!(parse_action("3"), Parsed::Ok(3));
        assert_eq!(parse_action(" 0.\n"), Parsed::Ok(0));
        assert_eq!(parse_action("<think>\nhmm\n</think>\n\n4"), Parsed::Ok(4));
        for bad in ["", "5", "12", "Action: 3", "three", "<think>unfinished"] {
            let p = parse_action(bad);
            assert!(p.is_fallback(), "{bad:?}");
            assert_eq!(p.value(), 1, "falls back to IDLE");
        }
        assert!(parse_action(&"1".repeat(100_000)).is_fallback());
    }

    #[test]
    fn the_authors_readings() {
        for (text, v) in [
            ("8", 8.0),
            (" 7.5\n", 7.5),
            ("1e1", 10.0),
            ("+3", 3.0),
            ("-2", 0.0),
            ("1_0", 10.0),
            ("inf", 10.0),
            ("42", 10.0),
            (".5", 0.5),
        ] {
            assert_eq!(parse_score_paper(text), Parsed::Ok(v), "{text:?}");
        }
        for bad in [
            "Score: 8", "8/10", "8.", "", "nan", "eight", "1__0", "8 points",
        ] {
            let p = parse_score_paper(bad);
            // Python's float() takes "8." too.
            if bad == "8." {
                assert_eq!(p, Parsed::Ok(8.0));
                continue;
            }
            assert!(p.is_fallback(), "{bad:?}");
            assert_eq!(p.value(), 0.0);
        }
        for (text, a) in [("3", 3), (" 0 ", 0), ("+4", 4), ("03", 3), ("-0", 0)] {
            assert_eq!(parse_action_paper(text), Parsed::Ok(a), "{text:?}");
        }
        for bad in ["3.", "5", "-1", "Action: 3", "3 4", "", "1_", "three"] {
            assert_eq!(parse_action_paper(bad).value(), 1, "{bad:?}");
            assert!(parse_action_paper(bad).is_fallback(), "{bad:?}");
        }
        // Lenient reading accepts what the authors' did not.
        assert_eq!(parse_score("Score: 8"), Parsed::Ok(8.0));
    }

    #[test]
    fn think_blocks() {
        assert_eq!(strip_think("a<think>b</think>c<think>d</think>e"), "ace");
        assert_eq!(strip_think("a<think>never closed"), "a");
        assert_eq!(strip_think("plain"), "plain");
    }
}
