//! Reader for XML `.vti` ImageData files: `format="ascii"`, `"binary"` (base64 inline) and
//! `"appended"` (raw or base64 `AppendedData`), no compressor or `vtkZLibDataCompressor`,
//! `vtkLZ4DataCompressor`, `vtkLZMADataCompressor`, `header_type` UInt32 or UInt64,
//! `byte_order` LittleEndian or BigEndian, `WholeExtent`, `Origin`, `Spacing`, `Direction`.
//!
//! The XML head is scanned by hand (attributes and the text of `DataArray`s), because raw
//! appended data is not XML and must be addressed by byte offset after the `_` marker, as VTK
//! itself does. Only the XML head and the bytes of the arrays asked for are read (the
//! appended data by offset, straight into the values when uncompressed). Every array's size
//! is checked against the file size before it is allocated, and every block header against
//! the bytes that are really there.

use super::{decode_into, parse_ascii, tokens, Arrays, Assoc, RawArray, RawImage};
use crate::volume::bytes::{cannot_read, Bytes, Region};
use crate::volume::{ScalarType, VoxelData};
use crate::{Error, Result};
use base64::engine::{DecodePaddingMode, GeneralPurpose, GeneralPurposeConfig};
use base64::Engine as _;
use glam::{DMat3, DVec3};
use std::io::Read;
use std::path::Path;

/// Largest ratio of uncompressed to compressed bytes accepted before allocating (deflate's
/// limit is about 1032:1; lz4's 255:1). Files past it are refused as damaged.
pub(crate) const MAX_COMPRESSION_RATIO: usize = 1100;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Compressor {
    None,
    Zlib,
    Lz4,
    Lzma,
}

#[derive(Clone, Copy)]
struct Encoding {
    big_endian: bool,
    header64: bool,
    compressor: Compressor,
}

pub(super) struct Tag<'a> {
    pub(super) name: &'a str,
    attrs: Vec<(&'a str, String)>,
    pub(super) closing: bool,
    pub(super) self_closing: bool,
}

impl Tag<'_> {
    pub(super) fn get(&self, k: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(n, _)| *n == k)
            .map(|(_, v)| v.as_str())
    }
}

fn unescape(s: &str) -> String {
    if !s.contains('&') {
        return s.to_string();
    }
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

/// Parses the tag starting at `b[0] == b'<'`; returns it and its length, or `None` when the
/// tag is not closed (a truncated file).
pub(super) fn parse_tag(b: &[u8]) -> Option<(Option<Tag<'_>>, usize)> {
    fn s(r: &[u8]) -> Option<&str> {
        std::str::from_utf8(r).ok()
    }
    if b.starts_with(b"<?") {
        let e = find(b, b"?>")?;
        return Some((None, e + 2));
    }
    if b.starts_with(b"<!--") {
        let e = find(b, b"-->")?;
        return Some((None, e + 3));
    }
    if b.starts_with(b"<!") {
        let e = b.iter().position(|&c| c == b'>')?;
        return Some((None, e + 1));
    }
    let closing = b.get(1) == Some(&b'/');
    let mut i = if closing { 2 } else { 1 };
    let name_start = i;
    while i < b.len() && !b[i].is_ascii_whitespace() && b[i] != b'>' && b[i] != b'/' {
        i += 1;
    }
    let name = s(&b[name_start..i])?;
    let mut attrs = Vec::new();
    loop {
        while i < b.len() && b[i].is_ascii_whitespace() {
            i += 1;
        }
        if i >= b.len() {
            return None;
        }
        match b[i] {
            b'>' => {
                return Some((
                    Some(Tag {
                        name,
                        attrs,
                        closing,
                        self_closing: false,
                    }),
                    i + 1,
                ));
            }
            b'/' => {
                if b.get(i + 1) != Some(&b'>') {
                    return None;
                }
                return Some((
                    Some(Tag {
                        name,
                        attrs,
                        closing,
                        self_closing: true,
                    }),
                    i + 2,
                ));
            }
            _ => {
                let ks = i;
                while i < b.len() && b[i] != b'=' && !b[i].is_ascii_whitespace() && b[i] != b'>' {
                    i += 1;
                }
                let key = s(&b[ks..i])?;
                while i < b.len() && b[i].is_ascii_whitespace() {
                    i += 1;
                }
                if b.get(i) != Some(&b'=') {
                    attrs.push((key, String::new()));
                    continue;
                }
                i += 1;
                while i < b.len() && b[i].is_ascii_whitespace() {
                    i += 1;
                }
                let q = *b.get(i)?;
                if q != b'"' && q != b'\'' {
                    return None;
                }
                let vs = i + 1;
                let ve = vs + b[vs..].iter().position(|&c| c == q)?;
                attrs.push((key, unescape(&String::from_utf8_lossy(&b[vs..ve]))));
                i = ve + 1;
            }
        }
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn rfind(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).rposition(|w| w == needle)
}

struct PendingArray {
    name: String,
    assoc: Assoc,
    ty: ScalarType,
    components: usize,
    format: String,
    offset: Option<usize>,
    text: (usize, usize),
}

pub(super) fn scalar_type(t: &str, path: &Path) -> Result<ScalarType> {
    Ok(match t {
        "Int8" | "Char" => ScalarType::I8,
        "UInt8" | "UnsignedChar" => ScalarType::U8,
        "Int16" | "Short" => ScalarType::I16,
        "UInt16" | "UnsignedShort" => ScalarType::U16,
        "Int32" | "Int" => ScalarType::I32,
        "UInt32" | "UnsignedInt" => ScalarType::U32,
        "Int64" | "Long" | "LongLong" | "IdType" => ScalarType::I64,
        "UInt64" | "UnsignedLong" | "UnsignedLongLong" => ScalarType::U64,
        "Float32" | "Float" => ScalarType::F32,
        "Float64" | "Double" => ScalarType::F64,
        other => {
            return Err(Error::input(
                path,
                format!("unsupported DataArray type \"{other}\" (supported: Int8..Int64, UInt8..UInt64, Float32, Float64)"),
            ))
        }
    })
}

fn numbers<const N: usize>(v: &str, what: &str, path: &Path) -> Result<[f64; N]> {
    let parts: Vec<f64> = v
        .split_whitespace()
        .filter_map(|x| x.parse().ok())
        .collect();
    if parts.len() != N || v.split_whitespace().count() != N {
        return Err(Error::input(
            path,
            format!("{what}=\"{v}\" must hold {N} numbers"),
        ));
    }
    Ok(parts.try_into().unwrap())
}

pub(super) fn extent(v: &str, what: &str, path: &Path) -> Result<[i64; 6]> {
    let parts: Vec<i64> = v
        .split_whitespace()
        .filter_map(|x| x.parse().ok())
        .collect();
    if parts.len() != 6 || v.split_whitespace().count() != 6 {
        return Err(Error::input(
            path,
            format!("{what}=\"{v}\" must hold 6 integers"),
        ));
    }
    let e: [i64; 6] = parts.try_into().unwrap();
    for a in 0..3 {
        if e[2 * a + 1] < e[2 * a] {
            return Err(Error::input(
                path,
                format!("{what}=\"{v}\" is empty along axis {a}"),
            ));
        }
    }
    Ok(e)
}

/// How many bytes the reader takes from the file at a time while looking for the end of
/// the XML head.
const HEAD_CHUNK: usize = 1 << 20;

/// How far from the file's end the closing `</AppendedData>` tag is looked for.
const TAIL: u64 = 1 << 16;

/// Where the appended data lies in the file: raw (not base64), and its bytes' range.
struct Appended {
    raw: bool,
    start: u64,
    end: u64,
}

/// Reads the XML head from `src`: the bytes before `<AppendedData` (all of them when there
/// is none), and where the appended data lies (after the `_` that follows the tag, to the
/// last `</AppendedData>`, or the file's end without one). The appended data itself is
/// not read.
fn split(src: &dyn Bytes, path: &Path) -> Result<(Vec<u8>, Option<Appended>)> {
    let file_len = src.size();
    let io = |e| Error::input(path, cannot_read(e));
    let mut buf: Vec<u8> = Vec::new();
    // Appends the next chunk; false at the end of the file.
    let more = |buf: &mut Vec<u8>| -> Result<bool> {
        let n = (file_len - buf.len() as u64).min(HEAD_CHUNK as u64) as usize;
        let at = buf.len();
        buf.resize(at + n, 0);
        src.read_at(at as u64, &mut buf[at..]).map_err(io)?;
        Ok(n > 0)
    };
    let needle = b"<AppendedData";
    let mut searched = 0;
    let p = loop {
        if let Some(p) = find(&buf[searched..], needle) {
            break searched + p;
        }
        searched = buf.len().saturating_sub(needle.len() - 1);
        if !more(&mut buf)? {
            return Ok((buf, None));
        }
    };
    // The whole tag, then the `_` after it.
    let (raw, after) = loop {
        if let Some((tag, len)) = parse_tag(&buf[p..]) {
            let encoding = tag.as_ref().and_then(|t| t.get("encoding"));
            break (encoding.unwrap_or("raw") == "raw", p + len);
        }
        if !more(&mut buf)? {
            return Err(Error::input(
                path,
                "the file is truncated inside the <AppendedData> tag",
            ));
        }
    };
    let start = loop {
        if let Some(us) = buf[after..].iter().position(|&c| c == b'_') {
            break after + us + 1;
        }
        if !more(&mut buf)? {
            return Err(Error::input(
                path,
                "the file is truncated: <AppendedData> has no '_' marker",
            ));
        }
    };
    buf.truncate(p);
    let start = start as u64;
    let tail_start = file_len.saturating_sub(TAIL).max(start);
    let tail = Region {
        src,
        start: tail_start,
        len: file_len - tail_start,
    }
    .read_vec(0, (file_len - tail_start) as usize)
    .map_err(io)?;
    let end = rfind(&tail, b"</AppendedData>").map_or(file_len, |e| tail_start + e as u64);
    Ok((buf, Some(Appended { raw, start, end })))
}

/// Reads the image in `src`, decoding the arrays `wanted` names (the others are listed,
/// with no values).
pub(crate) fn read(src: &dyn Bytes, path: &Path, wanted: Arrays) -> Result<RawImage> {
    let (head, appended) = split(src, path)?;
    let parsed = parse_head(&head, appended.is_some(), path)?;
    let raw_appended = appended.as_ref().is_none_or(|a| a.raw);
    let mut raw = listing(&parsed, raw_appended);
    let arrays = ArrayValues::new(src, path, &head, appended, &parsed);
    for i in wanted.indices(&raw, path)? {
        let d = match parsed.arrays[i].assoc {
            Assoc::Point => raw.point_dims(),
            Assoc::Cell => raw.cell_dims(),
        };
        // In u128: a damaged extent's product may not fit a usize.
        let tuples = d.iter().map(|&n| n as u128).product();
        if let Arrays::Located(_) = wanted {
            raw.arrays[i].stored = arrays.stored(&parsed.arrays[i], tuples)?;
            continue;
        }
        raw.arrays[i].data = Some(arrays.decode(&parsed.arrays[i], tuples)?);
    }
    Ok(raw)
}

/// What the XML head declares: how the data is stored, the image's geometry and its arrays
/// (with where their values are, not yet decoded).
struct Head {
    enc: Encoding,
    version: String,
    whole: [i64; 6],
    origin: DVec3,
    spacing: DVec3,
    direction: DMat3,
    active: Option<String>,
    arrays: Vec<PendingArray>,
}

/// The `<ImageData>` attributes seen so far (VTK's defaults for the ones not given).
/// (`<PImageData>` of a `.pvti` has the same.)
pub(super) struct ImageAttrs {
    pub(super) whole: Option<[i64; 6]>,
    pub(super) origin: DVec3,
    pub(super) spacing: DVec3,
    pub(super) direction: DMat3,
}

impl ImageAttrs {
    pub(super) const DEFAULT: ImageAttrs = ImageAttrs {
        whole: None,
        origin: DVec3::ZERO,
        spacing: DVec3::ONE,
        direction: DMat3::IDENTITY,
    };

    /// Takes the attributes `tag` gives.
    pub(super) fn read(&mut self, tag: &Tag, path: &Path) -> Result<()> {
        let we = tag
            .get("WholeExtent")
            .ok_or_else(|| Error::input(path, format!("<{}> has no WholeExtent", tag.name)))?;
        self.whole = Some(extent(we, "WholeExtent", path)?);
        if let Some(v) = tag.get("Origin") {
            self.origin = DVec3::from_array(numbers::<3>(v, "Origin", path)?);
        }
        if let Some(v) = tag.get("Spacing") {
            self.spacing = DVec3::from_array(numbers::<3>(v, "Spacing", path)?);
        }
        if let Some(v) = tag.get("Direction") {
            // Row-major in the file; our columns are the axis directions.
            let m = numbers::<9>(v, "Direction", path)?;
            self.direction = DMat3::from_cols_array(&m).transpose();
        }
        Ok(())
    }
}

/// The state of the scan over the head's tags.
struct HeadScan {
    enc: Encoding,
    version: String,
    image: ImageAttrs,
    pieces: usize,
    piece_extent: Option<[i64; 6]>,
    /// The `<PointData>` or `<CellData>` section the scan is in.
    section: Option<Assoc>,
    active: Option<String>,
    pending: Vec<PendingArray>,
    /// The `<DataArray>` whose text runs to the next tag.
    open_array: Option<usize>,
    seen_vtkfile: bool,
    closed_image: bool,
    closed_file: bool,
}

/// Scans the tags of the XML `head`: the `<VTKFile>` encoding, the `<ImageData>` geometry,
/// its one `<Piece>`, and the `<DataArray>`s of its `<PointData>` and `<CellData>` with the
/// range of `head` their text is in. `appended`: the file has `<AppendedData>` (then the
/// head may end after `</ImageData>`).
fn parse_head(head: &[u8], appended: bool, path: &Path) -> Result<Head> {
    let mut scan = HeadScan {
        enc: Encoding {
            big_endian: false,
            header64: false,
            compressor: Compressor::None,
        },
        version: String::from("?"),
        image: ImageAttrs::DEFAULT,
        pieces: 0,
        piece_extent: None,
        section: None,
        active: None,
        pending: Vec::new(),
        open_array: None,
        seen_vtkfile: false,
        closed_image: false,
        closed_file: false,
    };
    let mut i = 0usize;
    while let Some(lt) = head[i..].iter().position(|&c| c == b'<') {
        let at = i + lt;
        if let Some(k) = scan.open_array.take() {
            scan.pending[k].text = (i, at);
        }
        let Some((tag, len)) = parse_tag(&head[at..]) else {
            return Err(Error::input(
                path,
                "the XML is truncated or damaged (an unclosed tag); the file is incomplete",
            ));
        };
        i = at + len;
        if let Some(tag) = tag {
            scan.tag(&tag, i, path)?;
        }
    }
    scan.finish(appended, path)
}

impl HeadScan {
    /// Takes in `tag`, which ends at `end` in the head.
    fn tag(&mut self, tag: &Tag, end: usize, path: &Path) -> Result<()> {
        if tag.closing {
            match tag.name {
                "PointData" | "CellData" => self.section = None,
                "ImageData" => self.closed_image = true,
                "VTKFile" => self.closed_file = true,
                _ => {}
            }
            return Ok(());
        }
        match tag.name {
            "VTKFile" => {
                self.seen_vtkfile = true;
                (self.version, self.enc) = file_encoding(tag, path)?;
            }
            "ImageData" => self.image.read(tag, path)?,
            "Piece" => {
                self.pieces += 1;
                if let Some(v) = tag.get("Extent") {
                    self.piece_extent = Some(extent(v, "Piece Extent", path)?);
                }
            }
            "PointData" | "CellData" => {
                let a = if tag.name == "PointData" {
                    Assoc::Point
                } else {
                    Assoc::Cell
                };
                if a == Assoc::Point {
                    self.active = tag.get("Scalars").map(str::to_string);
                }
                self.section = (!tag.self_closing).then_some(a);
            }
            "DataArray" => {
                let Some(assoc) = self.section else {
                    return Ok(());
                };
                self.pending.push(pending_array(tag, assoc, end, path)?);
                if !tag.self_closing {
                    self.open_array = Some(self.pending.len() - 1);
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// The head scanned, checked to be a whole file of one piece covering the image.
    fn finish(self, appended: bool, path: &Path) -> Result<Head> {
        if !self.seen_vtkfile {
            return Err(Error::input(
                path,
                "not a VTK XML file: no <VTKFile> element",
            ));
        }
        let complete = if appended {
            self.closed_image || self.closed_file
        } else {
            self.closed_file
        };
        if !complete {
            return Err(Error::input(
                path,
                "the XML is truncated: the closing </ImageData> or </VTKFile> tag is missing; the file is incomplete",
            ));
        }
        let whole = self
            .image
            .whole
            .ok_or_else(|| Error::input(path, "no <ImageData> element"))?;
        let pieces = self.pieces;
        if pieces > 1 {
            return Err(Error::input(
                path,
                format!(
                    "the image has {pieces} pieces; only single-piece .vti files are supported"
                ),
            ));
        }
        if let Some(pe) = self.piece_extent {
            if pe != whole {
                return Err(Error::input(
                    path,
                    format!("the piece extent {pe:?} differs from the WholeExtent {whole:?}; only a piece covering the whole image is supported"),
                ));
            }
        }
        Ok(Head {
            enc: self.enc,
            version: self.version,
            whole,
            origin: self.image.origin,
            spacing: self.image.spacing,
            direction: self.image.direction,
            active: self.active,
            arrays: self.pending,
        })
    }
}

/// The file's version and encoding from its `<VTKFile>` tag; an error for a dataset type
/// other than ImageData.
fn file_encoding(tag: &Tag, path: &Path) -> Result<(String, Encoding)> {
    let ty = tag.get("type").unwrap_or("");
    if ty != "ImageData" {
        let hint = if ty == "PImageData" {
            "a piece of a .pvti must be a .vti file"
        } else {
            "resample it to an image (e.g. ParaView's Resample To Image) and save it as .vti"
        };
        return Err(Error::input(
            path,
            format!("this is a {ty} file: only image data (STRUCTURED_POINTS / ImageData) is supported; {hint}"),
        ));
    }
    let version = tag.get("version").unwrap_or("?").to_string();
    let big_endian = match tag.get("byte_order").unwrap_or("LittleEndian") {
        "LittleEndian" => false,
        "BigEndian" => true,
        o => return Err(Error::input(path, format!("unknown byte_order \"{o}\""))),
    };
    let header64 = match tag.get("header_type").unwrap_or("UInt32") {
        "UInt32" => false,
        "UInt64" => true,
        o => {
            return Err(Error::input(
                path,
                format!("unsupported header_type \"{o}\" (UInt32 or UInt64)"),
            ))
        }
    };
    let compressor = match tag.get("compressor").unwrap_or("") {
        "" => Compressor::None,
        "vtkZLibDataCompressor" => Compressor::Zlib,
        "vtkLZ4DataCompressor" => Compressor::Lz4,
        "vtkLZMADataCompressor" => Compressor::Lzma,
        o => {
            return Err(Error::input(
                path,
                format!("unsupported compressor \"{o}\" (zlib, lz4 and lzma are supported)"),
            ))
        }
    };
    let enc = Encoding {
        big_endian,
        header64,
        compressor,
    };
    Ok((version, enc))
}

/// The array a `<DataArray>` tag in section `assoc` declares, its text starting at `text`
/// in the head.
fn pending_array(tag: &Tag, assoc: Assoc, text: usize, path: &Path) -> Result<PendingArray> {
    let ty = scalar_type(tag.get("type").unwrap_or(""), path)?;
    let components = match tag.get("NumberOfComponents") {
        Some(v) => v
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|&n| n >= 1)
            .ok_or_else(|| Error::input(path, format!("bad NumberOfComponents=\"{v}\"")))?,
        None => 1,
    };
    let offset = match tag.get("offset") {
        Some(v) => Some(
            v.trim()
                .parse::<usize>()
                .map_err(|_| Error::input(path, format!("bad offset=\"{v}\"")))?,
        ),
        None => None,
    };
    Ok(PendingArray {
        name: tag.get("Name").unwrap_or("").to_string(),
        assoc,
        ty,
        components,
        format: tag.get("format").unwrap_or("ascii").to_string(),
        offset,
        text: (text, text),
    })
}

/// The image the head describes, its arrays listed without values. `raw_appended`: the
/// appended data (if any) is raw, not base64.
fn listing(h: &Head, raw_appended: bool) -> RawImage {
    let enc = h.enc;
    let format = format!(
        "VTK XML ImageData {}, {}, header {}, {}",
        h.version,
        if enc.big_endian {
            "BigEndian"
        } else {
            "LittleEndian"
        },
        if enc.header64 { "UInt64" } else { "UInt32" },
        match enc.compressor {
            Compressor::None => "not compressed",
            Compressor::Zlib => "zlib",
            Compressor::Lz4 => "lz4",
            Compressor::Lzma => "lzma",
        }
    );
    let arrays = h
        .arrays
        .iter()
        .map(|p| RawArray {
            name: p.name.clone(),
            assoc: p.assoc,
            ty: p.ty,
            components: p.components,
            data: None,
            encoding: match p.format.as_str() {
                "appended" if raw_appended => {
                    format!("appended raw{}", comp_suffix(enc.compressor))
                }
                "appended" => format!("appended base64{}", comp_suffix(enc.compressor)),
                "binary" => format!("binary (base64){}", comp_suffix(enc.compressor)),
                other => other.to_string(),
            },
            stored: None,
        })
        .collect();
    RawImage {
        format,
        extent: h.whole,
        origin: h.origin,
        spacing: h.spacing,
        direction: h.direction,
        arrays,
        active_scalars: h.active.clone(),
    }
}

/// Where the values of the head's arrays are, and how they are stored.
struct ArrayValues<'a> {
    src: &'a dyn Bytes,
    path: &'a Path,
    head: &'a [u8],
    appended: Option<Appended>,
    /// The offsets of the appended arrays, sorted and without repeats: each one's data
    /// ends where the next begins.
    offsets: Vec<usize>,
    enc: Encoding,
    whole: [i64; 6],
}

impl<'a> ArrayValues<'a> {
    fn new(
        src: &'a dyn Bytes,
        path: &'a Path,
        head: &'a [u8],
        appended: Option<Appended>,
        parsed: &Head,
    ) -> Self {
        let mut offsets: Vec<usize> = parsed
            .arrays
            .iter()
            .filter(|p| p.format == "appended")
            .filter_map(|p| p.offset)
            .collect();
        offsets.sort_unstable();
        offsets.dedup();
        ArrayValues {
            src,
            path,
            head,
            appended,
            offsets,
            enc: parsed.enc,
            whole: parsed.whole,
        }
    }

    /// The values of array `p`, `tuples` tuples of them.
    fn decode(&self, p: &PendingArray, tuples: u128) -> Result<VoxelData> {
        let what = format!("{} array \"{}\"", p.assoc.name(), p.name);
        let fail = |e: String| Error::input(self.path, format!("{what}: {e}"));
        let n = self.count(p, tuples).map_err(fail)?;
        let text = &self.head[p.text.0..p.text.1];
        match p.format.as_str() {
            "ascii" => parse_ascii(p.ty, &mut tokens(text), n).map_err(fail),
            "binary" => {
                let decoded = b64(text).map_err(fail)?;
                values(Region::all(&decoded), self.enc, p.ty, n).map_err(fail)
            }
            "appended" => {
                let Some(app) = &self.appended else {
                    return Err(Error::input(
                        self.path,
                        format!("{what} is appended but the file has no <AppendedData>"),
                    ));
                };
                self.appended_values(app, p, n).map_err(fail)
            }
            other => Err(fail(format!("unknown format=\"{other}\""))),
        }
    }

    /// Where array `p`'s values (`tuples` tuples) lie in the file when they are raw
    /// appended, uncompressed or in compressed blocks (None otherwise), checked against its
    /// data header and the file's size.
    fn stored(&self, p: &PendingArray, tuples: u128) -> Result<Option<super::Stored>> {
        let Some(app) = self.appended.as_ref().filter(|a| a.raw) else {
            return Ok(None);
        };
        if p.format != "appended" {
            return Ok(None);
        }
        let what = format!("{} array \"{}\"", p.assoc.name(), p.name);
        let fail = |e: String| Error::input(self.path, format!("{what}: {e}"));
        let bytes = tuples * p.components as u128 * p.ty.size_bytes() as u128;
        let region = self.appended_region(app, p).map_err(fail)?;
        let big_endian = self.enc.big_endian;
        if self.enc.compressor == Compressor::None {
            let at = raw_block(region, self.enc, bytes).map_err(fail)?;
            return Ok(Some(super::Stored {
                offset: region.start + at,
                big_endian,
                blocks: None,
            }));
        }
        let table = block_table(region, self.enc, bytes).map_err(fail)?;
        if table.block == 0 {
            // Only the whole array can be decoded: it is read into memory.
            return Ok(None);
        }
        let mut starts = Vec::with_capacity(table.sizes.len() + 1);
        let mut at = region.start + table.pos;
        starts.push(at);
        for &size in &table.sizes {
            at += size;
            starts.push(at);
        }
        Ok(Some(super::Stored {
            offset: region.start + table.pos,
            big_endian,
            blocks: Some(std::sync::Arc::new(super::Blocks {
                codec: self.enc.compressor,
                block: table.block,
                starts,
                total: bytes as u64,
            })),
        }))
    }

    /// How many values array `p` of `tuples` tuples holds, refused when the file is too
    /// small to hold them (even compressed) before anything is allocated.
    fn count(&self, p: &PendingArray, tuples: u128) -> std::result::Result<usize, String> {
        let file_len = self.src.size();
        let n128 = tuples * p.components as u128;
        let bytes128 = n128 * p.ty.size_bytes() as u128;
        let limit = match (p.format.as_str(), self.enc.compressor) {
            ("ascii", _) | (_, Compressor::None) => file_len as u128,
            _ => file_len as u128 * MAX_COMPRESSION_RATIO as u128,
        };
        let cmp = if p.format == "ascii" { n128 } else { bytes128 };
        if cmp > limit {
            let whole = self.whole;
            return Err(format!(
                "the extent {whole:?} claims {n128} values ({bytes128} bytes), impossible for the file size \
                 ({file_len} bytes); refusing to allocate: the header is wrong or the file is truncated"
            ));
        }
        if tuples > crate::volume::MAX_POINTS as u128 {
            return Err(format!(
                "the extent {:?} gives {tuples} points, more than the 2^40 a volume may have",
                self.whole
            ));
        }
        crate::memory::check(bytes128, "the array's values")?;
        Ok(n128 as usize)
    }

    /// The `n` values of appended array `p`: its data block runs from its offset to the
    /// next array's (or the end of the appended data).
    fn appended_values(
        &self,
        app: &Appended,
        p: &PendingArray,
        n: usize,
    ) -> std::result::Result<VoxelData, String> {
        let region = self.appended_region(app, p)?;
        if app.raw {
            return values(region, self.enc, p.ty, n);
        }
        let text = region
            .read_vec(0, region.len as usize)
            .map_err(cannot_read)?;
        let decoded = b64(&text)?;
        values(Region::all(&decoded), self.enc, p.ty, n)
    }

    /// The data block of appended array `p`: from its offset to the next array's (or the
    /// end of the appended data).
    fn appended_region(
        &self,
        app: &Appended,
        p: &PendingArray,
    ) -> std::result::Result<Region<'a>, String> {
        let len = app.end - app.start;
        let off = p.offset.unwrap_or(0) as u64;
        if off > len {
            return Err(format!(
                "offset {off} is past the end of the appended data ({len} bytes); the file is truncated"
            ));
        }
        let end = self
            .offsets
            .iter()
            .map(|&o| o as u64)
            .find(|&o| o > off)
            .unwrap_or(len)
            .min(len);
        Ok(Region {
            src: self.src,
            start: app.start + off,
            len: end - off,
        })
    }
}

fn comp_suffix(c: Compressor) -> &'static str {
    match c {
        Compressor::None => "",
        Compressor::Zlib => ", zlib",
        Compressor::Lz4 => ", lz4",
        Compressor::Lzma => ", lzma",
    }
}

/// Decodes base64 that may be several independently padded chunks (VTK encodes the block
/// header and the data separately), ignoring whitespace.
fn b64(text: &[u8]) -> std::result::Result<Vec<u8>, String> {
    const ENGINE: GeneralPurpose = GeneralPurpose::new(
        &base64::alphabet::STANDARD,
        GeneralPurposeConfig::new()
            .with_decode_allow_trailing_bits(true)
            .with_decode_padding_mode(DecodePaddingMode::Indifferent),
    );
    let clean: Vec<u8> = text
        .iter()
        .copied()
        .filter(|c| !c.is_ascii_whitespace())
        .collect();
    let mut out = Vec::with_capacity(clean.len() / 4 * 3 + 3);
    let mut start = 0;
    let mut i = 0;
    while i < clean.len() {
        if clean[i] == b'=' {
            while i < clean.len() && clean[i] == b'=' {
                i += 1;
            }
            ENGINE
                .decode_vec(&clean[start..i], &mut out)
                .map_err(|e| format!("bad base64 data ({e})"))?;
            start = i;
        } else {
            i += 1;
        }
    }
    if start < clean.len() {
        let tail = &clean[start..];
        // A chunk cut short (a truncated file) cannot be decoded in full: keep the whole groups.
        let whole = tail.len() / 4 * 4;
        ENGINE
            .decode_vec(&tail[..whole], &mut out)
            .map_err(|e| format!("bad base64 data ({e})"))?;
        if whole < tail.len() {
            let mut last = tail[whole..].to_vec();
            while last.len() & 3 != 0 {
                last.push(b'=');
            }
            if let Ok(v) = ENGINE.decode(&last) {
                out.extend_from_slice(&v);
            }
        }
    }
    Ok(out)
}

/// The `n` values of type `ty` of data block `b` (its header, then its bytes), read or
/// decompressed straight into the values' memory.
fn values(
    b: Region,
    enc: Encoding,
    ty: ScalarType,
    n: usize,
) -> std::result::Result<VoxelData, String> {
    decode_into(ty, n, enc.big_endian, |dst| unpack(b, enc, dst))
}

/// Checks data block `b`'s header against the bytes of values `out` holds, and fills it:
/// with the block's bytes when uncompressed, decompressed otherwise.
fn unpack(b: Region, enc: Encoding, out: &mut [u8]) -> std::result::Result<(), String> {
    let expected = out.len();
    if enc.compressor == Compressor::None {
        let at = raw_block(b, enc, expected as u128)?;
        return b.read_at(at, out).map_err(cannot_read);
    }
    let t = block_table(b, enc, expected as u128)?;
    inflate_blocks(b, enc.compressor, t.pos, t.block as usize, &t.sizes, out)
}

/// A compressed data block's header: where its first block begins in it, the uncompressed
/// bytes per block and each block's compressed size.
struct BlockTable {
    pos: u64,
    block: u64,
    sizes: Vec<u64>,
}

/// The header of compressed data block `b`, checked against the `expected` bytes of values
/// and against its length.
fn block_table(
    b: Region,
    enc: Encoding,
    expected: u128,
) -> std::result::Result<BlockTable, String> {
    let hs = if enc.header64 { 8 } else { 4 };
    let header = |count: usize| header_numbers(b, enc, count);
    let nblocks = header(1)?[0];
    if nblocks.saturating_mul(hs as u64) > b.len {
        return Err(format!(
            "the file is truncated or damaged: the header claims {nblocks} compressed blocks"
        ));
    }
    let nblocks = nblocks as usize;
    let numbers = header(3 + nblocks)?;
    let (block, last) = (numbers[1], numbers[2]);
    let total: u64 = if nblocks == 0 {
        0
    } else {
        (nblocks as u64 - 1)
            .saturating_mul(block)
            .saturating_add(if last == 0 { block } else { last })
    };
    if total as u128 != expected {
        return Err(format!(
            "the compressed data holds {total} bytes but the extent needs {expected} bytes of values; the file is inconsistent"
        ));
    }
    let sizes = numbers[3..].to_vec();
    let pos = ((3 + nblocks) * hs) as u64;
    let compressed = sizes.iter().fold(0u64, |t, &s| t.saturating_add(s));
    if pos.saturating_add(compressed) > b.len {
        return Err(format!(
            "the file is truncated: the {nblocks} compressed blocks need {compressed} bytes, {} are there",
            b.len.saturating_sub(pos)
        ));
    }
    Ok(BlockTable { pos, block, sizes })
}

/// The first `count` numbers of data block `b`'s header.
fn header_numbers(b: Region, enc: Encoding, count: usize) -> std::result::Result<Vec<u64>, String> {
    let hs = if enc.header64 { 8 } else { 4 };
    let need = count * hs;
    if (need as u64) > b.len {
        return Err(format!(
            "the file is truncated: the data header needs {need} bytes, only {} are there",
            b.len
        ));
    }
    let bytes = b.read_vec(0, need).map_err(cannot_read)?;
    Ok(bytes
        .chunks_exact(hs)
        .map(|s| match (enc.header64, enc.big_endian) {
            (true, true) => u64::from_be_bytes(s.try_into().unwrap()),
            (true, false) => u64::from_le_bytes(s.try_into().unwrap()),
            (false, true) => u32::from_be_bytes(s.try_into().unwrap()) as u64,
            (false, false) => u32::from_le_bytes(s.try_into().unwrap()) as u64,
        })
        .collect())
}

/// Where the `expected` bytes of values of uncompressed data block `b` begin in it, checked
/// against its header and its length.
fn raw_block(b: Region, enc: Encoding, expected: u128) -> std::result::Result<u64, String> {
    let declared = header_numbers(b, enc, 1)?[0];
    if declared as u128 != expected {
        return Err(format!(
            "the data header declares {declared} bytes but the extent needs {expected} bytes of values; the file is inconsistent"
        ));
    }
    let hs = if enc.header64 { 8 } else { 4 };
    let there = b.len - hs;
    if (there as u128) < expected {
        return Err(format!(
            "the file is truncated: {expected} bytes of values needed, {there} found"
        ));
    }
    Ok(hs)
}

/// Decompresses the blocks of sizes `sizes` that follow each other from `pos` in `b`, each
/// into its part of `out` (`block` bytes, the last one the rest), in parallel; the error
/// is the first damaged block's.
fn inflate_blocks(
    b: Region,
    compressor: Compressor,
    pos: u64,
    block: usize,
    sizes: &[u64],
    out: &mut [u8],
) -> std::result::Result<(), String> {
    let nblocks = sizes.len();
    // Each block's place in the file and its part of the output (the last one to the end),
    // cut up front so that the blocks are read and decompressed in parallel into disjoint
    // slices, with only the blocks in flight in memory.
    let mut jobs = Vec::with_capacity(nblocks);
    let (mut at, mut rest) = (pos, out);
    for (k, &cs) in sizes.iter().enumerate() {
        let len = if k + 1 == nblocks {
            rest.len()
        } else {
            block.min(rest.len())
        };
        let (dst, tail) = std::mem::take(&mut rest).split_at_mut(len);
        rest = tail;
        jobs.push((k, at, cs as usize, dst));
        at += cs;
    }
    use rayon::prelude::*;
    // Every block's outcome, so that the error reported is the first damaged block's.
    let outcomes: Vec<std::result::Result<(), String>> = jobs
        .into_par_iter()
        .map_init(libdeflater::Decompressor::new, |zlib, (k, at, cs, dst)| {
            let input = &b.read_vec(at, cs).map_err(cannot_read)?[..];
            inflate(compressor, zlib, k, input, dst)
        })
        .collect();
    outcomes.into_iter().collect()
}

/// Decompresses block `k`, `input`, into exactly `dst`: an error when the block is damaged
/// or does not hold exactly `dst.len()` bytes (read through `zlib` for zlib).
pub(super) fn inflate(
    compressor: Compressor,
    zlib: &mut libdeflater::Decompressor,
    k: usize,
    input: &[u8],
    dst: &mut [u8],
) -> std::result::Result<(), String> {
    let (name, got) = match compressor {
        Compressor::Zlib => {
            let got = zlib.zlib_decompress(input, dst).map_err(|e| match e {
                libdeflater::DecompressionError::InsufficientSpace => format!(
                    "zlib block {k} holds more than the {} bytes the header declares; the file is inconsistent",
                    dst.len()
                ),
                libdeflater::DecompressionError::BadData => {
                    format!("zlib block {k} is damaged or truncated (not a valid zlib stream)")
                }
            })?;
            ("zlib", got)
        }
        Compressor::Lz4 => {
            let got = lz4_flex::block::decompress_into(input, dst)
                .map_err(|e| format!("lz4 block {k} is damaged or truncated ({e})"))?;
            ("lz4", got)
        }
        Compressor::Lzma => {
            return liblzma::read::XzDecoder::new(input)
                .read_exact(dst)
                .map_err(|e| format!("lzma block {k} is damaged or truncated ({e})"));
        }
        Compressor::None => unreachable!(),
    };
    if got != dst.len() {
        return Err(format!(
            "{name} block {k} gave {got} bytes, {} expected",
            dst.len()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::VoxelData;

    #[test]
    fn ascii_vti_with_direction_and_extent() {
        let f = br#"<?xml version="1.0"?>
<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian">
 <ImageData WholeExtent="1 2 0 0 0 0" Origin="0.1 0 0" Spacing="0.5 1 1" Direction="0 -1 0 1 0 0 0 0 1">
  <Piece Extent="1 2 0 0 0 0"><PointData Scalars="s">
   <DataArray type="Float64" Name="s" format="ascii">0.1 nan</DataArray>
  </PointData><CellData></CellData></Piece>
 </ImageData>
</VTKFile>"#;
        let r = read(&f, Path::new("t.vti"), Arrays::All).unwrap();
        assert_eq!(r.extent, [1, 2, 0, 0, 0, 0]);
        assert_eq!(r.origin.x, 0.1);
        // Row-major (0 -1 0 / 1 0 0 / 0 0 1): the i axis points along +y.
        assert_eq!(r.direction.x_axis, DVec3::new(0.0, 1.0, 0.0));
        let Some(VoxelData::F64(v)) = &r.arrays[0].data else {
            panic!()
        };
        assert_eq!(v[0], 0.1);
        assert!(v[1].is_nan());
    }

    /// An extent of 2^64 points (0 in 64-bit arithmetic) is refused as impossible for the
    /// file's size, not wrapped into a small one.
    #[test]
    fn an_extent_past_64_bits_is_refused() {
        let f = br#"<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian">
 <ImageData WholeExtent="0 4294967295 0 4294967295 0 0" Origin="0 0 0" Spacing="1 1 1">
  <Piece><PointData><DataArray type="UInt8" Name="s" format="ascii">1</DataArray>
  </PointData></Piece>
 </ImageData>
</VTKFile>"#;
        let e = read(&f, Path::new("t.vti"), Arrays::All).unwrap_err();
        assert!(e.message.contains("refusing to allocate"), "{}", e.message);
    }

    #[test]
    fn base64_in_separately_padded_chunks() {
        let a = base64::engine::general_purpose::STANDARD.encode([1u8, 2, 3, 4]);
        let b = base64::engine::general_purpose::STANDARD.encode([5u8, 6]);
        assert_eq!(
            b64(format!("{a}\n {b}").as_bytes()).unwrap(),
            vec![1, 2, 3, 4, 5, 6]
        );
    }

    #[test]
    fn compressed_header_must_match_the_extent() {
        let enc = Encoding {
            big_endian: false,
            header64: false,
            compressor: Compressor::Zlib,
        };
        let mut h = Vec::new();
        for v in [1u32, 1 << 30, 1 << 30, 10] {
            h.extend_from_slice(&v.to_le_bytes());
        }
        let mut out = [0u8; 8];
        assert!(unpack(Region::all(&h), enc, &mut out)
            .unwrap_err()
            .contains("inconsistent"));
        let short = h[..6].to_vec();
        assert!(unpack(Region::all(&short), enc, &mut out)
            .unwrap_err()
            .contains("truncated"));
    }

    const ZLIB: Encoding = Encoding {
        big_endian: false,
        header64: false,
        compressor: Compressor::Zlib,
    };

    fn zlib(data: &[u8]) -> Vec<u8> {
        let mut z = libdeflater::Compressor::new(Default::default());
        super::super::write::zlib(&mut z, data).unwrap()
    }

    /// A compressed data block (UInt32 header): `blocks` stand for `block`-byte parts of the
    /// data, the last one `last` bytes (0: a whole block).
    fn pack(blocks: &[Vec<u8>], block: usize, last: usize) -> Vec<u8> {
        let mut b = Vec::new();
        for v in [blocks.len(), block, last] {
            b.extend_from_slice(&(v as u32).to_le_bytes());
        }
        for z in blocks {
            b.extend_from_slice(&(z.len() as u32).to_le_bytes());
        }
        blocks.iter().for_each(|z| b.extend_from_slice(z));
        b
    }

    /// Many zlib blocks (decompressed in parallel) give the data back in order, and the
    /// error for damaged blocks names the first of them.
    #[test]
    fn blocks_decompress_in_order_and_report_the_first_damage() {
        let enc = ZLIB;
        let data: Vec<u8> = (0..1000u32).map(|i| (i * 37 % 251) as u8).collect();
        let block = 64;
        let blocks: Vec<Vec<u8>> = data.chunks(block).map(zlib).collect();
        let pack = |blocks: &[Vec<u8>]| pack(blocks, block, data.len() % block);
        assert_eq!(blocks.len(), 16);
        let mut out = vec![0u8; data.len()];
        unpack(Region::all(&pack(&blocks)), enc, &mut out).unwrap();
        assert_eq!(out, data);
        let mut damaged = blocks.clone();
        for k in [5, 11] {
            damaged[k] = vec![0xff; damaged[k].len()];
        }
        let e = unpack(Region::all(&pack(&damaged)), enc, &mut out).unwrap_err();
        assert!(e.contains("zlib block 5 "), "{e}");
    }

    /// A zlib block that inflates to fewer or more bytes than the header gives it is an
    /// error, not a short or cut-off block.
    #[test]
    fn a_zlib_block_of_the_wrong_size_is_an_error() {
        let data: Vec<u8> = (0..100u8).collect();
        let mut out = vec![0u8; 100];
        // Two blocks of 50 bytes declared; the second holds 49, then 51.
        for (second, says) in [
            (&data[50..99], "zlib block 1 gave 49 bytes, 50 expected"),
            (&data[49..], "zlib block 1 holds more than the 50 bytes"),
        ] {
            let blocks = [zlib(&data[..50]), zlib(second)];
            let e = unpack(Region::all(&pack(&blocks, 50, 50)), ZLIB, &mut out).unwrap_err();
            assert!(e.contains(says), "{e}");
        }
        let blocks = [zlib(&data[..50]), zlib(&data[50..])];
        unpack(Region::all(&pack(&blocks, 50, 50)), ZLIB, &mut out).unwrap();
        assert_eq!(out, data);
    }

    /// A damaged zlib block in a whole file: an input error naming the file, the array and
    /// the block, for every byte of the stream that is flipped.
    #[test]
    fn a_corrupt_zlib_block_names_the_file_and_the_array() {
        let values: Vec<u8> = (0..4 * 3 * 2u32)
            .flat_map(|v| (v as f32).to_le_bytes())
            .collect();
        let z = zlib(&values);
        let file = |block: &[u8]| {
            let mut f = br#"<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" compressor="vtkZLibDataCompressor">
 <ImageData WholeExtent="0 3 0 2 0 1" Origin="0 0 0" Spacing="1 1 1">
  <Piece><PointData><DataArray type="Float32" Name="rho" format="appended" offset="0"/>
  </PointData></Piece>
 </ImageData>
 <AppendedData encoding="raw">_"#
                .to_vec();
            f.extend_from_slice(&pack(&[block.to_vec()], values.len(), 0));
            f.extend_from_slice(b"\n </AppendedData>\n</VTKFile>\n");
            f
        };
        let path = Path::new("corrupt.vti");
        let good = read(&file(&z), path, Arrays::All).unwrap();
        let Some(VoxelData::F32(v)) = &good.arrays[0].data else {
            panic!()
        };
        assert_eq!(v[23], 23.0);
        for k in 0..z.len() {
            let mut bad = z.clone();
            bad[k] ^= 0x55;
            let e = read(&file(&bad), path, Arrays::All).unwrap_err();
            assert_eq!(e.kind, crate::error::ErrorKind::Input);
            assert!(
                e.message.contains("corrupt.vti")
                    && e.message.contains("point array \"rho\": zlib block 0 "),
                "byte {k}: {}",
                e.message
            );
        }
    }
}
