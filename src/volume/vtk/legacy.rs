//! Reader for legacy `.vtk` files holding `DATASET STRUCTURED_POINTS`, ASCII or BINARY
//! (big-endian), versions 1.0 to 5.1.
//!
//! Header lines may come in any order: `DIMENSIONS`, `ORIGIN`, `SPACING` (or the old
//! `ASPECT_RATIO`). Attribute sections `POINT_DATA n` and `CELL_DATA n` may hold `SCALARS`
//! (1-4 components, optional `LOOKUP_TABLE` line), `COLOR_SCALARS`, `VECTORS`, `NORMALS`,
//! `TEXTURE_COORDINATES`, `TENSORS`, `TENSORS6` and `FIELD` arrays (`COLOR_SCALARS` become
//! UInt8 as in VTK: ASCII values in [0, 1] are scaled by 255 and rounded); `LOOKUP_TABLE` blocks and
//! `METADATA` blocks are skipped. Every array's byte count is checked against what is left in
//! the file before anything is allocated. The file is read where needed: text lines in
//! chunks, binary values straight into their memory, and of a binary file only the values
//! of the arrays asked for.

use super::{decode_into, parse_ascii, Arrays, Assoc, RawArray, RawImage};
use crate::volume::bytes::{cannot_read, Bytes};
use crate::volume::{ScalarType, VoxelData};
use crate::{Error, Result};
use glam::{DMat3, DVec3};
use std::path::Path;

/// How many bytes the reader takes from the file at a time for its text lines.
const LINE_CHUNK: usize = 1 << 16;

/// A position in the file, with the text around it in memory: header lines are read in
/// chunks, binary values straight from the file into their own memory.
struct Cursor<'a> {
    src: &'a dyn Bytes,
    /// The file's bytes from `base` on, as far as they have been needed.
    window: Vec<u8>,
    base: u64,
    pos: u64,
    binary: bool,
    /// Which arrays' binary values are read (the others are passed over).
    decode: Decode,
    /// Where the last binary values passed over begin ([`RawArray::stored`]).
    stored: Option<super::Stored>,
}

/// Which arrays of a binary file a pass reads, by their index in the file's arrays (an
/// ASCII file's are all parsed: passing over them means reading them).
#[derive(Clone, Copy, PartialEq)]
enum Decode {
    All,
    Only(usize),
    Nothing,
}

/// The array index of values that are never kept (lookup tables, dataset field data).
const DROPPED: usize = usize::MAX;

impl<'a> Cursor<'a> {
    fn new(src: &'a dyn Bytes, decode: Decode) -> Cursor<'a> {
        Cursor {
            src,
            window: Vec::new(),
            base: 0,
            pos: 0,
            binary: false,
            decode,
            stored: None,
        }
    }

    /// [`Self::values`] of array `index` of the file, or None when this pass passes over
    /// its binary values (checked against what is left of the file all the same).
    fn values_of(
        &mut self,
        index: usize,
        ty: ScalarType,
        n: usize,
        what: &str,
        path: &Path,
    ) -> Result<Option<VoxelData>> {
        self.stored = None;
        let wanted = match self.decode {
            Decode::All => index != DROPPED,
            Decode::Only(i) => i == index,
            Decode::Nothing => false,
        };
        if wanted || !self.binary {
            return self.values(ty, n, what, path).map(Some);
        }
        let need = self.check(ty, n, what, path)?;
        self.stored = Some(super::Stored {
            offset: self.pos,
            big_endian: true,
            blocks: None,
        });
        self.pos += need as u64;
        Ok(None)
    }

    /// The window from `pos` on, with at least `more` bytes after it than it held before
    /// (or the rest of the file).
    fn grow(&mut self, more: usize) -> Result<(), std::io::Error> {
        let end = self.base + self.window.len() as u64;
        if self.pos < self.base || self.pos > end {
            (self.window, self.base) = (Vec::new(), self.pos);
        }
        let at = self.base + self.window.len() as u64;
        let n = (self.src.size() - at).min(more as u64) as usize;
        let old = self.window.len();
        self.window.resize(old + n, 0);
        self.src.read_at(at, &mut self.window[old..])
    }

    /// The bytes from `pos` to the end of its line (its `\n` included) or of the file.
    fn line(&mut self, path: &Path) -> Result<&[u8]> {
        let mut searched = 0;
        loop {
            if !(self.base..=self.base + self.window.len() as u64).contains(&self.pos) {
                self.grow(LINE_CHUNK).map_err(|e| io(path, e))?;
            }
            let rest = &self.window[(self.pos - self.base) as usize..];
            let at_end = self.base + self.window.len() as u64 == self.src.size();
            if let Some(e) = rest[searched..].iter().position(|&c| c == b'\n') {
                let end = searched + e + 1;
                self.pos += end as u64;
                let start = self.window.len() - rest.len();
                return Ok(&self.window[start..start + end]);
            }
            if at_end {
                let start = self.window.len() - rest.len();
                self.pos += rest.len() as u64;
                return Ok(&self.window[start..]);
            }
            searched = rest.len();
            self.grow(LINE_CHUNK).map_err(|e| io(path, e))?;
        }
    }

    /// Whether the whole file has been read past.
    fn at_end(&self) -> bool {
        self.pos >= self.src.size()
    }

    /// The next non-blank line, split into words; `None` at the end of the file.
    fn words(&mut self, path: &Path) -> Result<Option<Vec<String>>> {
        while !self.at_end() {
            let words: Vec<String> = super::tokens(self.line(path)?)
                .map(|t| String::from_utf8_lossy(t).into_owned())
                .collect();
            if !words.is_empty() {
                return Ok(Some(words));
            }
        }
        Ok(None)
    }

    /// Peeks at the first word of the next non-blank line without consuming it.
    fn peek_keyword(&mut self, path: &Path) -> Result<Option<String>> {
        let save = self.pos;
        let w = self.words(path)?.map(|w| w[0].to_ascii_uppercase());
        self.pos = save;
        Ok(w)
    }

    /// Reads `n` values of `ty` starting at the current position.
    fn values(&mut self, ty: ScalarType, n: usize, what: &str, path: &Path) -> Result<VoxelData> {
        let need = self.check(ty, n, what, path)?;
        crate::memory::check(n as u128 * ty.size_bytes() as u128, what)
            .map_err(|m| Error::input(path, m))?;
        if self.binary {
            let src = self.src;
            let data = decode_into(ty, n, true, |dst| src.read_at(self.pos, dst))
                .map_err(|e| io(path, e))?;
            self.pos += need as u64;
            Ok(data)
        } else {
            // The rest of the file in memory; tokens from the current position, stopping
            // exactly after the n-th one.
            self.grow(usize::MAX).map_err(|e| io(path, e))?;
            let rest = &self.window[(self.pos - self.base) as usize..];
            let mut iter = TokenIter { b: rest, pos: 0 };
            let r = parse_ascii(ty, &mut iter, n);
            self.pos += iter.pos as u64;
            r.map_err(|e| {
                Error::input(
                    path,
                    format!(
                        "{what}: {e}{}",
                        if e.starts_with("truncated") {
                            " (the file is truncated)"
                        } else {
                            ""
                        }
                    ),
                )
            })
        }
    }

    /// The bytes `n` values of `ty` take from the current position (binary; at least one per
    /// value, ASCII), checked against the file's size (and, binary, against what is left).
    fn check(&self, ty: ScalarType, n: usize, what: &str, path: &Path) -> Result<usize> {
        let file_len = self.src.size();
        let left = file_len - self.pos.min(file_len);
        let need = n.checked_mul(if self.binary { ty.size_bytes() } else { 1 });
        let need = need.unwrap_or(usize::MAX);
        if need as u64 > file_len {
            return Err(Error::input(
                path,
                format!(
                    "{what}: the header claims {n} values ({} bytes), more than the whole file size \
                     ({file_len} bytes); refusing to allocate: the file is truncated or its header is wrong",
                    need_desc(n, ty, self.binary),
                ),
            ));
        }
        if self.binary && need as u64 > left {
            return Err(Error::input(
                path,
                format!(
                    "{what}: the file is truncated: {n} {} values need {need} bytes but only {left} are left",
                    ty.vtk_name()
                ),
            ));
        }
        Ok(need)
    }

    /// Skips a `METADATA` block (up to an empty line) if one follows.
    fn skip_metadata(&mut self, path: &Path) -> Result<()> {
        if self.peek_keyword(path)?.as_deref() == Some("METADATA") {
            self.words(path)?;
            self.skip_to_blank_line(path)?;
        }
        Ok(())
    }

    /// Moves past the next blank line (the end of a `METADATA` block).
    fn skip_to_blank_line(&mut self, path: &Path) -> Result<()> {
        while !self.at_end() {
            if self.line(path)?.iter().all(|c| c.is_ascii_whitespace()) {
                break;
            }
        }
        Ok(())
    }
}

/// The error for a failed read of the file.
fn io(path: &Path, e: std::io::Error) -> Error {
    Error::input(path, cannot_read(e))
}

fn need_desc(n: usize, ty: ScalarType, binary: bool) -> String {
    if binary {
        format!("{}", n.saturating_mul(ty.size_bytes()))
    } else {
        format!("at least {n}")
    }
}

struct TokenIter<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Iterator for TokenIter<'a> {
    type Item = &'a [u8];
    fn next(&mut self) -> Option<&'a [u8]> {
        while self.pos < self.b.len() && self.b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if self.pos >= self.b.len() {
            return None;
        }
        let start = self.pos;
        while self.pos < self.b.len() && !self.b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        Some(&self.b[start..self.pos])
    }
}

fn scalar_type(name: &str, path: &Path) -> Result<ScalarType> {
    Ok(match name.to_ascii_lowercase().as_str() {
        "unsigned_char" => ScalarType::U8,
        "char" | "signed_char" => ScalarType::I8,
        "short" => ScalarType::I16,
        "unsigned_short" => ScalarType::U16,
        "int" | "vtkidtype" => ScalarType::I32,
        "unsigned_int" => ScalarType::U32,
        "long" | "vtktypeint64" => ScalarType::I64,
        "unsigned_long" | "vtktypeuint64" => ScalarType::U64,
        "float" => ScalarType::F32,
        "double" => ScalarType::F64,
        other => {
            return Err(Error::input(
                path,
                format!(
                "unsupported legacy data type \"{other}\" (supported: unsigned_char, char, short, \
                     unsigned_short, int, unsigned_int, long, unsigned_long, float, double)"
            ),
            ))
        }
    })
}

/// Decodes `%XX` escapes VTK 5+ writes for blanks and specials in array names.
fn decode_name(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            let hex = std::str::from_utf8(&b[i + 1..i + 3]).ok();
            if let Some(v) = hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn parse_f64(w: &[String], i: usize, what: &str, path: &Path) -> Result<f64> {
    w.get(i)
        .and_then(|s| s.parse::<f64>().ok())
        .ok_or_else(|| Error::input(path, format!("bad {what} line: \"{}\"", w.join(" "))))
}

fn parse_count(w: &[String], i: usize, what: &str, path: &Path) -> Result<usize> {
    w.get(i)
        .and_then(|s| s.parse::<usize>().ok())
        .ok_or_else(|| Error::input(path, format!("bad {what} line: \"{}\"", w.join(" "))))
}

/// Reads the image in `src` with the `wanted` arrays' values (the others listed without
/// them). Picking one array of a binary file takes two passes: one over the text lines only,
/// to list the arrays, then one reading the picked array's values.
pub(crate) fn read(src: &dyn Bytes, path: &Path, wanted: Arrays) -> Result<RawImage> {
    match wanted {
        Arrays::All => parse(src, path, Decode::All),
        Arrays::Located(_) => parse(src, path, Decode::Nothing),
        Arrays::Picked(select) => {
            let listed = parse(src, path, Decode::Nothing)?;
            if listed.arrays.iter().all(|a| a.data.is_some()) {
                return Ok(listed);
            }
            parse(src, path, Decode::Only(listed.find(select, path)?))
        }
    }
}

/// The four lines before the header: the version line (its version is returned), the
/// title, ASCII or BINARY (which sets `c.binary`) and the DATASET line, which must be
/// STRUCTURED_POINTS.
fn read_preamble(c: &mut Cursor, path: &Path) -> Result<String> {
    let version_line = c.words(path)?.unwrap_or_default().join(" ");
    let version = version_line.rsplit(' ').next().unwrap_or("?").to_string();
    // The title line may be empty: take the raw line, not the next non-blank one.
    c.line(path)?;
    let kind = c
        .words(path)?
        .map(|w| w[0].to_ascii_uppercase())
        .unwrap_or_default();
    c.binary = match kind.as_str() {
        "ASCII" => false,
        "BINARY" => true,
        other => {
            return Err(Error::input(
                path,
                format!("the third line must be ASCII or BINARY, found \"{other}\"; the legacy header is damaged"),
            ))
        }
    };
    let ds = c.words(path)?.unwrap_or_default();
    let up = |i: usize| {
        ds.get(i)
            .map(|s| s.to_ascii_uppercase())
            .unwrap_or_default()
    };
    if up(0) != "DATASET" {
        return Err(Error::input(
            path,
            format!(
                "expected a DATASET line, found \"{}\"; only image data (STRUCTURED_POINTS / ImageData) is supported",
                ds.join(" ")
            ),
        ));
    }
    if up(1) != "STRUCTURED_POINTS" {
        return Err(Error::input(
            path,
            format!(
                "this is a {} dataset: only image data (STRUCTURED_POINTS / ImageData) is supported; \
                 resample it to an image (e.g. ParaView's Resample To Image) and save it as .vti",
                ds.get(1).map(String::as_str).unwrap_or("?")
            ),
        ));
    }
    Ok(version)
}

/// One pass over the file, reading the binary values `decode` names.
fn parse(src: &dyn Bytes, path: &Path, decode: Decode) -> Result<RawImage> {
    let mut c = Cursor::new(src, decode);
    let version = read_preamble(&mut c, path)?;
    let mut dims: Option<[usize; 3]> = None;
    let mut origin = DVec3::ZERO;
    let mut spacing = DVec3::ONE;
    let mut arrays = Vec::new();
    let mut active = None;
    let mut assoc: Option<(Assoc, usize)> = None;
    let point_count =
        |d: Option<[usize; 3]>| d.map(|d| d[0].saturating_mul(d[1]).saturating_mul(d[2]));

    while let Some(w) = c.words(path)? {
        let key = w[0].to_ascii_uppercase();
        match key.as_str() {
            "DIMENSIONS" => {
                let mut d = [0usize; 3];
                for (a, v) in d.iter_mut().enumerate() {
                    *v = parse_count(&w, a + 1, "DIMENSIONS", path)?;
                }
                if d.contains(&0) {
                    return Err(Error::input(
                        path,
                        format!("DIMENSIONS {d:?} contain a zero"),
                    ));
                }
                let points: u128 = d.iter().map(|&n| n as u128).product();
                if points > crate::volume::MAX_POINTS as u128 {
                    return Err(Error::input(
                        path,
                        format!(
                            "DIMENSIONS {} {} {} give {points} points, more than the 2^40 a \
                             volume may have: the header is wrong",
                            d[0], d[1], d[2]
                        ),
                    ));
                }
                dims = Some(d);
            }
            "ORIGIN" => {
                origin = DVec3::new(
                    parse_f64(&w, 1, "ORIGIN", path)?,
                    parse_f64(&w, 2, "ORIGIN", path)?,
                    parse_f64(&w, 3, "ORIGIN", path)?,
                )
            }
            "SPACING" | "ASPECT_RATIO" => {
                spacing = DVec3::new(
                    parse_f64(&w, 1, &key, path)?,
                    parse_f64(&w, 2, &key, path)?,
                    parse_f64(&w, 3, &key, path)?,
                )
            }
            "POINT_DATA" | "CELL_DATA" => {
                let n = parse_count(&w, 1, &key, path)?;
                let Some(d) = dims else {
                    return Err(Error::input(path, format!("{key} before DIMENSIONS")));
                };
                let (a, want) = if key == "POINT_DATA" {
                    (Assoc::Point, point_count(dims).unwrap_or(0))
                } else {
                    let cd = d.map(|x| if x > 1 { x - 1 } else { x });
                    (Assoc::Cell, cd[0] * cd[1] * cd[2])
                };
                if n != want {
                    return Err(Error::input(
                        path,
                        format!(
                            "{key} {n} does not match DIMENSIONS {} {} {}, which give {want} {}s; the file is inconsistent",
                            d[0],
                            d[1],
                            d[2],
                            a.name()
                        ),
                    ));
                }
                assoc = Some((a, n));
            }
            "FIELD" if assoc.is_none() => {
                // Dataset-level field data (e.g. TIME): read and drop.
                let narr = parse_count(&w, 2, "FIELD", path)?;
                for _ in 0..narr {
                    read_field_array(&mut c, DROPPED, path)?;
                }
            }
            "METADATA" => c.skip_to_blank_line(path)?,
            _ => {
                let Some((a, n)) = assoc else {
                    return Err(Error::input(
                        path,
                        format!("unexpected line \"{}\" in the header", w.join(" ")),
                    ));
                };
                read_attribute(&mut c, &w, &key, a, n, &mut arrays, &mut active, path)?;
            }
        }
    }
    let Some(d) = dims else {
        return Err(Error::input(
            path,
            "no DIMENSIONS line: the header is incomplete",
        ));
    };
    Ok(RawImage {
        format: format!(
            "legacy VTK {version} {} STRUCTURED_POINTS",
            if c.binary {
                "BINARY (big-endian)"
            } else {
                "ASCII"
            }
        ),
        extent: [0, d[0] as i64 - 1, 0, d[1] as i64 - 1, 0, d[2] as i64 - 1],
        origin,
        spacing,
        direction: DMat3::IDENTITY,
        arrays,
        active_scalars: active,
    })
}

/// Field array `index` of the file (its values None when the pass passes over them), and
/// how many values its header declares.
fn read_field_array(c: &mut Cursor, index: usize, path: &Path) -> Result<(RawArray, usize)> {
    let w = c
        .words(path)?
        .ok_or_else(|| Error::input(path, "FIELD: the file is truncated (array header missing)"))?;
    if w.len() < 4 {
        return Err(Error::input(
            path,
            format!("bad FIELD array line \"{}\"", w.join(" ")),
        ));
    }
    let name = decode_name(&w[0]);
    let ncomp = parse_count(&w, 1, "FIELD array", path)?;
    let ntup = parse_count(&w, 2, "FIELD array", path)?;
    let ty = scalar_type(&w[3], path)?;
    let n = ncomp
        .checked_mul(ntup)
        .ok_or_else(|| Error::input(path, "FIELD array size overflows"))?;
    let data = c.values_of(index, ty, n, &format!("FIELD array \"{name}\""), path)?;
    let stored = c.stored.take();
    c.skip_metadata(path)?;
    let array = RawArray {
        name,
        assoc: Assoc::Point,
        ty,
        components: ncomp.max(1),
        data,
        encoding: String::new(),
        stored,
    };
    Ok((array, n))
}

/// One array of an attribute section, as read.
struct Attribute {
    name: String,
    components: usize,
    ty: ScalarType,
    data: Option<VoxelData>,
    /// Where the binary values begin, when this pass passed over them.
    stored: Option<super::Stored>,
    /// A `SCALARS` array (the first one of the point data is the active scalars).
    scalars: bool,
}

/// Reads the attribute whose header line `w` (keyword `key`) was just read, in a section of
/// `n` tuples of `assoc`, into `arrays` (none for a lookup table).
#[allow(clippy::too_many_arguments)]
fn read_attribute(
    c: &mut Cursor,
    w: &[String],
    key: &str,
    assoc: Assoc,
    n: usize,
    arrays: &mut Vec<RawArray>,
    active: &mut Option<String>,
    path: &Path,
) -> Result<()> {
    let enc = if c.binary {
        "legacy binary"
    } else {
        "legacy ascii"
    }
    .to_string();
    let line = AttributeLine {
        w,
        index: arrays.len(),
        n,
    };
    let a = match key {
        "SCALARS" => read_scalars(c, &line, path)?,
        "COLOR_SCALARS" => read_color_scalars(c, &line, path)?,
        "LOOKUP_TABLE" => {
            let size = parse_count(w, 2, key, path)?;
            let ty = if c.binary {
                ScalarType::U8
            } else {
                ScalarType::F32
            };
            c.values_of(DROPPED, ty, size.saturating_mul(4), "LOOKUP_TABLE", path)?;
            return Ok(());
        }
        "VECTORS" | "NORMALS" | "TENSORS" | "TENSORS6" | "TEXTURE_COORDINATES" => {
            read_tuples(c, &line, key, path)?
        }
        "FIELD" => return read_field(c, w, assoc, n, &enc, arrays, path),
        other => {
            return Err(Error::input(
                path,
                format!(
                    "unknown keyword \"{other}\" in the {} data section",
                    assoc.name()
                ),
            ))
        }
    };
    if a.scalars && assoc == Assoc::Point && active.is_none() {
        *active = Some(a.name.clone());
    }
    arrays.push(RawArray {
        name: a.name,
        assoc,
        ty: a.ty,
        components: a.components,
        data: a.data,
        encoding: enc,
        stored: a.stored,
    });
    Ok(())
}

/// An attribute's header line, the index its array gets among the file's arrays, and the
/// section's tuple count.
struct AttributeLine<'a> {
    w: &'a [String],
    index: usize,
    n: usize,
}

impl AttributeLine<'_> {
    /// The array name on the line.
    fn name(&self) -> String {
        self.w.get(1).map(|s| decode_name(s)).unwrap_or_default()
    }
}

fn bad_line(key: &str, w: &[String], path: &Path) -> Error {
    Error::input(path, format!("bad {key} line \"{}\"", w.join(" ")))
}

/// `SCALARS name type [components]`, an optional `LOOKUP_TABLE` line, the values.
fn read_scalars(c: &mut Cursor, line: &AttributeLine, path: &Path) -> Result<Attribute> {
    let (w, n) = (line.w, line.n);
    let bad = || bad_line("SCALARS", w, path);
    if w.len() < 3 {
        return Err(bad());
    }
    let ty = scalar_type(&w[2], path)?;
    let comps = match w.get(3) {
        Some(s) => s.parse::<usize>().map_err(|_| bad())?,
        None => 1,
    };
    if !(1..=4).contains(&comps) {
        return Err(Error::input(
            path,
            format!("SCALARS with {comps} components (1 to 4 allowed)"),
        ));
    }
    if c.peek_keyword(path)?.as_deref() == Some("LOOKUP_TABLE") {
        c.words(path)?;
    }
    let name = line.name();
    let what = format!("SCALARS \"{name}\"");
    let data = c.values_of(line.index, ty, n * comps, &what, path)?;
    c.skip_metadata(path)?;
    Ok(Attribute {
        stored: c.stored.take(),
        name,
        components: comps,
        ty,
        data,
        scalars: true,
    })
}

/// `COLOR_SCALARS name components`: unsigned chars in a binary file, floats in [0, 1] in
/// an ASCII one (made unsigned chars as VTK does).
fn read_color_scalars(c: &mut Cursor, line: &AttributeLine, path: &Path) -> Result<Attribute> {
    let comps = parse_count(line.w, 2, "COLOR_SCALARS", path)?;
    let ty = if c.binary {
        ScalarType::U8
    } else {
        ScalarType::F32
    };
    let name = line.name();
    let mut data = c.values_of(
        line.index,
        ty,
        line.n.saturating_mul(comps),
        &format!("COLOR_SCALARS \"{name}\""),
        path,
    )?;
    if let Some(VoxelData::F32(v)) = &data {
        // As VTK reads them: ASCII colours are floats in [0, 1] for unsigned chars.
        data = Some(VoxelData::U8(
            v.iter()
                .map(|&f| (255.0 * f + 0.5).clamp(0.0, 255.0) as u8)
                .collect(),
        ));
    }
    c.skip_metadata(path)?;
    Ok(Attribute {
        stored: c.stored.take(),
        name,
        components: comps.max(1),
        ty: ScalarType::U8,
        data,
        scalars: false,
    })
}

/// `VECTORS`, `NORMALS`, `TENSORS`, `TENSORS6` (`KEY name type`, 3, 3, 9 or 6 components)
/// and `TEXTURE_COORDINATES name components type`.
fn read_tuples(c: &mut Cursor, line: &AttributeLine, key: &str, path: &Path) -> Result<Attribute> {
    let w = line.w;
    let bad = || bad_line(key, w, path);
    let (comps, ty) = match key {
        "TEXTURE_COORDINATES" => {
            let comps = parse_count(w, 2, key, path)?;
            (comps, scalar_type(w.get(3).ok_or_else(bad)?, path)?)
        }
        "TENSORS" => (9, scalar_type(w.get(2).ok_or_else(bad)?, path)?),
        "TENSORS6" => (6, scalar_type(w.get(2).ok_or_else(bad)?, path)?),
        _ => (3, scalar_type(w.get(2).ok_or_else(bad)?, path)?),
    };
    let name = line.name();
    let what = format!("{key} \"{name}\"");
    let data = c.values_of(line.index, ty, line.n.saturating_mul(comps), &what, path)?;
    c.skip_metadata(path)?;
    Ok(Attribute {
        stored: c.stored.take(),
        name,
        components: comps.max(1),
        ty,
        data,
        scalars: false,
    })
}

/// `FIELD name count` in an attribute section: `count` arrays of `n` tuples each, pushed
/// onto `arrays`.
fn read_field(
    c: &mut Cursor,
    w: &[String],
    assoc: Assoc,
    n: usize,
    enc: &str,
    arrays: &mut Vec<RawArray>,
    path: &Path,
) -> Result<()> {
    let narr = parse_count(w, 2, "FIELD", path)?;
    for _ in 0..narr {
        let (mut a, len) = read_field_array(c, arrays.len(), path)?;
        a.assoc = assoc;
        a.encoding = enc.to_string();
        if len != n * a.components {
            return Err(Error::input(
                path,
                format!(
                    "FIELD array \"{}\" has {} tuples but the {} data has {n}",
                    a.name,
                    len / a.components,
                    assoc.name()
                ),
            ));
        }
        arrays.push(a);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_str(s: &[u8]) -> Result<RawImage> {
        read(&s, Path::new("t.vtk"), Arrays::All)
    }

    #[test]
    fn ascii_with_aspect_ratio_and_two_arrays() {
        let r = read_str(
            b"# vtk DataFile Version 1.0\ntitle\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 2 1 1\n\
              ASPECT_RATIO 0.5 1 1\nORIGIN 1 2 3\nPOINT_DATA 2\nSCALARS a%20b short 2\nLOOKUP_TABLE default\n\
              1 -2 3 -4\nVECTORS v double\n1 2 3 4 5 6\n",
        )
        .unwrap();
        assert_eq!(r.spacing, DVec3::new(0.5, 1.0, 1.0));
        assert_eq!(r.origin, DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(r.arrays[0].name, "a b");
        assert_eq!(r.arrays[0].data, Some(VoxelData::I16(vec![1, -2, 3, -4])));
        assert_eq!(
            r.arrays[1].data,
            Some(VoxelData::F64(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
        );
        assert_eq!(r.active_scalars.as_deref(), Some("a b"));
    }

    /// Picking one array of a binary file reads its values only; of an ASCII file, all.
    #[test]
    fn a_picked_array_is_the_only_one_read_from_a_binary_file() {
        let head = "# vtk DataFile Version 3.0\nt\nBINARY\nDATASET STRUCTURED_POINTS\n\
                    DIMENSIONS 2 1 1\nSPACING 1 1 1\nORIGIN 0 0 0\nPOINT_DATA 2\n";
        let mut f = format!("{head}SCALARS a unsigned_char\nLOOKUP_TABLE default\n").into_bytes();
        f.extend_from_slice(&[1, 2]);
        f.extend_from_slice(b"\nVECTORS v short\n");
        f.extend_from_slice(&[0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6]);
        f.extend_from_slice(b"\nFIELD fd 1\nw 1 2 unsigned_char\n");
        f.extend_from_slice(&[8, 9, b'\n']);
        let pick = |name: &str| {
            let select = super::super::ArraySelect {
                array: Some(name.into()),
                ..Default::default()
            };
            let raw = read(&f, Path::new("t.vtk"), Arrays::Picked(&select)).unwrap();
            raw.arrays.into_iter().map(|a| a.data).collect::<Vec<_>>()
        };
        let v = Some(VoxelData::I16(vec![1, 2, 3, 4, 5, 6]));
        assert_eq!(pick("v"), [None, v.clone(), None]);
        assert_eq!(pick("w"), [None, None, Some(VoxelData::U8(vec![8, 9]))]);
        let all = read(&f, Path::new("t.vtk"), Arrays::All).unwrap();
        assert_eq!(all.arrays[0].data, Some(VoxelData::U8(vec![1, 2])));
        assert_eq!(all.arrays[1].data, v);
        let ascii = format!("{head}SCALARS a float\n1 2\nVECTORS v float\n1 2 3 4 5 6\n")
            .replace("BINARY", "ASCII")
            .into_bytes();
        let select = super::super::ArraySelect {
            array: Some("v".into()),
            ..Default::default()
        };
        let raw = read(&ascii, Path::new("t.vtk"), Arrays::Picked(&select)).unwrap();
        assert!(raw.arrays.iter().all(|a| a.data.is_some()));
    }

    /// Lines longer than the reader's chunk, and binary values whose header line and
    /// following keyword sit across chunk boundaries, read as when they are short.
    #[test]
    fn lines_across_the_read_chunks() {
        let body = |title: &str, pad: usize| {
            let mut f = format!(
                "# vtk DataFile Version 3.0\n{title}\nBINARY\nDATASET STRUCTURED_POINTS\n\
                 DIMENSIONS 2 1 1\nSPACING 1 1 1\nORIGIN 0 0 0\n{}POINT_DATA 2\n\
                 SCALARS s short\nLOOKUP_TABLE default\n",
                "\n".repeat(pad)
            )
            .into_bytes();
            f.extend_from_slice(&[0x01, 0x02, 0xff, 0xfe]);
            f.extend_from_slice(b"\nFIELD f 1\nt 1 2 unsigned_char\n");
            f.extend_from_slice(&[7, 9, b'\n']);
            f
        };
        let short = read_str(&body("t", 0)).unwrap();
        let want = [
            Some(VoxelData::I16(vec![0x0102, -2])),
            Some(VoxelData::U8(vec![7, 9])),
        ];
        assert_eq!(
            short
                .arrays
                .iter()
                .map(|a| a.data.clone())
                .collect::<Vec<_>>(),
            want
        );
        for (title, pad) in [
            ("x".repeat(LINE_CHUNK + 10), 0),
            ("t".into(), LINE_CHUNK - 40),
        ] {
            let long = read_str(&body(&title, pad)).unwrap();
            assert_eq!(
                long.arrays
                    .iter()
                    .map(|a| a.data.clone())
                    .collect::<Vec<_>>(),
                want
            );
            assert_eq!(long.point_dims(), [2, 1, 1]);
        }
    }

    #[test]
    fn binary_is_big_endian_and_checked_against_file_size() {
        let mut f = b"# vtk DataFile Version 3.0\nt\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS 2 1 1\n\
                      SPACING 1 1 1\nORIGIN 0 0 0\nPOINT_DATA 2\nSCALARS s unsigned_short\nLOOKUP_TABLE default\n"
            .to_vec();
        f.extend_from_slice(&[0x01, 0x02, 0xff, 0xfe, b'\n']);
        assert_eq!(
            read_str(&f).unwrap().arrays[0].data,
            Some(VoxelData::U16(vec![0x0102, 0xfffe]))
        );
        let e = read_str(&f[..f.len() - 3]).unwrap_err();
        assert!(e.message.contains("truncated"), "{}", e.message);
    }

    #[test]
    fn polydata_is_refused() {
        let e =
            read_str(b"# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 0 float\n")
                .unwrap_err();
        assert!(e.message.contains("only image data"), "{}", e.message);
    }
}
