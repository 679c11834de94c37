//! Corpus replay with mutations, for every reader: the committed inputs (`tests/fixtures/vtk`,
//! `tests/fixtures/vdb` with its crashers in `bad/` and `fuzz/`, `scenes/`, and the past
//! crashers of the other readers in `tests/fixtures/fuzz/`) and seeded mutations of them
//! (bit flips, extreme numbers in headers, boundary values in 4- and 8-byte words,
//! truncation, removed or copied byte runs) are read by the real binary under an
//! address-space limit. Each must end in success or a clean error: exit 0, 2 or 3 with
//! `volbatch: error:` naming the file, never a signal, never a hang. A reader with an
//! in-process check (the .vdb validator) runs it on every case too, and the binary on the
//! corpus, on every accepted mutation and on one rejected mutation in 16.
//!
//! CI runs a bounded number of cases with a fixed seed. A longer run by hand (failing
//! inputs are kept under `target/fuzz-findings/<reader>/`; commit them to the reader's
//! fixtures so that every later run replays them):
//!
//! ```sh
//! VOLBATCH_FUZZ_CASES=20000 VOLBATCH_FUZZ_SECONDS=3600 VOLBATCH_FUZZ_SEED=$RANDOM \
//!   VOLBATCH_FUZZ_READERS=vtk,vti,pvti,scene,vdb cargo test --release --test suite fuzz -- --nocapture
//! ```

use crate::common::{repo, scratch};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The address space a case may use: big enough for every valid fixture, far below what a
/// lying header would ask for.
const ADDRESS_SPACE: u64 = 2 << 30;

/// A case that runs longer than this counts as a hang.
const CASE_TIMEOUT: Duration = Duration::from_secs(30);

/// xorshift64*: the mutations of one seed are the same on every machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Numbers a lying text header might hold.
const HEADER_NUMBERS: &[&str] = &[
    "0",
    "-1",
    "4294967297",
    "18446744073709551615",
    "2147483648",
    "1e308",
    "-1e308",
    "5e-324",
    "nan",
    "inf",
    "99999999999",
    "65536",
];

/// Values a lying binary size or count might hold.
const WORDS: [i64; 12] = [
    0,
    -1,
    1,
    -4096,
    0x7fff_ffff,
    -0x8000_0000,
    0x4000_0000,
    0xffff_fff0,
    1 << 40,
    i64::MAX,
    i64::MIN,
    16,
];

/// One mutation of `input`.
fn mutate(input: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = input.to_vec();
    if b.is_empty() {
        return b"\xff".to_vec();
    }
    let n = b.len();
    match rng.below(9) {
        // A few bits flipped anywhere.
        0 | 1 => {
            for _ in 0..1 + rng.below(6) {
                let at = rng.below(n);
                b[at] ^= 1 << rng.below(8);
            }
        }
        // A number in the first 4 KiB (headers, XML attributes) made extreme.
        2 => {
            let runs = number_runs(&b[..n.min(4096)]);
            if let Some(&(from, to)) = runs.get(rng.below(runs.len())) {
                let with = HEADER_NUMBERS[rng.below(HEADER_NUMBERS.len())].as_bytes();
                b.splice(from..to, with.iter().copied());
            }
        }
        // An aligned 4- or 8-byte word set to a boundary value (binary sizes and counts).
        3 | 4 => {
            let v = WORDS[rng.below(WORDS.len())];
            let width = if rng.below(2) == 0 { 4 } else { 8 };
            let at = rng.below(n.saturating_sub(width)) & !3;
            if at + width <= n {
                let bytes = v.to_le_bytes();
                let bytes = if width == 4 {
                    &(v as i32).to_le_bytes()[..]
                } else {
                    &bytes[..]
                };
                b[at..at + width].copy_from_slice(bytes);
            }
        }
        5 => b.truncate(rng.below(n)),
        // A run of bytes removed.
        6 => {
            let from = rng.below(n);
            let to = (from + 1 + rng.below(64)).min(n);
            b.drain(from..to);
        }
        // A run of bytes copied over another.
        7 => {
            let (from, to) = (rng.below(n), rng.below(n));
            let len = (1 + rng.below(64)).min(n - from).min(n - to);
            let span = b[from..from + len].to_vec();
            b[to..to + len].copy_from_slice(&span);
        }
        _ => {
            let at = rng.below(n);
            b[at] = rng.below(256) as u8;
        }
    }
    b
}

/// The byte ranges of decimal numbers in `text`.
fn number_runs(text: &[u8]) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut i = 0;
    while i < text.len() {
        if text[i].is_ascii_digit() {
            let from = i;
            while i < text.len() && (text[i].is_ascii_digit() || b".eE+-".contains(&text[i])) {
                i += 1;
            }
            runs.push((from, i));
        }
        i += 1;
    }
    runs
}

/// An in-process check of an input: `Ok` when it is accepted; it must never panic.
type Check = fn(&[u8]) -> Result<(), String>;

/// A reader under fuzz.
struct FuzzTarget {
    name: &'static str,
    extension: &'static str,
    corpus: Vec<PathBuf>,
    check: Option<Check>,
    /// The command line (after `volbatch`) that reads `input`, writing into `out_dir`.
    cli: fn(input: &Path, out_dir: &Path) -> Vec<String>,
    /// Where the case file goes (scenes sit among the scenes, so that their paths resolve).
    case_dir: Option<PathBuf>,
    /// Error text that means the input got past a check it should not have.
    suspicious: &'static [&'static str],
}

/// What a fuzz run found.
#[derive(Default, Debug)]
struct FuzzReport {
    cases: usize,
    accepted: usize,
    cli_runs: usize,
    failures: Vec<String>,
}

/// The files under `dir` (recursively) ending in `.extension`, sorted.
fn files(dir: &Path, extension: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(files(&p, extension));
        } else if p.extension().is_some_and(|x| x == extension) {
            out.push(p);
        }
    }
    out.sort();
    out
}

fn targets() -> Vec<FuzzTarget> {
    let fx = repo().join("tests/fixtures");
    let with_crashers = |dir: &str, ext: &str| {
        let mut c = files(&fx.join(dir), ext);
        c.extend(files(&fx.join("fuzz"), ext));
        c
    };
    let info = |input: &Path, _: &Path| vec!["info".into(), input.display().to_string()];
    #[cfg_attr(not(feature = "openvdb"), allow(unused_mut))]
    let mut t = vec![
        FuzzTarget {
            name: "vtk",
            extension: "vtk",
            corpus: with_crashers("vtk", "vtk"),
            check: None,
            cli: info,
            case_dir: None,
            suspicious: &[],
        },
        FuzzTarget {
            name: "vti",
            extension: "vti",
            corpus: with_crashers("vtk", "vti"),
            check: None,
            cli: info,
            case_dir: None,
            suspicious: &[],
        },
        FuzzTarget {
            name: "pvti",
            extension: "pvti",
            corpus: files(&fx.join("vtk"), "pvti"),
            check: None,
            cli: info,
            // Beside the piece files its `Source`s name.
            case_dir: Some(fx.join("vtk")),
            suspicious: &[],
        },
        FuzzTarget {
            name: "scene",
            extension: "toml",
            corpus: files(&repo().join("scenes"), "toml")
                .into_iter()
                .filter(|p| !p.display().to_string().contains("iron"))
                .chain(files(&fx.join("fuzz"), "toml"))
                .collect(),
            check: None,
            cli: |input, _| {
                let input = input.display().to_string();
                ["render", &input, "--dry-run", "--frames", "0"]
                    .map(String::from)
                    .to_vec()
            },
            case_dir: Some(repo().join("scenes")),
            suspicious: &[],
        },
    ];
    #[cfg(feature = "openvdb")]
    t.push(FuzzTarget {
        name: "vdb",
        extension: "vdb",
        corpus: files(&fx.join("vdb"), "vdb"),
        check: Some(|b| volbatch::volume::vdb::check_layout(b).map(|_| ())),
        cli: |input, out| {
            let (input, out) = (
                input.display().to_string(),
                out.join("x.vti").display().to_string(),
            );
            ["convert", &input, &out].map(String::from).to_vec()
        },
        case_dir: None,
        // Errors that mean OpenVDB itself failed: the validator let the file through.
        suspicious: &[
            "crashed",
            "bad_alloc",
            "malformed answer",
            "without an answer",
        ],
    });
    t
}

/// Runs `volbatch ARGS` under the address-space limit: why it did not end cleanly, if not.
/// A clean error names `input` (`names_input`; a scene's error may name the file it points
/// at instead).
fn run_case(
    args: &[String],
    input: &Path,
    names_input: bool,
    stderr_file: &Path,
    suspicious: &[&str],
) -> Option<String> {
    let stderr = std::fs::File::create(stderr_file).unwrap();
    let mut child = Command::new("prlimit")
        .arg(format!("--as={ADDRESS_SPACE}"))
        .arg("--")
        .arg(env!("CARGO_BIN_EXE_volbatch"))
        .args(args)
        .current_dir(repo())
        .env_remove("VOLBATCH_VDB_IN_PROCESS")
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .expect("prlimit (util-linux) runs the cases");
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > CASE_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            return Some(format!("still running after {CASE_TIMEOUT:?}"));
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    let err = std::fs::read_to_string(stderr_file).unwrap_or_default();
    let name = input.file_name().unwrap().to_string_lossy();
    let clean = err.starts_with("volbatch: error:") && (!names_input || err.contains(&*name));
    match status.code() {
        Some(0) => None,
        Some(2 | 3) if clean && !suspicious.iter().any(|w| err.contains(w)) => None,
        Some(2 | 3) if clean => Some(format!("a check let it through: {}", err.trim())),
        Some(code) => Some(format!("exit {code}: {}", err.trim())),
        None => {
            use std::os::unix::process::ExitStatusExt;
            Some(format!(
                "killed by signal {:?}: {}",
                status.signal(),
                err.trim()
            ))
        }
    }
}

/// Replays `target`'s corpus, then `cases` seeded mutations (until `deadline`).
fn fuzz_replay(target: &FuzzTarget, seed: u64, cases: usize, deadline: Instant) -> FuzzReport {
    let dir = scratch(&format!("fuzz-{}", target.name));
    let findings = repo().join("target/fuzz-findings").join(target.name);
    let bases: Vec<(String, Vec<u8>)> = target
        .corpus
        .iter()
        .map(|p| (p.display().to_string(), std::fs::read(p).unwrap()))
        .collect();
    // Mutations start from the inputs the check accepts (all of them without a check).
    let valid: Vec<usize> = (0..bases.len())
        .filter(|&i| target.check.is_none_or(|check| check(&bases[i].1).is_ok()))
        .collect();
    let mut rng = Rng(seed ^ target.name.len() as u64 ^ 0x9e37_79b9_7f4a_7c15);
    let mut report = FuzzReport::default();
    for i in 0..bases.len() + cases {
        let mutated = i >= bases.len();
        if mutated && (Instant::now() > deadline || valid.is_empty()) {
            break;
        }
        let (label, bytes) = if mutated {
            let (name, base) = &bases[valid[rng.below(valid.len())]];
            let mut m = mutate(base, &mut rng);
            if rng.below(3) == 0 {
                m = mutate(&m, &mut rng);
            }
            (format!("mutation {i} of {name}"), m)
        } else {
            bases[i].clone()
        };
        report.cases += 1;
        let accepted = match target.check {
            None => true,
            Some(check) => match std::panic::catch_unwind(|| check(&bytes)) {
                Ok(r) => r.is_ok(),
                Err(_) => {
                    report.failures.push(format!("{label}: the check panicked"));
                    continue;
                }
            },
        };
        report.accepted += usize::from(accepted);
        if mutated && !accepted && i % 16 != 0 {
            continue;
        }
        let case_dir = target.case_dir.clone().unwrap_or_else(|| dir.clone());
        let input = case_dir.join(format!(
            ".fuzz-{}-case.{}",
            std::process::id(),
            target.extension
        ));
        std::fs::write(&input, &bytes).unwrap();
        let out_dir = dir.join("out");
        let _ = std::fs::remove_dir_all(&out_dir);
        std::fs::create_dir_all(&out_dir).unwrap();
        let outcome = run_case(
            &(target.cli)(&input, &out_dir),
            &input,
            target.case_dir.is_none(),
            &dir.join("stderr.txt"),
            target.suspicious,
        );
        let _ = std::fs::remove_file(&input);
        report.cli_runs += 1;
        if let Some(why) = outcome {
            std::fs::create_dir_all(&findings).unwrap();
            let keep = findings.join(format!("{seed:x}-{i}.{}", target.extension));
            std::fs::write(&keep, &bytes).unwrap();
            report
                .failures
                .push(format!("{label}: {why}\n  kept as {}", keep.display()));
        }
    }
    report
}

fn env_number(key: &str, default: u64) -> u64 {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn every_reader_ends_corrupt_input_in_a_clean_error() {
    let cases = env_number("VOLBATCH_FUZZ_CASES", 120) as usize;
    let seed = env_number("VOLBATCH_FUZZ_SEED", 0x5eed);
    let deadline = Instant::now() + Duration::from_secs(env_number("VOLBATCH_FUZZ_SECONDS", 900));
    let only = std::env::var("VOLBATCH_FUZZ_READERS").ok();
    let mut failures = Vec::new();
    for target in targets() {
        if only
            .as_ref()
            .is_some_and(|o| !o.split(',').any(|r| r == target.name))
        {
            continue;
        }
        assert!(!target.corpus.is_empty(), "{}: no corpus", target.name);
        let start = Instant::now();
        let report = fuzz_replay(&target, seed, cases, deadline);
        eprintln!(
            "fuzz {} (seed {seed}): {} cases ({} accepted by its check), {} runs of the binary, \
             {} failures, {:.0} s",
            target.name,
            report.cases,
            report.accepted,
            report.cli_runs,
            report.failures.len(),
            start.elapsed().as_secs_f64()
        );
        assert!(
            report.cases >= target.corpus.len(),
            "{}: the deadline cut the corpus",
            target.name
        );
        failures.extend(report.failures);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn mutations_are_reproducible_and_change_the_input() {
    let input = b"# vtk DataFile Version 3.0\nDIMENSIONS 4 5 6\nSPACING 1 1 1\n".repeat(3);
    let run = |seed| {
        let mut rng = Rng(seed);
        (0..50)
            .map(|_| mutate(&input, &mut rng))
            .collect::<Vec<_>>()
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
    assert!(
        run(7)
            .iter()
            .filter(|m| m.as_slice() != input.as_slice())
            .count()
            > 40
    );
    assert_eq!(
        number_runs(b"DIMENSIONS 4 5 6"),
        [(11, 12), (13, 14), (15, 16)]
    );
}
