//! Reader for parallel XML ImageData (`.pvti`): the `.vti` pieces a simulation writes per
//! rank (or ParaView's parallel writer per process), read as one image on the `.pvti`'s
//! `WholeExtent`.
//!
//! The `.pvti` is a small XML file: the whole image's geometry, the arrays every piece holds
//! (`<PDataArray>`), and one `<Piece Extent=... Source=...>` per piece file, relative to the
//! `.pvti`'s folder. A piece's extent includes the ghost layers the file declares
//! (`GhostLevel`), so neighbouring pieces overlap; the values there are copies of the same
//! points (as VTK's writers produce them), and a later piece overwrites an earlier one. Every
//! point of the whole extent must come from some piece, or the file is refused with the
//! first point missing. The `vtkGhostType` arrays describe how the pieces overlap, not the
//! data: the assembled image has no ghosts, so they are left out.
//!
//! Each piece is read with the `.vti` reader (every encoding and compressor), only the
//! arrays asked for, one piece at a time; the whole image's arrays are checked against the
//! memory left before they are allocated. A piece must agree with the `.pvti` on its extent,
//! origin, spacing, direction and on the type and component count of each array read.

use super::xml::{extent, parse_tag, scalar_type, ImageAttrs, Tag};
use super::{decode_into, ArraySelect, Arrays, Assoc, Component, RawArray, RawImage};
use crate::volume::bytes::{cannot_read, Bytes};
use crate::volume::VoxelData;
use crate::{Error, Result};
use glam::{DMat3, DVec3};
use std::path::{Path, PathBuf};

/// The array VTK marks ghost points and cells with; not part of the assembled image.
const GHOST_ARRAY: &str = "vtkGhostType";

/// Largest `.pvti` accepted: the file lists pieces, about 60 bytes each.
const MAX_HEAD: u64 = 64 << 20;

/// How far into an XML file its `<VTKFile>` tag is looked for.
const SNIFF: usize = 4096;

/// Whether the XML file in `src` is a `.pvti` (`<VTKFile type="PImageData">`).
pub(crate) fn is_parallel(src: &dyn Bytes) -> std::io::Result<bool> {
    let n = src.size().min(SNIFF as u64) as usize;
    let mut head = vec![0u8; n];
    src.read_at(0, &mut head)?;
    let mut i = 0;
    while let Some(lt) = head[i..].iter().position(|&c| c == b'<') {
        let Some((tag, len)) = parse_tag(&head[i + lt..]) else {
            return Ok(false);
        };
        if let Some(tag) = tag {
            return Ok(tag.name == "VTKFile" && tag.get("type") == Some("PImageData"));
        }
        i += lt + len;
    }
    Ok(false)
}

/// One `<Piece>` of the `.pvti`.
struct Piece {
    extent: [i64; 6],
    source: PathBuf,
}

/// What the `.pvti` declares.
struct Parallel {
    version: String,
    ghost_level: i64,
    whole: [i64; 6],
    origin: DVec3,
    spacing: DVec3,
    direction: DMat3,
    active: Option<String>,
    arrays: Vec<RawArray>,
    pieces: Vec<Piece>,
}

fn parse(text: &[u8], path: &Path) -> Result<Parallel> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut p = Parallel {
        version: "?".to_string(),
        ghost_level: 0,
        whole: [0; 6],
        origin: DVec3::ZERO,
        spacing: DVec3::ONE,
        direction: DMat3::IDENTITY,
        active: None,
        arrays: Vec::new(),
        pieces: Vec::new(),
    };
    let mut seen_image = false;
    let mut closed = false;
    let mut section = None;
    let mut i = 0;
    while let Some(lt) = text[i..].iter().position(|&c| c == b'<') {
        let Some((tag, len)) = parse_tag(&text[i + lt..]) else {
            break;
        };
        i += lt + len;
        let Some(tag) = tag else { continue };
        if tag.closing {
            match tag.name {
                "PPointData" | "PCellData" => section = None,
                "PImageData" | "VTKFile" => closed = true,
                _ => {}
            }
            continue;
        }
        match tag.name {
            "VTKFile" => p.version = tag.get("version").unwrap_or("?").to_string(),
            "PImageData" => {
                seen_image = true;
                image_attrs(&tag, &mut p, path)?;
            }
            "PPointData" | "PCellData" => {
                let assoc = if tag.name == "PPointData" {
                    Assoc::Point
                } else {
                    Assoc::Cell
                };
                if assoc == Assoc::Point {
                    p.active = tag.get("Scalars").map(str::to_string);
                }
                section = (!tag.self_closing).then_some(assoc);
            }
            "PDataArray" => {
                let Some(assoc) = section else { continue };
                let name = tag.get("Name").unwrap_or("").to_string();
                if name == GHOST_ARRAY {
                    continue;
                }
                let components = match tag.get("NumberOfComponents") {
                    Some(v) => v.trim().parse().ok().filter(|&c: &usize| (1..=64).contains(&c)).ok_or_else(|| {
                        Error::input(path, format!("<PDataArray Name=\"{name}\"> has NumberOfComponents=\"{v}\"; expected 1 to 64"))
                    })?,
                    None => 1,
                };
                p.arrays.push(RawArray {
                    name,
                    assoc,
                    ty: scalar_type(tag.get("type").unwrap_or(""), path)?,
                    components,
                    data: None,
                    encoding: String::new(),
                    stored: None,
                });
            }
            "Piece" => {
                let e = tag.get("Extent").ok_or_else(|| {
                    Error::input(path, format!("<Piece> {} has no Extent", p.pieces.len()))
                })?;
                let source = tag.get("Source").filter(|s| !s.is_empty()).ok_or_else(|| {
                    Error::input(path, format!("<Piece> {} has no Source", p.pieces.len()))
                })?;
                p.pieces.push(Piece {
                    extent: extent(e, "Piece Extent", path)?,
                    source: dir.join(source),
                });
            }
            _ => {}
        }
    }
    if !seen_image {
        return Err(Error::input(path, "no <PImageData> element"));
    }
    if !closed {
        return Err(Error::input(
            path,
            "the XML is truncated: the closing </PImageData> or </VTKFile> tag is missing",
        ));
    }
    if p.pieces.is_empty() {
        return Err(Error::input(path, "the .pvti lists no <Piece>"));
    }
    let encoding = format!("in {} pieces", p.pieces.len());
    for a in &mut p.arrays {
        a.encoding.clone_from(&encoding);
    }
    Ok(p)
}

/// Takes the `<PImageData>` attributes (VTK's defaults for the ones not given).
fn image_attrs(tag: &Tag, p: &mut Parallel, path: &Path) -> Result<()> {
    let mut image = ImageAttrs::DEFAULT;
    image.read(tag, path)?;
    (p.origin, p.spacing, p.direction) = (image.origin, image.spacing, image.direction);
    p.whole = image.whole.unwrap_or_default();
    if let Some(v) = tag.get("GhostLevel") {
        p.ghost_level = v
            .trim()
            .parse()
            .ok()
            .filter(|&g: &i64| g >= 0)
            .ok_or_else(|| {
                Error::input(path, format!("GhostLevel=\"{v}\" must be an integer >= 0"))
            })?;
    }
    Ok(())
}

/// The `.pvti` in `src`, parsed, and the whole image it declares (its arrays listed, with
/// no values).
fn open(src: &dyn Bytes, path: &Path) -> Result<(Parallel, RawImage)> {
    if src.size() > MAX_HEAD {
        return Err(Error::input(
            path,
            format!(
                "a .pvti of {} bytes is not a list of pieces; the file is damaged",
                src.size()
            ),
        ));
    }
    let mut text = vec![0u8; src.size() as usize];
    src.read_at(0, &mut text)
        .map_err(|e| Error::input(path, cannot_read(e)))?;
    let p = parse(&text, path)?;
    let raw = RawImage {
        format: format!(
            "VTK XML PImageData {}, {} pieces, ghost level {}",
            p.version,
            p.pieces.len(),
            p.ghost_level
        ),
        extent: p.whole,
        origin: p.origin,
        spacing: p.spacing,
        direction: p.direction,
        arrays: p.arrays.clone(),
        active_scalars: p.active.clone(),
    };
    Ok((p, raw))
}

/// The selection for array `a` of a piece.
fn piece_select(a: &RawArray) -> ArraySelect {
    ArraySelect {
        array: Some(format!("{}:{}", a.assoc.name(), a.name)),
        component: Component::Index(0),
    }
}

/// The array of piece `k` (`got`, read from `piece.source`) that the `.pvti` declares as
/// `want`, checked against the declaration's type and components.
fn piece_array<'r>(
    k: usize,
    piece: &Piece,
    got: &'r RawImage,
    want: &RawArray,
    path: &Path,
) -> Result<&'r RawArray> {
    let found = got
        .arrays
        .iter()
        .find(|b| b.name == want.name && b.assoc == want.assoc)
        .ok_or_else(|| {
            Error::input(
                &piece.source,
                format!(
                    "piece {k} of {} has no {} array \"{}\"",
                    path.display(),
                    want.assoc.name(),
                    want.name
                ),
            )
        })?;
    if found.ty != want.ty || found.components != want.components {
        return Err(Error::input(
            &piece.source,
            format!(
                "{} array \"{}\" is {} with {} components here and {} with {} in {}",
                want.assoc.name(),
                want.name,
                found.ty.vtk_name(),
                found.components,
                want.ty.vtk_name(),
                want.components,
                path.display()
            ),
        ));
    }
    Ok(found)
}

/// Where the selected point array of the `.pvti` in `src` lies in its pieces' files, when
/// every piece stores it so that it can be read in place (`super::locate`), else why not.
/// Reads the pieces' heads only; checks them as [`read`] does, and that the pieces cover
/// the whole extent.
pub(crate) fn locate(
    src: &dyn Bytes,
    path: &Path,
    select: &ArraySelect,
    read_piece: impl Fn(&Path, Arrays) -> Result<RawImage>,
) -> Result<std::result::Result<super::Located, String>> {
    let (p, raw) = open(src, path)?;
    let want = &raw.arrays[raw.find(select, path)?];
    if want.components > 1 || select.component != Component::Index(0) {
        return Ok(Err(format!(
            "array \"{}\" has {} components, read into memory to pick one",
            want.name, want.components
        )));
    }
    if want.assoc == Assoc::Cell {
        return Ok(Err("a .pvti's cell arrays are read into memory".into()));
    }
    let one = piece_select(want);
    let mut pieces: Vec<super::Piece> = Vec::new();
    for (k, piece) in p.pieces.iter().enumerate() {
        if intersect(piece.extent, p.whole).is_none() {
            continue;
        }
        let got = read_piece(&piece.source, Arrays::Located(&one))?;
        check_piece(&p, k, piece, &got, path)?;
        let Some(stored) = piece_array(k, piece, &got, want, path)?.stored.clone() else {
            return Ok(Err(format!(
                "piece {k} ({}) stores its values {}",
                piece.source.display(),
                got.arrays
                    .iter()
                    .find(|b| b.name == want.name)
                    .map_or("", |b| &b.encoding)
            )));
        };
        if pieces
            .first()
            .is_some_and(|f| f.stored.big_endian != stored.big_endian)
        {
            return Ok(Err("its pieces differ in byte order".into()));
        }
        pieces.push(super::Piece {
            path: piece.source.clone(),
            stored,
            at: [0, 1, 2].map(|a| piece.extent[2 * a] - p.whole[2 * a]),
            dims: points(piece.extent),
        });
    }
    let dims = raw.point_dims();
    let boxes: Vec<_> = pieces.iter().map(|q| (q.at, q.dims)).collect();
    if let Some(m) = first_uncovered(&boxes, dims) {
        let e = raw.extent;
        return Err(Error::input(
            path,
            format!(
                "no piece holds the image's point at index ({}, {}, {}); a piece file is missing \
                 from the list or the extents leave a gap",
                e[0] + m[0] as i64,
                e[2] + m[1] as i64,
                e[4] + m[2] as i64
            ),
        ));
    }
    Ok(Ok(super::Located {
        geometry: raw.geometry(Assoc::Point, path)?,
        ty: want.ty,
        pieces,
    }))
}

/// The first point (in index order, z slowest) of a grid of `dims` points that none of the
/// boxes (first point, points per axis; the first may lie outside the grid) holds. The
/// boxes' faces cut each axis into runs over which being held does not change, so the
/// first point of each run is the one tried.
fn first_uncovered(boxes: &[([i64; 3], [usize; 3])], dims: [usize; 3]) -> Option<[usize; 3]> {
    let holds = |b: &([i64; 3], [usize; 3]), a: usize, v: usize| {
        let v = v as i64;
        b.0[a] <= v && v < b.0[a] + b.1[a] as i64
    };
    let cuts = |a: usize, within: &[&([i64; 3], [usize; 3])]| -> Vec<usize> {
        let mut c: Vec<usize> = within
            .iter()
            .flat_map(|b| [b.0[a], b.0[a] + b.1[a] as i64])
            .filter(|&v| v > 0 && v < dims[a] as i64)
            .map(|v| v as usize)
            .chain([0])
            .collect();
        c.sort_unstable();
        c.dedup();
        c
    };
    let all: Vec<_> = boxes.iter().collect();
    for z in cuts(2, &all) {
        let at_z: Vec<_> = all.iter().copied().filter(|b| holds(b, 2, z)).collect();
        for y in cuts(1, &at_z) {
            let at_y: Vec<_> = at_z.iter().copied().filter(|b| holds(b, 1, y)).collect();
            for x in cuts(0, &at_y) {
                if !at_y.iter().any(|b| holds(b, 0, x)) {
                    return Some([x, y, z]);
                }
            }
        }
    }
    None
}

/// Reads the `.pvti` in `src` and the `wanted` arrays of its pieces into one image.
/// `read_piece` reads one piece file (a `.vti`).
pub(crate) fn read(
    src: &dyn Bytes,
    path: &Path,
    wanted: Arrays,
    read_piece: impl Fn(&Path, Arrays) -> Result<RawImage>,
) -> Result<RawImage> {
    let (p, mut raw) = open(src, path)?;
    let indices = wanted.indices(&raw, path)?;
    for &i in &indices {
        let a = &raw.arrays[i];
        let n = raw.tuples(a.assoc) as u128 * a.components as u128;
        crate::memory::check(
            n * a.ty.size_bytes() as u128,
            &format!("array \"{}\" of the whole image", a.name),
        )
        .map_err(|e| Error::input(path, e))?;
        let n = n as usize;
        let zeroed: std::result::Result<_, ()> = decode_into(a.ty, n, false, |_| Ok(()));
        raw.arrays[i].data = zeroed.ok();
    }
    let mut covered = Coverage::new(&raw, &indices);
    for (k, piece) in p.pieces.iter().enumerate() {
        let inside = intersect(piece.extent, p.whole);
        if inside.is_none() || indices.is_empty() {
            continue;
        }
        let selects: Vec<ArraySelect> = indices
            .iter()
            .map(|&i| piece_select(&raw.arrays[i]))
            .collect();
        let piece_raw = match &selects[..] {
            [one] => read_piece(&piece.source, Arrays::Picked(one))?,
            _ => read_piece(&piece.source, Arrays::All)?,
        };
        check_piece(&p, k, piece, &piece_raw, path)?;
        for &i in &indices {
            // The declaration (its values are in `raw.arrays[i]`).
            let want = &p.arrays[i];
            let got = piece_array(k, piece, &piece_raw, want, path)?;
            let from = piece_raw.extent;
            let dims = |e: [i64; 6], assoc| match assoc {
                Assoc::Point => points(e),
                Assoc::Cell => cells(e),
            };
            let region = match want.assoc {
                Assoc::Point => inside,
                Assoc::Cell => cell_region(piece.extent, p.whole),
            };
            let Some(region) = region else { continue };
            let layout = BoxCopy {
                dst_dims: dims(p.whole, want.assoc),
                dst_start: [p.whole[0], p.whole[2], p.whole[4]],
                src_dims: dims(from, want.assoc),
                src_start: [from[0], from[2], from[4]],
                region,
                components: want.components,
            };
            let (Some(dst), Some(srcv)) = (raw.arrays[i].data.as_mut(), got.data.as_ref()) else {
                return Err(Error::input(&piece.source, "the reader skipped the array"));
            };
            if !copy_box(dst, srcv, &layout) {
                return Err(Error::input(
                    &piece.source,
                    "the array's type changed while it was read",
                ));
            }
            covered.mark(want.assoc, &layout);
        }
    }
    covered.check(&raw, path)?;
    Ok(raw)
}

/// Checks that a piece's file agrees with what the `.pvti` says of it.
fn check_piece(p: &Parallel, k: usize, piece: &Piece, got: &RawImage, path: &Path) -> Result<()> {
    let differs = |what: &str, here: String, there: String| {
        Err(Error::input(
            &piece.source,
            format!(
                "piece {k} has {what} {here} but {} declares {there}; the pieces do not belong together",
                path.display()
            ),
        ))
    };
    if got.extent != piece.extent {
        return differs(
            "the extent",
            format!("{:?}", got.extent),
            format!("{:?}", piece.extent),
        );
    }
    if got.origin != p.origin || got.spacing != p.spacing {
        return differs(
            "origin and spacing",
            format!("{} / {}", got.origin, got.spacing),
            format!("{} / {}", p.origin, p.spacing),
        );
    }
    if got.direction != p.direction {
        return differs(
            "the direction",
            format!("{}", got.direction),
            format!("{}", p.direction),
        );
    }
    Ok(())
}

fn points(e: [i64; 6]) -> [usize; 3] {
    [0, 1, 2].map(|a| (e[2 * a + 1] - e[2 * a] + 1) as usize)
}

/// Cells per axis of extent `e` (an axis with one point keeps one cell, as in
/// [`RawImage::cell_dims`]).
fn cells(e: [i64; 6]) -> [usize; 3] {
    points(e).map(|d| if d > 1 { d - 1 } else { d })
}

fn intersect(a: [i64; 6], b: [i64; 6]) -> Option<[i64; 6]> {
    let mut r = [0; 6];
    for ax in 0..3 {
        r[2 * ax] = a[2 * ax].max(b[2 * ax]);
        r[2 * ax + 1] = a[2 * ax + 1].min(b[2 * ax + 1]);
        if r[2 * ax + 1] < r[2 * ax] {
            return None;
        }
    }
    Some(r)
}

/// The cells of piece extent `piece` inside `whole`, as an inclusive range of cell indices
/// (cell `i` lies between points `i` and `i + 1`; an axis of one point has cell `e0`).
fn cell_region(piece: [i64; 6], whole: [i64; 6]) -> Option<[i64; 6]> {
    let mut r = [0; 6];
    for ax in 0..3 {
        let flat = whole[2 * ax] == whole[2 * ax + 1];
        let last = |e: [i64; 6]| {
            if flat {
                e[2 * ax + 1]
            } else {
                e[2 * ax + 1] - 1
            }
        };
        r[2 * ax] = piece[2 * ax].max(whole[2 * ax]);
        r[2 * ax + 1] = last(piece).min(last(whole));
        if r[2 * ax + 1] < r[2 * ax] {
            return None;
        }
    }
    Some(r)
}

/// Where a box of tuples goes: from a piece's array into the whole image's.
struct BoxCopy {
    dst_dims: [usize; 3],
    dst_start: [i64; 3],
    src_dims: [usize; 3],
    src_start: [i64; 3],
    /// Inclusive index range `[x0, x1, y0, y1, z0, z1]` in the image's index space.
    region: [i64; 6],
    components: usize,
}

impl BoxCopy {
    /// For each x row of the region: its first tuple in the destination and in the source.
    fn rows(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let r = self.region;
        let at = move |dims: [usize; 3], start: [i64; 3], y: i64, z: i64| {
            let (x, y, z) = (
                (r[0] - start[0]) as usize,
                (y - start[1]) as usize,
                (z - start[2]) as usize,
            );
            x + dims[0] * (y + dims[1] * z)
        };
        (r[4]..=r[5]).flat_map(move |z| {
            (r[2]..=r[3]).map(move |y| {
                (
                    at(self.dst_dims, self.dst_start, y, z),
                    at(self.src_dims, self.src_start, y, z),
                )
            })
        })
    }

    fn row_len(&self) -> usize {
        (self.region[1] - self.region[0] + 1) as usize
    }
}

/// Copies the region's tuples from `src` into `dst`; false when their types differ.
fn copy_box(dst: &mut VoxelData, src: &VoxelData, b: &BoxCopy) -> bool {
    fn typed<T: Copy>(dst: &mut [T], src: &[T], b: &BoxCopy) {
        let (n, c) = (b.row_len() * b.components, b.components);
        for (d, s) in b.rows() {
            dst[d * c..d * c + n].copy_from_slice(&src[s * c..s * c + n]);
        }
    }
    macro_rules! same_type {
        ($($v:ident),*) => {
            match (dst, src) {
                $((VoxelData::$v(d), VoxelData::$v(s)) => typed(d, s, b),)*
                _ => return false,
            }
        };
    }
    same_type!(U8, I8, U16, I16, U32, I32, U64, I64, F32, F64);
    true
}

/// Which points and which cells of the whole image some piece has given.
struct Coverage {
    point: Option<Vec<bool>>,
    cell: Option<Vec<bool>>,
}

impl Coverage {
    fn new(raw: &RawImage, indices: &[usize]) -> Coverage {
        let wants = |assoc| indices.iter().any(|&i| raw.arrays[i].assoc == assoc);
        Coverage {
            point: wants(Assoc::Point).then(|| vec![false; raw.tuples(Assoc::Point)]),
            cell: wants(Assoc::Cell).then(|| vec![false; raw.tuples(Assoc::Cell)]),
        }
    }

    fn mark(&mut self, assoc: Assoc, b: &BoxCopy) {
        let map = match assoc {
            Assoc::Point => &mut self.point,
            Assoc::Cell => &mut self.cell,
        };
        if let Some(map) = map {
            let n = b.row_len();
            for (d, _) in b.rows() {
                map[d..d + n].fill(true);
            }
        }
    }

    /// An error naming the first point or cell no piece gave, and how many there are.
    fn check(&self, raw: &RawImage, path: &Path) -> Result<()> {
        for (assoc, map, dims) in [
            (Assoc::Point, &self.point, raw.point_dims()),
            (Assoc::Cell, &self.cell, raw.cell_dims()),
        ] {
            let Some(map) = map else { continue };
            let missing = map.iter().filter(|&&c| !c).count();
            if let Some(first) = map.iter().position(|&c| !c) {
                let e = raw.extent;
                let (x, y, z) = (
                    first % dims[0],
                    first / dims[0] % dims[1],
                    first / (dims[0] * dims[1]),
                );
                return Err(Error::input(
                    path,
                    format!(
                        "no piece holds {missing} of the image's {}s, the first at index ({}, {}, {}); \
                         a piece file is missing from the list or the extents leave a gap",
                        assoc.name(),
                        e[0] + x as i64,
                        e[2] + y as i64,
                        e[4] + z as i64
                    ),
                ));
            }
        }
        Ok(())
    }
}
