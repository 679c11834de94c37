//! Corpus replay with mutations, for every reader: the committed inputs (`tests/fixtures/vtk`,
//! `tests/fixtures/vdb`, `scenes/`, and the past crashers in `tests/fixtures/fuzz/`) and
//! seeded mutations of them (bit flips, extreme numbers in headers, truncation, byte runs
//! inserted or removed) are read by the real binary under an address-space limit, and each
//! must end in success or a clean error: exit 0, 2 or 3 with `volbatch: error:` naming the
//! file, never a signal, never a hang.
//!
//! CI runs a bounded number of cases with a fixed seed. A longer run by hand:
//! `VOLBATCH_FUZZ_CASES=20000 VOLBATCH_FUZZ_SEED=$RANDOM cargo test --release --test suite fuzz`
//! (each failing input is kept under `target/fuzz-failures/` with the command that shows it;
//! commit it to `tests/fixtures/fuzz/<reader>/` so every later run replays it).

use crate::common::repo;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The address space a case may use: big enough for every valid fixture, far below what a
/// lying header would ask for.
const ADDRESS_SPACE: &str = "3G";

/// A case that runs longer than this counts as a hang.
const CASE_TIMEOUT: Duration = Duration::from_secs(20);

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

/// Numbers a lying header might hold.
const EXTREMES: &[&str] = &[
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

/// One mutation of `input`.
fn mutate(input: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut out = input.to_vec();
    if out.is_empty() {
        return b"\xff".to_vec();
    }
    match rng.below(6) {
        // Flip a few bits anywhere.
        0 => {
            for _ in 0..1 + rng.below(8) {
                let at = rng.below(out.len());
                out[at] ^= 1 << rng.below(8);
            }
        }
        // Replace a number in the first 4 KiB (headers, XML attributes) by an extreme one.
        1 | 2 => {
            let head = &out[..out.len().min(4096)];
            let numbers: Vec<(usize, usize)> = number_runs(head);
            if let Some(&(a, b)) = numbers.get(rng.below(numbers.len())) {
                let with = EXTREMES[rng.below(EXTREMES.len())].as_bytes();
                out.splice(a..b, with.iter().copied());
            }
        }
        // Truncate.
        3 => out.truncate(rng.below(out.len())),
        // Remove a run of bytes.
        4 => {
            let a = rng.below(out.len());
            let b = (a + 1 + rng.below(64)).min(out.len());
            out.drain(a..b);
        }
        // Overwrite 4 or 8 bytes with a large integer (binary size fields).
        _ => {
            let at = rng.below(out.len());
            let v = [0x7fff_ffffu64, 0xffff_ffff, 1 << 40, u64::MAX][rng.below(4)];
            for (k, b) in v.to_le_bytes().iter().enumerate().take(4 << rng.below(2)) {
                if let Some(x) = out.get_mut(at + k) {
                    *x = *b;
                }
            }
        }
    }
    out
}

/// The byte ranges of decimal numbers in `text`.
fn number_runs(text: &[u8]) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut i = 0;
    while i < text.len() {
        if text[i].is_ascii_digit() {
            let a = i;
            while i < text.len() && (text[i].is_ascii_digit() || b".eE+-".contains(&text[i])) {
                i += 1;
            }
            runs.push((a, i));
        }
        i += 1;
    }
    runs
}

/// How a reader is exercised: the command that reads a file (`{}` is the file).
struct Reader {
    name: &'static str,
    extension: &'static str,
    corpus: Vec<PathBuf>,
    args: fn(&Path) -> Vec<String>,
}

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

fn readers() -> Vec<Reader> {
    let fx = repo().join("tests/fixtures");
    let with_crashers = |dir: &str, ext: &str| {
        let mut c = files(&fx.join(dir), ext);
        c.extend(files(&fx.join("fuzz"), ext));
        c
    };
    let info = |p: &Path| vec!["info".into(), p.display().to_string()];
    let mut r = vec![
        Reader {
            name: "legacy .vtk",
            extension: "vtk",
            corpus: with_crashers("vtk", "vtk"),
            args: info,
        },
        Reader {
            name: "XML .vti",
            extension: "vti",
            corpus: with_crashers("vtk", "vti"),
            args: info,
        },
        Reader {
            name: "scene TOML",
            extension: "toml",
            corpus: {
                let mut c: Vec<PathBuf> = files(&repo().join("scenes"), "toml")
                    .into_iter()
                    .filter(|p| !p.display().to_string().contains("ironprot"))
                    .filter(|p| !p.display().to_string().contains("accuracy_iron"))
                    .collect();
                c.extend(files(&fx.join("fuzz"), "toml"));
                c
            },
            args: |p| {
                vec![
                    "render".into(),
                    p.display().to_string(),
                    "--dry-run".into(),
                    "--frames".into(),
                    "0".into(),
                ]
            },
        },
    ];
    if cfg!(feature = "openvdb") {
        r.push(Reader {
            name: ".vdb",
            extension: "vdb",
            corpus: with_crashers("vdb", "vdb"),
            args: info,
        });
    }
    r
}

/// What one case ended in, when it was not a clean outcome.
fn run_case(reader: &Reader, file: &Path) -> Option<String> {
    let exe = env!("CARGO_BIN_EXE_volbatch");
    let mut child = Command::new("prlimit")
        .arg(format!("--as={}", ADDRESS_SPACE.replace('G', "000000000")))
        .arg("--")
        .arg(exe)
        .args((reader.args)(file))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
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
    let mut stderr = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    match status.code() {
        Some(0) => None,
        Some(2 | 3) if stderr.starts_with("volbatch: error:") => None,
        Some(code) => Some(format!("exit {code}: {}", stderr.trim())),
        None => {
            use std::os::unix::process::ExitStatusExt;
            Some(format!(
                "killed by signal {:?}: {}",
                status.signal(),
                stderr.trim()
            ))
        }
    }
}

fn env_number(key: &str, default: u64) -> u64 {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn every_reader_ends_corrupt_input_in_a_clean_error() {
    let cases = env_number("VOLBATCH_FUZZ_CASES", 120);
    let seed = env_number("VOLBATCH_FUZZ_SEED", 0x5eed_f00d);
    let failures_dir = repo().join("target/fuzz-failures");
    let scratch = crate::common::scratch("fuzz");
    let mut failures = Vec::new();
    let mut ran = 0;
    for reader in readers() {
        assert!(!reader.corpus.is_empty(), "{}: no corpus", reader.name);
        let mut rng = Rng(seed ^ reader.extension.len() as u64 ^ 0x9e37_79b9);
        // The corpus as committed, then its mutations.
        let mut inputs: Vec<(String, Vec<u8>)> = reader
            .corpus
            .iter()
            .map(|p| (p.display().to_string(), std::fs::read(p).unwrap()))
            .collect();
        for k in 0..cases {
            let base = &reader.corpus[rng.below(reader.corpus.len())];
            let bytes = std::fs::read(base).unwrap();
            let mut m = mutate(&bytes, &mut rng);
            if rng.below(3) == 0 {
                m = mutate(&m, &mut rng);
            }
            inputs.push((format!("mutation {k} of {}", base.display()), m));
        }
        for (k, (what, bytes)) in inputs.iter().enumerate() {
            // Scenes stay next to the fixtures they name, so that paths resolve.
            let dir = match reader.extension {
                "toml" => repo().join("scenes"),
                _ => scratch.clone(),
            };
            let file = dir.join(format!(
                ".fuzz-{}-{k}.{}",
                std::process::id(),
                reader.extension
            ));
            std::fs::write(&file, bytes).unwrap();
            let outcome = run_case(&reader, &file);
            if let Some(why) = outcome {
                std::fs::create_dir_all(&failures_dir).unwrap();
                let keep = failures_dir.join(format!("{seed:x}-{k}.{}", reader.extension));
                std::fs::write(&keep, bytes).unwrap();
                failures.push(format!(
                    "{} ({what}): {why}\n  kept as {} (run: volbatch {})",
                    reader.name,
                    keep.display(),
                    (reader.args)(&keep).join(" ")
                ));
            }
            let _ = std::fs::remove_file(&file);
            ran += 1;
        }
    }
    eprintln!(
        "fuzz: {ran} cases (seed {seed:#x}), {} failures",
        failures.len()
    );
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
