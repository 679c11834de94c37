//! OpenVDB in a child process ([`super::Reader::Child`]): the parent runs
//! `volbatch __vdb-load [--list | --grid=NAME] -- FILE`, the child validates the file, reads it
//! with OpenVDB and writes the answer to stdout; the parent checks every length and count of
//! the answer against its own validation of the file before it allocates anything, and turns
//! a crash of the child into an input error.
//!
//! The pipe format (little-endian): `MAGIC`, then one answer, then `END`.
//!
//! - `E` kind:u8 message:str — an error (the child's `Error`, exit-code kind and message).
//! - `L` n:u32 then n grid infos — the listing (`--list`).
//! - `G` info background:f32 has_bounds:u8 lo:3xi32 hi:3xi32 leaves:u64 tiles:u64, then
//!   records until `.`: `l` origin:3xi32 values:512xf32, `t` min:3xi32 max:3xi32 value:f32,
//!   or `E` (an error part-way).
//!
//! A grid info is name:str value_type:str class:u8 linear:u8 matrix:16xf64 voxel_size:3xf64
//! then `u8` presence flags with active_voxels:u64, bbox:6xi32 and mem_bytes:u64; a str is a
//! u32 length (at most [`MAX_STR`]) and UTF-8 bytes.

use super::check::Facts;
use super::native;
use super::{Assembler, GridClass, GridInfo, GridSink, VdbGrid};
use crate::error::{Error, ErrorKind, Result};
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;
use std::process::{Command, Stdio};

const MAGIC: &[u8; 8] = b"VBVDB\x01\x00\n";
const END: &[u8; 8] = b"VBVDBEND";
/// The longest string in an answer (names are at most 255 bytes, messages are cut).
const MAX_STR: u32 = 8192;
/// How much of the child's stderr is kept for a message.
const STDERR_KEEP: usize = 4096;

// ----------------------------------------------------------------------------------------
// The child's side.

struct Enc<W: Write> {
    out: W,
    failed: Option<std::io::Error>,
}

impl<W: Write> Enc<W> {
    fn bytes(&mut self, b: &[u8]) {
        if self.failed.is_none() {
            if let Err(e) = self.out.write_all(b) {
                self.failed = Some(e);
            }
        }
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn i32s(&mut self, v: &[i32]) {
        for x in v {
            self.bytes(&x.to_le_bytes());
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.bytes(&x.to_le_bytes());
        }
    }
    fn str(&mut self, s: &str) {
        let mut end = s.len().min(MAX_STR as usize);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        self.u32(end as u32);
        self.bytes(&s.as_bytes()[..end]);
    }

    fn info(&mut self, g: &GridInfo) {
        self.str(&g.name);
        self.str(&g.value_type);
        self.u8(match g.class {
            GridClass::Unknown => 0,
            GridClass::LevelSet => 1,
            GridClass::FogVolume => 2,
            GridClass::Staggered => 3,
        });
        self.u8(u8::from(g.index_to_world.is_some()));
        let m = g.index_to_world.unwrap_or([[0.0; 4]; 4]);
        self.f64s(m.as_flattened());
        self.f64s(&g.voxel_size);
        self.u8(u8::from(g.active_voxels.is_some()));
        self.u64(g.active_voxels.unwrap_or(0));
        self.u8(u8::from(g.bbox.is_some()));
        let (lo, hi) = g.bbox.unwrap_or(([0; 3], [0; 3]));
        self.i32s(&lo);
        self.i32s(&hi);
        self.u8(u8::from(g.mem_bytes.is_some()));
        self.u64(g.mem_bytes.unwrap_or(0));
    }

    fn error(&mut self, e: &Error) {
        self.u8(b'E');
        self.u8(match e.kind {
            ErrorKind::Usage => 2,
            ErrorKind::Output => 1,
            _ => 3,
        });
        self.str(&e.message);
    }

    /// Stops the read when the parent has gone away.
    fn check(&self) -> Result<()> {
        match &self.failed {
            Some(e) => Err(Error::output(Path::new("stdout"), e)),
            None => Ok(()),
        }
    }
}

impl<W: Write> GridSink for Enc<W> {
    fn begin(
        &mut self,
        info: &GridInfo,
        background: f32,
        bounds: Option<([i32; 3], [i32; 3])>,
        leaves: u64,
        tiles: u64,
    ) -> Result<()> {
        self.u8(b'G');
        self.info(info);
        self.bytes(&background.to_le_bytes());
        self.u8(u8::from(bounds.is_some()));
        let (lo, hi) = bounds.unwrap_or(([0; 3], [0; 3]));
        self.i32s(&lo);
        self.i32s(&hi);
        self.u64(leaves);
        self.u64(tiles);
        self.check()
    }

    fn leaf(&mut self, origin: [i32; 3], values: &[f32; 512]) -> Result<()> {
        self.u8(b'l');
        self.i32s(&origin);
        let mut raw = [0u8; 2048];
        for (c, v) in raw.chunks_exact_mut(4).zip(values) {
            c.copy_from_slice(&v.to_le_bytes());
        }
        self.bytes(&raw);
        self.check()
    }

    fn tile(&mut self, min: [i32; 3], max: [i32; 3], value: f32) -> Result<()> {
        self.u8(b't');
        self.i32s(&min);
        self.i32s(&max);
        self.bytes(&value.to_le_bytes());
        self.check()
    }
}

/// `volbatch __vdb-load`: writes the answer for `path` to stdout. Errors of the read are
/// part of the answer; only a failed write to stdout is returned.
pub(super) fn serve(path: &Path, requested: Option<&str>, list: bool) -> Result<()> {
    let stdout = std::io::stdout().lock();
    let mut w = Enc {
        out: BufWriter::with_capacity(1 << 16, stdout),
        failed: None,
    };
    w.bytes(MAGIC);
    let result = super::validate(path).and_then(|_| {
        if list {
            let grids = native::File::open(path)?.grids(path)?;
            w.u8(b'L');
            w.u32(grids.len() as u32);
            for g in &grids {
                w.info(g);
            }
            w.check()
        } else {
            native::read(path, requested, &mut w)?;
            w.u8(b'.');
            w.check()
        }
    });
    if let Err(e) = &result {
        w.check()?;
        w.error(e);
    }
    w.bytes(END);
    if w.failed.is_none() {
        if let Err(e) = w.out.flush() {
            w.failed = Some(e);
        }
    }
    w.check()
}

// ----------------------------------------------------------------------------------------
// The parent's side.

/// Why reading the answer stopped.
enum Stop {
    /// The pipe ended (the child exited or crashed).
    Eof,
    /// The answer is malformed or breaks a bound (the child is killed).
    Bad(String),
    /// The child's own error, or an error building the grid.
    Error(Error),
}

type D<T> = std::result::Result<T, Stop>;

struct Dec<R: Read> {
    rd: R,
}

impl<R: Read> Dec<R> {
    fn take<const N: usize>(&mut self) -> D<[u8; N]> {
        let mut b = [0u8; N];
        self.rd.read_exact(&mut b).map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => Stop::Eof,
            _ => Stop::Bad(format!("cannot read the pipe: {e}")),
        })?;
        Ok(b)
    }
    fn u8(&mut self) -> D<u8> {
        Ok(self.take::<1>()?[0])
    }
    fn flag(&mut self) -> D<bool> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(Stop::Bad(format!("a flag of {v}"))),
        }
    }
    fn u32(&mut self) -> D<u32> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn u64(&mut self) -> D<u64> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn f32(&mut self) -> D<f32> {
        Ok(f32::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> D<f64> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    fn i32x3(&mut self) -> D<[i32; 3]> {
        let b: [u8; 12] = self.take()?;
        Ok(std::array::from_fn(|a| {
            i32::from_le_bytes(b[4 * a..4 * a + 4].try_into().unwrap())
        }))
    }
    fn str(&mut self) -> D<String> {
        let n = self.u32()?;
        if n > MAX_STR {
            return Err(Stop::Bad(format!("a string of {n} bytes")));
        }
        let mut b = vec![0u8; n as usize];
        self.rd.read_exact(&mut b).map_err(|_| Stop::Eof)?;
        Ok(printable(&String::from_utf8_lossy(&b)))
    }

    fn info(&mut self) -> D<GridInfo> {
        let name = self.str()?;
        let value_type = self.str()?;
        let class = match self.u8()? {
            0 => GridClass::Unknown,
            1 => GridClass::LevelSet,
            2 => GridClass::FogVolume,
            3 => GridClass::Staggered,
            c => return Err(Stop::Bad(format!("grid class {c}"))),
        };
        let linear = self.flag()?;
        let mut m = [[0f64; 4]; 4];
        for row in &mut m {
            for v in row {
                *v = self.f64()?;
            }
        }
        let voxel_size = [self.f64()?, self.f64()?, self.f64()?];
        let has_active = self.flag()?;
        let active = self.u64()?;
        let has_bbox = self.flag()?;
        let (lo, hi) = (self.i32x3()?, self.i32x3()?);
        let has_mem = self.flag()?;
        let mem = self.u64()?;
        Ok(GridInfo {
            name,
            value_type,
            class,
            voxel_size,
            index_to_world: linear.then_some(m),
            active_voxels: has_active.then_some(active),
            bbox: has_bbox.then_some((lo, hi)),
            mem_bytes: has_mem.then_some(mem),
        })
    }

    /// The child's error (after its `E`).
    fn error(&mut self) -> D<Error> {
        let kind = match self.u8()? {
            1 => ErrorKind::Output,
            2 => ErrorKind::Usage,
            _ => ErrorKind::Input,
        };
        let message = self.str()?;
        Ok(Error { kind, message })
    }

    fn end(&mut self) -> D<()> {
        if &self.take::<8>()? != END {
            return Err(Stop::Bad("no end marker after the answer".into()));
        }
        let mut rest = [0u8; 1];
        match self.rd.read(&mut rest) {
            Ok(0) => Ok(()),
            _ => Err(Stop::Bad("bytes after the end marker".into())),
        }
    }
}

/// Control characters of a message from the child become spaces.
fn printable(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_control() && c != '\n' { ' ' } else { c })
        .collect()
}

/// Lists the grids of `path` in a child process.
pub(super) fn list(exe: &Path, path: &Path, facts: &Facts) -> Result<Vec<GridInfo>> {
    run(exe, path, &["--list".to_string()], |dec| {
        match dec.u8()? {
            b'L' => {}
            b'E' => return Err(Stop::Error(dec.error()?)),
            t => return Err(Stop::Bad(format!("answer tag {t}"))),
        }
        let n = dec.u32()?;
        if n as usize > facts.grids.len() {
            return Err(Stop::Bad(format!(
                "{n} grids listed, but the file has {}",
                facts.grids.len()
            )));
        }
        let mut out = Vec::with_capacity(n as usize);
        for _ in 0..n {
            out.push(dec.info()?);
        }
        dec.end()?;
        Ok(out)
    })
}

/// Reads grid `requested` of `path` in a child process.
pub(super) fn load(
    exe: &Path,
    path: &Path,
    requested: Option<&str>,
    facts: &Facts,
) -> Result<VdbGrid> {
    let mut args = Vec::new();
    if let Some(g) = requested {
        args.push(format!("--grid={g}"));
    }
    run(exe, path, &args, |dec| {
        match dec.u8()? {
            b'G' => {}
            b'E' => return Err(Stop::Error(dec.error()?)),
            t => return Err(Stop::Bad(format!("answer tag {t}"))),
        }
        let info = dec.info()?;
        let background = dec.f32()?;
        let has_bounds = dec.flag()?;
        let (lo, hi) = (dec.i32x3()?, dec.i32x3()?);
        let (leaves, tiles) = (dec.u64()?, dec.u64()?);
        // The answer may hold no more than the validated file allows.
        let (max_leaves, max_tiles, exact) = match facts.tree_named(&info.name) {
            Some(t) => (t.leaves, t.tile_slots, true),
            None => (facts.max_leaves(), facts.max_tile_slots(), false),
        };
        if leaves > max_leaves || (exact && leaves != max_leaves) || tiles > max_tiles {
            return Err(Stop::Bad(format!(
                "{leaves} leaves and {tiles} tiles for grid `{}`, but the file's tree has {max_leaves} leaves \
                 and {max_tiles} tile slots",
                info.name
            )));
        }
        let mut grid = Assembler::new(path);
        grid.begin(
            &info,
            background,
            has_bounds.then_some((lo, hi)),
            leaves,
            tiles,
        )
        .map_err(Stop::Error)?;
        let (mut nl, mut nt) = (0u64, 0u64);
        let mut values = [0f32; 512];
        loop {
            match dec.u8()? {
                b'l' => {
                    nl += 1;
                    if nl > leaves {
                        return Err(Stop::Bad(format!(
                            "more than the {leaves} leaves announced"
                        )));
                    }
                    let origin = dec.i32x3()?;
                    let raw: [u8; 2048] = dec.take()?;
                    for (v, c) in values.iter_mut().zip(raw.chunks_exact(4)) {
                        *v = f32::from_le_bytes(c.try_into().unwrap());
                    }
                    grid.leaf(origin, &values).map_err(Stop::Error)?;
                }
                b't' => {
                    nt += 1;
                    if nt > tiles {
                        return Err(Stop::Bad(format!("more than the {tiles} tiles announced")));
                    }
                    let (a, b) = (dec.i32x3()?, dec.i32x3()?);
                    let v = dec.f32()?;
                    grid.tile(a, b, v).map_err(Stop::Error)?;
                }
                b'.' => break,
                b'E' => return Err(Stop::Error(dec.error()?)),
                t => return Err(Stop::Bad(format!("record tag {t}"))),
            }
        }
        if nl != leaves || nt != tiles {
            return Err(Stop::Bad(format!(
                "{nl} leaves and {nt} tiles sent, {leaves} and {tiles} announced"
            )));
        }
        dec.end()?;
        grid.finish().map_err(Stop::Error)
    })
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        4 => "SIGILL",
        6 => "SIGABRT",
        7 => "SIGBUS",
        8 => "SIGFPE",
        9 => "SIGKILL",
        11 => "SIGSEGV",
        _ => "a signal",
    }
}

/// Runs the child on `path` with `args` and decodes its answer with `decode`.
fn run<T>(
    exe: &Path,
    path: &Path,
    args: &[String],
    decode: impl FnOnce(&mut Dec<BufReader<std::process::ChildStdout>>) -> D<T>,
) -> Result<T> {
    use std::os::unix::process::ExitStatusExt;
    let mut child = Command::new(exe)
        .arg("__vdb-load")
        .args(args)
        .arg("--")
        .arg(path)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .env_remove(super::IN_PROCESS_ENV)
        .spawn()
        .map_err(|e| {
            Error::output(
                path,
                format!(
                    "cannot start volbatch's .vdb reader process ({}): {e}; set {}=1 to read trusted files \
                     in this process",
                    exe.display(),
                    super::IN_PROCESS_ENV
                ),
            )
        })?;
    let mut stderr = child.stderr.take().expect("piped stderr");
    let drain = std::thread::spawn(move || {
        let mut kept = Vec::new();
        let mut buf = [0u8; 4096];
        while let Ok(n) = stderr.read(&mut buf) {
            if n == 0 {
                break;
            }
            let room = STDERR_KEEP.saturating_sub(kept.len());
            kept.extend_from_slice(&buf[..n.min(room)]);
        }
        kept
    });
    let mut dec = Dec {
        rd: BufReader::with_capacity(1 << 16, child.stdout.take().expect("piped stdout")),
    };
    let result = (|| {
        if &dec.take::<8>()? != MAGIC {
            return Err(Stop::Bad(
                "the answer does not start with volbatch's pipe magic (a different volbatch binary?)".into(),
            ));
        }
        decode(&mut dec)
    })();
    if !matches!(result, Ok(_) | Err(Stop::Eof)) {
        let _ = child.kill();
    }
    drop(dec);
    let status = child.wait();
    let stderr_text = drain.join().unwrap_or_default();
    let stderr_text = printable(String::from_utf8_lossy(&stderr_text).trim());
    let said = if stderr_text.is_empty() {
        String::new()
    } else {
        format!(" (its stderr: {stderr_text})")
    };
    match result {
        Ok(v) => Ok(v),
        Err(Stop::Error(e)) => Err(e),
        Err(Stop::Bad(m)) => Err(Error::input(
            path,
            format!("volbatch's .vdb reader process gave a malformed answer ({m}); it was stopped{said}"),
        )),
        Err(Stop::Eof) => {
            let how = match status {
                Ok(s) => match (s.signal(), s.code()) {
                    // Ctrl-C or a farm's stop reached the reader too: not the file's fault.
                    (Some(sig @ (1 | 2 | 15)), _) => {
                        return Err(Error {
                            kind: ErrorKind::Interrupted { signal: sig as u8 },
                            message: format!(
                                "{}: interrupted (signal {sig}) while reading the file",
                                path.display()
                            ),
                        })
                    }
                    (Some(sig), _) => format!(
                        "crashed ({}, signal {sig}{})",
                        signal_name(sig),
                        if s.core_dumped() { ", core dumped" } else { "" }
                    ),
                    (None, Some(c)) => {
                        return Err(Error::input(
                            path,
                            format!(
                                "volbatch's .vdb reader process exited with code {c} without an answer{said}"
                            ),
                        ))
                    }
                    _ => "ended without an answer".to_string(),
                },
                Err(e) => format!("could not be waited for ({e})"),
            };
            Err(Error::input(
                path,
                format!(
                    "OpenVDB {how} while reading this file in volbatch's reader process: the file is corrupt \
                     in a way volbatch's checks did not catch (please report it){said}"
                ),
            ))
        }
    }
}
