//! How much memory this process may still take, checked before each large allocation (a
//! volume's voxels, a frame's pixels, stored gradients), so that a job that cannot fit
//! stops with an error saying how much it needs and how much there is, instead of being
//! killed or aborting half way.
//!
//! The bound is the least of: the machine's available memory (`MemAvailable` of
//! `/proc/meminfo`), what the cgroup still allows (v2 `memory.max - memory.current`, or
//! v1's limit and usage), the address-space limit (`ulimit -v`) less what the process has
//! mapped, and `--memory-limit` (or `VOLBATCH_MEMORY_LIMIT`: bytes, or with a K, M, G or T
//! suffix) when set. A volume larger than half of that bound is read lazily by bricks where
//! its file allows it (`volume::paged`), with a brick cache sized from [`rss`] and the bound.

/// The environment variable that caps the memory a job may take.
pub const ENV: &str = "VOLBATCH_MEMORY_LIMIT";

/// Checks that `bytes` more can be allocated for `what`; the error says both figures.
pub fn check(bytes: u128, what: &str) -> Result<(), String> {
    match available() {
        Some((have, source)) if bytes > have as u128 => Err(format!(
            "{what} needs {} of memory, and {source} leaves {}",
            human(bytes),
            human(have as u128)
        )),
        _ => Ok(()),
    }
}

/// Bytes the process can still allocate and what limits it, when anything is known.
pub fn available() -> Option<(u64, &'static str)> {
    let mut best: Option<(u64, &'static str)> = None;
    let mut take = |bytes: Option<u64>, source: &'static str| {
        if let Some(b) = bytes {
            if best.is_none_or(|(have, _)| b < have) {
                best = Some((b, source));
            }
        }
    };
    take(meminfo_available(), "the machine (MemAvailable)");
    take(cgroup_available(), "the cgroup's memory limit");
    take(
        address_space_available(),
        "the address-space limit (ulimit -v)",
    );
    take(
        env_limit(),
        if FLAG_LIMIT.get().is_some() {
            "--memory-limit"
        } else {
            "VOLBATCH_MEMORY_LIMIT"
        },
    );
    best
}

/// The limit `--memory-limit` set for this process (it takes the place of the variable's).
static FLAG_LIMIT: std::sync::OnceLock<u64> = std::sync::OnceLock::new();

/// Sets this process's limit from `--memory-limit SIZE` (once; later calls are ignored).
pub fn set_limit(size: &str) -> Result<(), String> {
    let bytes = parse_size(size).ok_or_else(|| {
        format!("--memory-limit {size}: give bytes, or a number with K, M, G or T (e.g. 8G)")
    })?;
    let _ = FLAG_LIMIT.set(bytes);
    Ok(())
}

/// `--memory-limit`, else `VOLBATCH_MEMORY_LIMIT`, in bytes (None when unset or not a size).
fn env_limit() -> Option<u64> {
    if let Some(&b) = FLAG_LIMIT.get() {
        return Some(b);
    }
    parse_size(&std::env::var(ENV).ok()?)
}

/// A `/proc/self/status` figure in bytes (`key` with its colon, e.g. `VmRSS:`).
pub fn status(key: &str) -> Option<u64> {
    proc_kib(&std::fs::read_to_string("/proc/self/status").ok()?, key)
}

/// The process's resident memory now (`VmRSS`), when /proc tells it.
pub fn rss() -> Option<u64> {
    status("VmRSS:")
}

/// The most resident memory the process has had (`VmHWM`), when /proc tells it.
pub fn peak_rss() -> Option<u64> {
    status("VmHWM:")
}

/// Checks `VOLBATCH_MEMORY_LIMIT`: a value that is not a size is an error.
pub fn check_env() -> Result<(), String> {
    match std::env::var(ENV) {
        Ok(v) if parse_size(&v).is_none() => Err(format!(
            "{ENV}={v}: give bytes, or a number with K, M, G or T (e.g. 8G)"
        )),
        _ => Ok(()),
    }
}

/// `123`, `64K`, `512M`, `8G`, `1.5T` (powers of 1024) in bytes.
fn parse_size(s: &str) -> Option<u64> {
    let s = s.trim();
    let (number, unit) = match s.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((at, _)) => (&s[..at], s[at..].trim_end_matches(['b', 'B', 'i'])),
        None => (s, ""),
    };
    let scale: f64 = match unit.to_ascii_uppercase().as_str() {
        "" => 1.0,
        "K" => 1024.0,
        "M" => 1024f64.powi(2),
        "G" => 1024f64.powi(3),
        "T" => 1024f64.powi(4),
        _ => return None,
    };
    let v: f64 = number.trim().parse().ok()?;
    (v.is_finite() && v >= 0.0).then(|| (v * scale).min(u64::MAX as f64) as u64)
}

/// A byte count as people read it: `1.5 GiB`.
pub fn human(bytes: u128) -> String {
    let units = ["bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} bytes")
    } else {
        format!("{v:.1} {}", units[u])
    }
}

/// A `Key:   123 kB` line's value in bytes, from a /proc file's text.
fn proc_kib(text: &str, key: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(key))?;
    let kib: u64 = line[key.len()..]
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    kib.checked_mul(1024)
}

fn meminfo_available() -> Option<u64> {
    proc_kib(
        &std::fs::read_to_string("/proc/meminfo").ok()?,
        "MemAvailable:",
    )
}

fn read_u64(path: &str) -> Option<u64> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

/// What the process's cgroup still allows (None when it sets no limit).
fn cgroup_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    for line in text.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, controllers, path) = (parts.next()?, parts.next()?, parts.next()?);
        if controllers.is_empty() {
            // cgroup v2: "0::/path".
            let dir = format!("/sys/fs/cgroup{path}");
            let max = std::fs::read_to_string(format!("{dir}/memory.max")).ok()?;
            let max: u64 = max.trim().parse().ok()?;
            let used = read_u64(&format!("{dir}/memory.current")).unwrap_or(0);
            return Some(max.saturating_sub(used));
        }
        if controllers.split(',').any(|c| c == "memory") {
            let dir = format!("/sys/fs/cgroup/memory{path}");
            let limit = read_u64(&format!("{dir}/memory.limit_in_bytes"))
                .or_else(|| read_u64("/sys/fs/cgroup/memory/memory.limit_in_bytes"))?;
            // v1 reports "no limit" as a huge number.
            if limit >= 1 << 60 {
                return None;
            }
            let used = read_u64(&format!("{dir}/memory.usage_in_bytes")).unwrap_or(0);
            return Some(limit.saturating_sub(used));
        }
    }
    None
}

/// The address-space limit less what the process has mapped (None when unlimited).
fn address_space_available() -> Option<u64> {
    let limits = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = limits
        .lines()
        .find(|l| l.starts_with("Max address space"))?;
    let soft = line["Max address space".len()..]
        .split_whitespace()
        .next()?;
    let limit: u64 = soft.parse().ok()?;
    let mapped = status("VmSize:")?;
    Some(limit.saturating_sub(mapped))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_size("123"), Some(123));
        assert_eq!(parse_size("64K"), Some(64 << 10));
        assert_eq!(parse_size("8G"), Some(8 << 30));
        assert_eq!(parse_size("8GiB"), Some(8 << 30));
        assert_eq!(parse_size("1.5t"), Some(3 << 39));
        assert_eq!(parse_size("lots"), None);
        assert_eq!(parse_size("-1G"), None);
        assert_eq!(human(512), "512 bytes");
        assert_eq!(human(3 << 29), "1.5 GiB");
    }

    #[test]
    fn proc_lines_are_read_in_kib() {
        let text = "MemTotal:       24000000 kB\nMemAvailable:   1234 kB\n";
        assert_eq!(proc_kib(text, "MemAvailable:"), Some(1234 * 1024));
        assert_eq!(proc_kib(text, "Missing:"), None);
    }

    #[test]
    fn this_machine_reports_its_memory_and_refuses_what_cannot_fit() {
        let (have, _) = available().expect("/proc/meminfo is readable on Linux");
        assert!(have > 0);
        assert!(check(1, "one byte").is_ok());
        let e = check(u128::from(u64::MAX) * 2, "a 32 EiB volume").unwrap_err();
        assert!(
            e.starts_with("a 32 EiB volume needs 32.0 EiB of memory"),
            "{e}"
        );
    }
}
