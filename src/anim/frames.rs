//! Frame strings (Deadline / OpenJD style): which frames a scene or a farm task renders.

/// Numbers as runs, in their order (`0-3, 7, 9-12`); after `most` runs, `, ...`.
pub fn runs(numbers: &[i64], most: usize) -> String {
    let mut runs: Vec<(i64, i64)> = Vec::new();
    for &n in numbers {
        match runs.last_mut() {
            Some((_, end)) if *end + 1 == n => *end = n,
            _ => runs.push((n, n)),
        }
    }
    let shown: Vec<String> = runs
        .iter()
        .take(most)
        .map(|&(a, b)| {
            if a == b {
                a.to_string()
            } else {
                format!("{a}-{b}")
            }
        })
        .collect();
    let more = if runs.len() > most { ", ..." } else { "" };
    format!("{}{more}", shown.join(", "))
}

/// Parses a frame string: comma-separated items, each `N`, `A-B`, `A-BxS` or `A-B:S`
/// (every S-th frame from A to B inclusive; B < A counts down). Duplicates are dropped,
/// keeping the first occurrence.
pub fn parse_frames(s: &str) -> Result<Vec<i64>, String> {
    let mut frames = Vec::new();
    let mut seen = std::collections::HashSet::new();
    if s.trim().is_empty() {
        return Err("the frame list is empty".to_string());
    }
    for item in s.split(',') {
        let item = item.trim();
        let bad = |why: &str| {
            format!("bad frame item `{item}`: {why} (write e.g. `1-100`, `1-100x5`, `1,5,10-20`, `0-99:2`)")
        };
        let (range, step) = match item.find(['x', ':']) {
            Some(at) => (&item[..at], Some(&item[at + 1..])),
            None => (item, None),
        };
        let (first, last) = split_range(range).ok_or_else(|| bad("not a number or range"))?;
        let step: i64 = match step {
            None => 1,
            Some(st) => st
                .trim()
                .parse()
                .map_err(|_| bad("the step is not a whole number"))?,
        };
        if step <= 0 {
            return Err(bad("the step must be positive"));
        }
        if step != 1 && first == last && !range.contains('-') {
            return Err(bad("a step needs a range"));
        }
        let count = (last - first).unsigned_abs() / step as u64 + 1;
        if count > 10_000_000 {
            return Err(bad("more than 10 million frames"));
        }
        let dir = if last >= first { 1 } else { -1 };
        for n in 0..count as i64 {
            let f = first + dir * n * step;
            if seen.insert(f) {
                frames.push(f);
            }
        }
    }
    Ok(frames)
}

/// `A` or `A-B` with optionally negative numbers (`-5--1`).
fn split_range(s: &str) -> Option<(i64, i64)> {
    let s = s.trim();
    let body_start = usize::from(s.starts_with('-'));
    match s[body_start..].find('-') {
        None => s.parse().ok().map(|a| (a, a)),
        Some(at) => {
            let at = at + body_start;
            Some((
                s[..at].trim().parse().ok()?,
                s[at + 1..].trim().parse().ok()?,
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_strings() {
        assert_eq!(parse_frames("1-5").unwrap(), vec![1, 2, 3, 4, 5]);
        assert_eq!(parse_frames("1-10x5").unwrap(), vec![1, 6]);
        assert_eq!(parse_frames("0-9:3").unwrap(), vec![0, 3, 6, 9]);
        assert_eq!(parse_frames("1,5,10-12").unwrap(), vec![1, 5, 10, 11, 12]);
        assert_eq!(parse_frames("3-1").unwrap(), vec![3, 2, 1]);
        assert_eq!(parse_frames("-2-0").unwrap(), vec![-2, -1, 0]);
        assert_eq!(parse_frames("1-3,2-4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(parse_frames(" 7 ").unwrap(), vec![7]);
        for bad in ["", "a", "1-", "1-5x0", "1-5x-2", "1-5xq", "1,,2", "5x2"] {
            assert!(parse_frames(bad).is_err(), "{bad:?} should be rejected");
        }
    }

    #[test]
    fn frame_string_errors_say_what_to_write() {
        let e = parse_frames("1-5x0").unwrap_err();
        assert!(
            e.contains("bad frame item `1-5x0`: the step must be positive"),
            "{e}"
        );
        assert!(parse_frames("").unwrap_err().contains("empty"));
        assert!(parse_frames("5x2")
            .unwrap_err()
            .contains("a step needs a range"));
        assert!(parse_frames("0-99999999")
            .unwrap_err()
            .contains("10 million"));
    }
}
