//! VTK file interop: reads legacy `.vtk` STRUCTURED_POINTS, XML `.vti` ImageData and its
//! parallel `.pvti` form into a [`Volume`] without loss of type, geometry or precision,
//! describes a file for `volbatch info`, and writes `.vti` (binary appended, zlib) for
//! `volbatch convert`.
//!
//! The file format is recognised by content, not by extension. Both readers produce a
//! [`RawImage`] (all arrays, interleaved components, in their own scalar type); [`load`] then
//! picks one array and one component (or the magnitude) and builds the volume.
//!
//! Geometry: origin and spacing are kept as f64 as written in the file; the `Direction`
//! matrix (XML only) goes into [`Geometry::direction`]; an extent that does not start at 0
//! moves the origin to the world position of the first grid point,
//! `origin + direction * (spacing * extent_start)`. A negative spacing is turned into a
//! positive one with the direction column negated (the same world positions).
//!
//! Cell data: a cell array becomes a volume on the grid of cell centres: dims = cells per
//! axis (an axis with a single point keeps one cell), origin shifted by half a spacing along
//! every axis that has cells, same spacing, same type, no averaging. Nothing is lost, and
//! nearest interpolation renders piecewise-constant cells; trilinear interpolation blends
//! between cell centres (and is constant within half a cell of the border).
//!
//! NaN and Inf voxels are kept as they are; [`describe`] counts them.

mod legacy;
mod pvti;
mod write;
mod xml;

pub use write::{write_raw_vti_streamed, write_vti, write_vti_as, Compression};
pub(crate) use xml::MAX_COMPRESSION_RATIO;

use super::{Geometry, ScalarType, ValueStats, Volume, Voxel as _, VoxelData};
use crate::volume::bytes::{self, Bytes as _};
use crate::{Error, Result};
use glam::{DMat3, DVec3};
use std::fmt::Write as _;
use std::path::Path;

/// Which component of the chosen array becomes the volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Component {
    /// One component, counted from 0.
    Index(usize),
    /// The Euclidean length of the tuple (F64 for f64 input, F32 for everything else).
    Magnitude,
}

impl Default for Component {
    fn default() -> Self {
        Component::Index(0)
    }
}

/// Which array of a file to load.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct ArraySelect {
    /// The array's name; `None` picks the active point Scalars, else the first point array,
    /// else the first cell array. A name is looked up among the point arrays first, then the
    /// cell arrays; prefix it with `point:` or `cell:` to choose explicitly.
    pub array: Option<String>,
    pub component: Component,
}

/// Where an array's values live.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Assoc {
    Point,
    Cell,
}

impl Assoc {
    fn name(self) -> &'static str {
        match self {
            Assoc::Point => "point",
            Assoc::Cell => "cell",
        }
    }
}

/// One data array as read: `components` values per tuple, interleaved, in the file's type.
#[derive(Clone, Debug)]
pub(crate) struct RawArray {
    pub name: String,
    pub assoc: Assoc,
    pub ty: ScalarType,
    pub components: usize,
    /// None: not read (the caller wanted another array).
    pub data: Option<VoxelData>,
    /// How the values were stored, for `describe` (e.g. "appended raw, zlib").
    pub encoding: String,
    /// Where the values lie in the file (contiguous, as they are or in compressed blocks),
    /// when the reader located them ([`locate`]).
    pub stored: Option<Stored>,
}

/// Where an array's values lie in its file and their byte order: values that can be read in
/// place, any part of them at any time ([`crate::volume::paged`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Stored {
    /// The byte offset of the values (of the first compressed block when `blocks`).
    pub offset: u64,
    pub big_endian: bool,
    /// The values' compressed blocks (VTK's appended compressed data), each decoded on its
    /// own; None: the values lie uncompressed from `offset`.
    pub blocks: Option<std::sync::Arc<Blocks>>,
}

/// The compressed blocks of an array's values: block k holds the values' bytes from
/// `k * block` (the last one the rest), compressed into `starts[k]..starts[k + 1]` of the
/// file.
#[derive(Debug, PartialEq, Eq)]
pub struct Blocks {
    codec: xml::Compressor,
    /// Uncompressed bytes per block.
    pub block: u64,
    /// The file offset of each block's compressed bytes, and one past the last block's.
    pub starts: Vec<u64>,
    /// Uncompressed bytes of all blocks.
    pub total: u64,
}

impl Blocks {
    /// The uncompressed length of block `k`.
    pub fn len_of(&self, k: usize) -> usize {
        (self.total - k as u64 * self.block).min(self.block) as usize
    }

    /// Decodes block `k` of `file` into `dst` (its [`Blocks::len_of`] bytes), through
    /// `zlib` for zlib blocks; the error says which block is damaged.
    pub fn decode(
        &self,
        file: &std::fs::File,
        k: usize,
        zlib: &mut libdeflater::Decompressor,
        dst: &mut [u8],
    ) -> std::io::Result<()> {
        use std::os::unix::fs::FileExt;
        let (at, end) = (self.starts[k], self.starts[k + 1]);
        let mut input = vec![0; (end - at) as usize];
        file.read_exact_at(&mut input, at)?;
        xml::inflate(self.codec, zlib, k, &input, dst).map_err(std::io::Error::other)
    }
}

/// Everything a reader found in an image-data file.
#[derive(Clone, Debug)]
pub(crate) struct RawImage {
    /// Human-readable format, e.g. "legacy VTK 3.0 BINARY STRUCTURED_POINTS".
    pub format: String,
    /// Inclusive index extent `[x0, x1, y0, y1, z0, z1]` (legacy: `[0, nx-1, ...]`).
    pub extent: [i64; 6],
    /// World position of index (0, 0, 0) as written (not of the extent start).
    pub origin: DVec3,
    pub spacing: DVec3,
    /// Columns are the world directions of the i, j, k axes.
    pub direction: DMat3,
    pub arrays: Vec<RawArray>,
    /// Name of the active point Scalars, if the file marks one.
    pub active_scalars: Option<String>,
}

impl RawImage {
    pub(crate) fn point_dims(&self) -> [usize; 3] {
        let e = self.extent;
        [0, 1, 2].map(|a| (e[2 * a + 1] - e[2 * a] + 1).max(0) as usize)
    }

    pub(crate) fn cell_dims(&self) -> [usize; 3] {
        self.point_dims().map(|d| if d > 1 { d - 1 } else { d })
    }

    fn tuples(&self, assoc: Assoc) -> usize {
        let d = match assoc {
            Assoc::Point => self.point_dims(),
            Assoc::Cell => self.cell_dims(),
        };
        d[0] * d[1] * d[2]
    }

    /// Geometry of the point grid (or of the cell-centre grid for cell data).
    fn geometry(&self, assoc: Assoc, path: &Path) -> Result<Geometry> {
        let mut spacing = self.spacing;
        let mut direction = self.direction;
        for a in 0..3 {
            if spacing[a] < 0.0 {
                spacing[a] = -spacing[a];
                *direction.col_mut(a) = -direction.col(a);
            }
        }
        let pdims = self.point_dims();
        let start = DVec3::new(
            self.extent[0] as f64,
            self.extent[2] as f64,
            self.extent[4] as f64,
        );
        // Work in the file's signed spacing so the shift is exact.
        let mut first = start * self.spacing;
        let mut dims = pdims;
        if assoc == Assoc::Cell {
            dims = self.cell_dims();
            for a in 0..3 {
                if pdims[a] > 1 {
                    first[a] += 0.5 * self.spacing[a];
                }
            }
        }
        let origin = if first == DVec3::ZERO {
            self.origin
        } else {
            self.origin + self.direction * first
        };
        let g = Geometry {
            dims,
            origin,
            spacing,
            direction,
        };
        g.validate()
            .map_err(|e| Error::input(path, format!("unusable image geometry: {e}")))?;
        Ok(g)
    }

    /// The index in `arrays` of the array `select` picks.
    fn find(&self, select: &ArraySelect, path: &Path) -> Result<usize> {
        let by = |assoc: Option<Assoc>, name: &str| {
            self.arrays
                .iter()
                .position(|a| a.name == name && assoc.is_none_or(|s| s == a.assoc))
        };
        let found = match &select.array {
            None => self
                .active_scalars
                .as_deref()
                .and_then(|n| by(Some(Assoc::Point), n))
                .or_else(|| self.arrays.iter().position(|a| a.assoc == Assoc::Point))
                .or_else(|| (!self.arrays.is_empty()).then_some(0)),
            Some(name) => {
                if let Some(n) = name.strip_prefix("point:") {
                    by(Some(Assoc::Point), n)
                } else if let Some(n) = name.strip_prefix("cell:") {
                    by(Some(Assoc::Cell), n)
                } else {
                    by(Some(Assoc::Point), name).or_else(|| by(Some(Assoc::Cell), name))
                }
            }
        };
        found.ok_or_else(|| match &select.array {
            None => Error::input(
                path,
                format!("the file has no data arrays; {}", self.array_list()),
            ),
            // The scene's choice, not the data, is wrong (the planner points at the key).
            Some(n) => Error::usage(format!(
                "{}: no array named \"{n}\"; {}",
                path.display(),
                self.array_list()
            )),
        })
    }

    fn array_list(&self) -> String {
        if self.arrays.is_empty() {
            return "the file holds no point or cell arrays".to_string();
        }
        let names: Vec<String> = self
            .arrays
            .iter()
            .map(|a| {
                format!(
                    "\"{}\" ({} {}, {} component{})",
                    a.name,
                    a.assoc.name(),
                    a.ty.vtk_name(),
                    a.components,
                    if a.components == 1 { "" } else { "s" }
                )
            })
            .collect();
        format!(
            "the file has: {} (set `array` in [volume] to one of them)",
            names.join(", ")
        )
    }
}

/// Which arrays a reader decodes; it lists the others without their values.
#[derive(Clone, Copy)]
pub(crate) enum Arrays<'a> {
    All,
    /// The one [`RawImage::find`] picks (all of an ASCII legacy file: passing over its
    /// values means parsing them).
    Picked(&'a ArraySelect),
    /// None decoded; the one [`RawImage::find`] picks located ([`RawArray::stored`]) where
    /// its values are stored uncompressed in the file.
    Located(&'a ArraySelect),
}

impl Arrays<'_> {
    /// The indices in `raw.arrays` of the arrays to decode.
    fn indices(self, raw: &RawImage, path: &Path) -> Result<Vec<usize>> {
        match self {
            Arrays::All => Ok((0..raw.arrays.len()).collect()),
            Arrays::Picked(select) | Arrays::Located(select) => Ok(vec![raw.find(select, path)?]),
        }
    }
}

/// Reads the image data in `path` (legacy `.vtk` or XML `.vti`) and returns the selected
/// array and component as a volume, in the array's own scalar type. Only the file's text
/// and that array's bytes are read (all of an ASCII legacy file).
pub fn load(path: &Path, select: &ArraySelect) -> Result<Volume> {
    load_array(path, select).map(|(volume, _)| volume)
}

/// The array [`load`] reads: its name and its number of components.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ArrayInfo {
    pub name: String,
    pub components: usize,
}

/// As [`load`], also naming the array read and its components (for `volbatch convert`,
/// which refuses to drop components silently).
pub fn load_array(path: &Path, select: &ArraySelect) -> Result<(Volume, ArrayInfo)> {
    let mut raw = read(path, Arrays::Picked(select))?;
    let i = raw.find(select, path)?;
    let geometry = raw.geometry(raw.arrays[i].assoc, path)?;
    let array = raw.arrays.swap_remove(i);
    let info = ArrayInfo {
        name: array.name.clone(),
        components: array.components.max(1),
    };
    // A single component is the array's data itself: moved, not copied.
    let data = match (array.data, array.components.max(1), select.component) {
        (None, ..) => return Err(Error::input(path, "the reader skipped the chosen array")),
        (Some(values), 1, Component::Index(0)) => values,
        (Some(values), n, c) => pick_component(&array.name, n, &values, c, path)?,
    };
    let volume = Volume::new(geometry, data).map_err(|e| Error::input(path, e))?;
    Ok((volume, info))
}

/// The selected array of `path` where its values can be read in place ([`locate`]).
#[derive(Clone, Debug)]
pub struct Located {
    /// The grid of its points (or of its cells' centres).
    pub geometry: Geometry,
    pub ty: ScalarType,
    /// The files that hold its values: the file itself, or a `.pvti`'s pieces (a later
    /// piece's values win where pieces overlap, as [`load`] assembles them).
    pub pieces: Vec<Piece>,
}

/// One file's share of a located array: its values on the grid points `at .. at + dims`
/// (`at` may lie outside the grid for a piece that reaches past the whole extent).
#[derive(Clone, Debug)]
pub struct Piece {
    pub path: std::path::PathBuf,
    pub stored: Stored,
    pub at: [i64; 3],
    pub dims: [usize; 3],
}

/// Finds the array [`load`] would read, reading only the file's text and the compressed
/// blocks' sizes: its grid, type and where its values are, when they can be read in place
/// (one component that is the whole array, stored as binary: raw appended `.vti` data,
/// uncompressed or in compressed blocks, or a legacy BINARY `.vtk` array; a `.pvti`'s point
/// array when each piece stores it so); else why not.
pub fn locate(path: &Path, select: &ArraySelect) -> Result<std::result::Result<Located, String>> {
    let io = |e| Error::input(path, bytes::cannot_read(e));
    let file = bytes::FileBytes::open(path).map_err(io)?;
    if matches!(first_byte(&file).map_err(io)?, Some((b'<', _)))
        && pvti::is_parallel(&file).map_err(io)?
    {
        return pvti::locate(&file, path, select, |piece, w| read_file(piece, w, false));
    }
    drop(file);
    let raw = read(path, Arrays::Located(select))?;
    let i = raw.find(select, path)?;
    let a = &raw.arrays[i];
    Ok(
        match (a.components.max(1), select.component, a.stored.clone()) {
            (1, Component::Index(0), Some(stored)) => {
                let geometry = raw.geometry(a.assoc, path)?;
                Ok(Located {
                    pieces: vec![Piece {
                        path: path.to_owned(),
                        stored,
                        at: [0; 3],
                        dims: geometry.dims,
                    }],
                    geometry,
                    ty: a.ty,
                })
            }
            (1, Component::Index(0), None) => Err(format!(
                "its values are stored {}",
                if a.encoding.is_empty() {
                    "as ASCII text"
                } else {
                    &a.encoding
                }
            )),
            (n, ..) => Err(format!(
                "array \"{}\" has {n} components, read into memory to pick one",
                a.name
            )),
        },
    )
}

/// The text `volbatch info FILE` prints.
pub fn describe(path: &Path) -> Result<String> {
    let raw = read(path, Arrays::All)?;
    let mut s = String::new();
    let pd = raw.point_dims();
    let cd = raw.cell_dims();
    let e = raw.extent;
    let v3 = |v: DVec3| format!("{} {} {}", v.x, v.y, v.z);
    let _ = writeln!(s, "file:       {}", path.display());
    let _ = writeln!(s, "format:     {}", raw.format);
    let _ = writeln!(
        s,
        "dimensions: {} x {} x {} points ({}), {} x {} x {} cells ({})",
        pd[0],
        pd[1],
        pd[2],
        pd[0] * pd[1] * pd[2],
        cd[0],
        cd[1],
        cd[2],
        cd[0] * cd[1] * cd[2]
    );
    let _ = writeln!(
        s,
        "extent:     {} {} {} {} {} {}",
        e[0], e[1], e[2], e[3], e[4], e[5]
    );
    let _ = writeln!(s, "spacing:    {}", v3(raw.spacing));
    let _ = writeln!(s, "origin:     {}", v3(raw.origin));
    if let Ok(g) = raw.geometry(Assoc::Point, path) {
        if g.origin != raw.origin {
            let _ = writeln!(
                s,
                "first point: {} (extent does not start at 0)",
                v3(g.origin)
            );
        }
        let (lo, hi) = g.world_bounds();
        let _ = writeln!(s, "bounds:     {} .. {}", v3(lo), v3(hi));
    }
    let d = raw.direction;
    let _ = writeln!(
        s,
        "direction:  {} {} {} / {} {} {} / {} {} {} (rows; columns are the i, j, k axes)",
        d.x_axis.x,
        d.y_axis.x,
        d.z_axis.x,
        d.x_axis.y,
        d.y_axis.y,
        d.z_axis.y,
        d.x_axis.z,
        d.y_axis.z,
        d.z_axis.z
    );
    let _ = writeln!(s, "arrays:     {}", raw.arrays.len());
    let mut total = 0usize;
    for a in &raw.arrays {
        // All of them are read for this.
        let Some(values) = &a.data else { continue };
        total += values.size_bytes();
        let active = if a.assoc == Assoc::Point && raw.active_scalars.as_deref() == Some(&a.name) {
            " [active scalars]"
        } else {
            ""
        };
        let _ = writeln!(
            s,
            "  {} \"{}\": {} x {}, {} component{}, {}, {}{}",
            a.assoc.name(),
            a.name,
            a.ty.vtk_name(),
            values.len() / a.components.max(1),
            a.components,
            if a.components == 1 { "" } else { "s" },
            fmt_bytes(values.size_bytes()),
            a.encoding,
            active
        );
        if a.assoc == Assoc::Cell {
            if let Ok(g) = raw.geometry(Assoc::Cell, path) {
                let d = g.dims;
                let _ = writeln!(
                    s,
                    "      rendered on the cell-centre grid: {} x {} x {} points from origin {} \
                     (half a cell in from the first point)",
                    d[0],
                    d[1],
                    d[2],
                    v3(g.origin)
                );
            }
        }
        let mut comps: Vec<Component> = (0..a.components).map(Component::Index).collect();
        if a.components > 1 {
            comps.push(Component::Magnitude);
        }
        for c in comps {
            let Ok(v) = pick_component(&a.name, a.components.max(1), values, c, path) else {
                continue;
            };
            let st = ValueStats::of(&v);
            let label = match c {
                Component::Index(i) => format!("component {i}"),
                Component::Magnitude => "magnitude".to_string(),
            };
            let range = match st.range {
                Some((lo, hi)) => format!("[{lo}, {hi}]"),
                None => "no finite value".to_string(),
            };
            let _ = writeln!(
                s,
                "      {label}: range {range}, NaN {}, Inf {}",
                st.nan_count, st.inf_count
            );
            let integer = !matches!(v, VoxelData::F32(_) | VoxelData::F64(_));
            let summary = super::histogram::summarize(
                st.range,
                integer,
                |f| crate::with_voxels!(&v, values => values.iter().for_each(|x| f(x.to_f64()))),
            );
            s += &summary.to_text("        ");
        }
    }
    let _ = writeln!(
        s,
        "memory:     {} for all arrays as loaded",
        fmt_bytes(total)
    );
    Ok(s)
}

fn fmt_bytes(n: usize) -> String {
    let f = n as f64;
    if n < 1024 {
        format!("{n} B")
    } else if f < 1024.0 * 1024.0 {
        format!("{:.1} KiB", f / 1024.0)
    } else if f < 1024.0 * 1024.0 * 1024.0 {
        format!("{:.1} MiB", f / (1024.0 * 1024.0))
    } else {
        format!("{:.2} GiB", f / (1024.0 * 1024.0 * 1024.0))
    }
}

/// Reads any supported file into a [`RawImage`] with the `wanted` arrays' values, checking
/// that each fills its grid. The file is read where needed: its text, then the bytes of the
/// arrays wanted (of an ASCII legacy file, all of it).
pub(crate) fn read(path: &Path, wanted: Arrays) -> Result<RawImage> {
    read_file(path, wanted, true)
}

/// [`read`]; `parallel`: a `.pvti` is accepted (not for its pieces).
fn read_file(path: &Path, wanted: Arrays, parallel: bool) -> Result<RawImage> {
    let io = |e| Error::input(path, bytes::cannot_read(e));
    let file = bytes::FileBytes::open(path).map_err(io)?;
    let first = first_byte(&file).map_err(io)?;
    let raw = match first {
        None => {
            return Err(Error::input(
                path,
                "the file is empty; expected a VTK .vtk or .vti file",
            ))
        }
        Some((b'<', _)) if parallel && pvti::is_parallel(&file).map_err(io)? => {
            pvti::read(&file, path, wanted, |piece, w| read_file(piece, w, false))?
        }
        Some((b'<', _)) => xml::read(&file, path, wanted)?,
        Some((_, at)) => {
            let mut start = [0u8; 64];
            let n = (file.size() - at as u64).min(64) as usize;
            file.read_at(at as u64, &mut start[..n]).map_err(io)?;
            if !starts_with_ci(&start[..n], b"# vtk datafile") {
                return Err(Error::input(
                    path,
                    "not a VTK file: expected a legacy header (\"# vtk DataFile Version ...\") or an XML <VTKFile> \
                     (only image data, .vtk STRUCTURED_POINTS or .vti ImageData, is supported)",
                ));
            }
            legacy::read(&file, path, wanted)?
        }
    };
    for a in &raw.arrays {
        // Only arrays read: their size was checked against the file, so this fits.
        let Some(data) = &a.data else { continue };
        let want = raw.tuples(a.assoc) * a.components;
        if data.len() != want {
            return Err(Error::input(
                path,
                format!(
                    "{} array \"{}\" has {} values but the dimensions {:?} need {} ({} per tuple); the file is inconsistent",
                    a.assoc.name(),
                    a.name,
                    data.len(),
                    raw.point_dims(),
                    want,
                    a.components
                ),
            ));
        }
    }
    Ok(raw)
}

/// The file's first byte that is not ASCII white space, and where it is (None: there is
/// none).
fn first_byte(src: &dyn bytes::Bytes) -> std::io::Result<Option<(u8, usize)>> {
    let mut chunk = [0u8; 4096];
    let mut at = 0u64;
    while at < src.size() {
        let n = (src.size() - at).min(chunk.len() as u64) as usize;
        src.read_at(at, &mut chunk[..n])?;
        if let Some(i) = chunk[..n].iter().position(|b| !b.is_ascii_whitespace()) {
            return Ok(Some((chunk[i], at as usize + i)));
        }
        at += n as u64;
    }
    Ok(None)
}

fn starts_with_ci(s: &[u8], prefix: &[u8]) -> bool {
    // Compare ignoring case and runs of blanks ("#  vtk   DataFile").
    let norm = |b: &[u8]| -> Vec<u8> {
        let mut out = Vec::new();
        for &c in b.iter().take(64) {
            if c == b'\n' {
                break;
            }
            if c == b' ' || c == b'\t' {
                if out.last() != Some(&b' ') {
                    out.push(b' ');
                }
            } else {
                out.push(c.to_ascii_lowercase());
            }
        }
        out
    };
    let mut s = norm(s);
    if s.len() > 1 && s[1] != b' ' {
        s.insert(1, b' ');
    }
    s.starts_with(prefix)
}

/// Extracts one component (or the magnitude) of array `name`'s `values` (`n` components
/// interleaved), keeping the type.
fn pick_component(
    name: &str,
    n: usize,
    values: &VoxelData,
    c: Component,
    path: &Path,
) -> Result<VoxelData> {
    match c {
        Component::Index(i) if i >= n => Err(Error::usage(
            format!(
                "{}: {}",
                path.display(),
                format_args!(
                "component {i} is out of range: array \"{name}\" has {n} component{} (use component = 0{}{})",
                if n == 1 { "" } else { "s" },
                if n > 1 { format!("..{}", n - 1) } else { String::new() },
                if n > 1 { " or \"magnitude\"" } else { "" }
            ),
            ),
        )),
        Component::Index(i) => {
            fn strided<T: Copy>(v: &[T], n: usize, i: usize) -> Vec<T> {
                if n == 1 {
                    return v.to_vec();
                }
                v.iter().skip(i).step_by(n).copied().collect()
            }
            Ok(crate::map_voxels!(values, v => strided(v, n, i)))
        }
        Component::Magnitude => {
            if let VoxelData::F64(v) = values {
                return Ok(VoxelData::F64(
                    v.chunks_exact(n).map(|t| t.iter().map(|x| x * x).sum::<f64>().sqrt()).collect(),
                ));
            }
            fn mag<T: super::Voxel>(v: &[T], n: usize) -> Vec<f32> {
                v.chunks_exact(n)
                    .map(|t| t.iter().map(|x| x.to_f64() * x.to_f64()).sum::<f64>().sqrt() as f32)
                    .collect()
            }
            Ok(VoxelData::F32(crate::with_voxels!(values, v => mag(v, n))))
        }
    }
}

/// Like `with_voxels!`, but rebuilds a [`VoxelData`] of the same variant from `$body`.
#[macro_export]
#[doc(hidden)]
macro_rules! map_voxels {
    ($data:expr, $v:ident => $body:expr) => {
        match $data {
            $crate::volume::VoxelData::U8($v) => $crate::volume::VoxelData::U8($body),
            $crate::volume::VoxelData::I8($v) => $crate::volume::VoxelData::I8($body),
            $crate::volume::VoxelData::U16($v) => $crate::volume::VoxelData::U16($body),
            $crate::volume::VoxelData::I16($v) => $crate::volume::VoxelData::I16($body),
            $crate::volume::VoxelData::U32($v) => $crate::volume::VoxelData::U32($body),
            $crate::volume::VoxelData::I32($v) => $crate::volume::VoxelData::I32($body),
            $crate::volume::VoxelData::U64($v) => $crate::volume::VoxelData::U64($body),
            $crate::volume::VoxelData::I64($v) => $crate::volume::VoxelData::I64($body),
            $crate::volume::VoxelData::F32($v) => $crate::volume::VoxelData::F32($body),
            $crate::volume::VoxelData::F64($v) => $crate::volume::VoxelData::F64($body),
        }
    };
}

/// `n` values of type `ty` whose bytes `fill` writes (as stored: big- or little-endian),
/// written straight into the values' own memory (no separate byte buffer).
pub(crate) fn decode_into<E>(
    ty: ScalarType,
    n: usize,
    big_endian: bool,
    fill: impl FnOnce(&mut [u8]) -> std::result::Result<(), E>,
) -> std::result::Result<VoxelData, E> {
    macro_rules! dec {
        ($t:ty, $var:ident, $swap:expr) => {{
            let mut v: Vec<$t> = vec![0 as $t; n];
            // SAFETY: the bytes of n plain numbers, every bit pattern of which is a number.
            let bytes = unsafe {
                std::slice::from_raw_parts_mut(
                    v.as_mut_ptr().cast::<u8>(),
                    n * std::mem::size_of::<$t>(),
                )
            };
            fill(bytes)?;
            if big_endian != cfg!(target_endian = "big") {
                v.iter_mut().for_each($swap);
            }
            VoxelData::$var(v)
        }};
    }
    Ok(match ty {
        ScalarType::U8 => dec!(u8, U8, |_| ()),
        ScalarType::I8 => dec!(i8, I8, |_| ()),
        ScalarType::U16 => dec!(u16, U16, |x| *x = x.swap_bytes()),
        ScalarType::I16 => dec!(i16, I16, |x| *x = x.swap_bytes()),
        ScalarType::U32 => dec!(u32, U32, |x| *x = x.swap_bytes()),
        ScalarType::I32 => dec!(i32, I32, |x| *x = x.swap_bytes()),
        ScalarType::U64 => dec!(u64, U64, |x| *x = x.swap_bytes()),
        ScalarType::I64 => dec!(i64, I64, |x| *x = x.swap_bytes()),
        ScalarType::F32 => dec!(f32, F32, |x| *x = f32::from_bits(x.to_bits().swap_bytes())),
        ScalarType::F64 => dec!(f64, F64, |x| *x = f64::from_bits(x.to_bits().swap_bytes())),
    })
}

/// Parses `n` whitespace-separated numbers of type `ty` from `tokens`. Floats accept
/// `nan`, `inf`, `-inf` (any case) as VTK writes them. Returns how many were found on error.
pub(crate) fn parse_ascii<'a>(
    ty: ScalarType,
    tokens: &mut impl Iterator<Item = &'a [u8]>,
    n: usize,
) -> std::result::Result<VoxelData, String> {
    macro_rules! p {
        ($t:ty, $var:ident) => {{
            let mut v: Vec<$t> = Vec::with_capacity(n);
            for _ in 0..n {
                let Some(tok) = tokens.next() else {
                    return Err(format!("truncated: found {} of {} values", v.len(), n));
                };
                let s = std::str::from_utf8(tok).map_err(|_| "a value is not text".to_string())?;
                let x = parse_num::<$t>(s).ok_or_else(|| {
                    format!(
                        "value {} (\"{}\") is not a valid {}",
                        v.len(),
                        s.chars().take(40).collect::<String>(),
                        ty.vtk_name()
                    )
                })?;
                v.push(x);
            }
            VoxelData::$var(v)
        }};
    }
    Ok(match ty {
        ScalarType::U8 => p!(u8, U8),
        ScalarType::I8 => p!(i8, I8),
        ScalarType::U16 => p!(u16, U16),
        ScalarType::I16 => p!(i16, I16),
        ScalarType::U32 => p!(u32, U32),
        ScalarType::I32 => p!(i32, I32),
        ScalarType::U64 => p!(u64, U64),
        ScalarType::I64 => p!(i64, I64),
        ScalarType::F32 => p!(f32, F32),
        ScalarType::F64 => p!(f64, F64),
    })
}

trait ParseNum: Sized {
    fn parse_num(s: &str) -> Option<Self>;
}
macro_rules! parse_int {
    ($($t:ty),*) => {$(
        impl ParseNum for $t {
            fn parse_num(s: &str) -> Option<Self> {
                s.parse().ok().or_else(|| {
                    // Integers written as floats ("3.0", "1e2") by some tools.
                    let f: f64 = s.parse().ok()?;
                    (f.fract() == 0.0 && f >= <$t>::MIN as f64 && f <= <$t>::MAX as f64).then(|| f as $t)
                })
            }
        }
    )*};
}
parse_int!(u8, i8, u16, i16, u32, i32, u64, i64);
impl ParseNum for f32 {
    fn parse_num(s: &str) -> Option<Self> {
        s.parse()
            .ok()
            .or_else(|| parse_special(s).map(|f| f as f32))
    }
}
impl ParseNum for f64 {
    fn parse_num(s: &str) -> Option<Self> {
        s.parse().ok().or_else(|| parse_special(s))
    }
}
fn parse_special(s: &str) -> Option<f64> {
    let l = s.to_ascii_lowercase();
    let (neg, body) = match l.strip_prefix('-') {
        Some(b) => (true, b),
        None => (false, l.strip_prefix('+').unwrap_or(&l)),
    };
    let v = match body {
        "nan" | "nan(ind)" | "1.#qnan" | "1.#ind" => f64::NAN,
        "inf" | "infinity" | "1.#inf" => f64::INFINITY,
        _ => return None,
    };
    Some(if neg { -v } else { v })
}
fn parse_num<T: ParseNum>(s: &str) -> Option<T> {
    T::parse_num(s)
}

/// Whitespace-separated tokens of a byte slice.
pub(crate) fn tokens(b: &[u8]) -> impl Iterator<Item = &[u8]> {
    b.split(|c| c.is_ascii_whitespace())
        .filter(|t| !t.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw_with(arrays: Vec<RawArray>) -> RawImage {
        RawImage {
            format: "test".into(),
            extent: [0, 1, 0, 0, 0, 0],
            origin: DVec3::ZERO,
            spacing: DVec3::ONE,
            direction: DMat3::IDENTITY,
            arrays,
            active_scalars: None,
        }
    }

    #[test]
    fn components_and_magnitude_keep_types() {
        let a = VoxelData::I16(vec![3, 4, -6, 8]);
        let p = Path::new("x.vtk");
        assert_eq!(
            pick_component("v", 2, &a, Component::Index(1), p).unwrap(),
            VoxelData::I16(vec![4, 8])
        );
        assert_eq!(
            pick_component("v", 2, &a, Component::Magnitude, p).unwrap(),
            VoxelData::F32(vec![5.0, 10.0])
        );
        let e = pick_component("v", 2, &a, Component::Index(2), p).unwrap_err();
        assert!(
            e.message.contains("out of range") && e.message.contains("2 components"),
            "{}",
            e.message
        );
        let f = VoxelData::F64(vec![3.0, 4.0, 0.0, 0.5]);
        assert_eq!(
            pick_component("v", 2, &f, Component::Magnitude, p).unwrap(),
            VoxelData::F64(vec![5.0, 0.5])
        );
    }

    #[test]
    fn unknown_array_lists_the_arrays() {
        let raw = raw_with(vec![RawArray {
            name: "density".into(),
            assoc: Assoc::Point,
            ty: ScalarType::U8,
            components: 1,
            data: Some(VoxelData::U8(vec![1, 2])),
            encoding: String::new(),
            stored: None,
        }]);
        let sel = ArraySelect {
            array: Some("nope".into()),
            component: Component::Index(0),
        };
        let e = raw.find(&sel, Path::new("f.vti")).unwrap_err();
        assert!(
            e.message.contains("\"nope\"")
                && e.message.contains("\"density\" (point UInt8, 1 component)")
        );
    }

    #[test]
    fn extent_and_cells_move_the_origin() {
        let mut raw = raw_with(vec![]);
        raw.extent = [2, 5, 0, 0, -1, 1];
        raw.spacing = DVec3::new(0.5, 1.0, -2.0);
        let g = raw.geometry(Assoc::Point, Path::new("f")).unwrap();
        assert_eq!(g.dims, [4, 1, 3]);
        assert_eq!(g.origin, DVec3::new(1.0, 0.0, 2.0));
        assert_eq!(g.spacing, DVec3::new(0.5, 1.0, 2.0));
        assert_eq!(g.direction.z_axis, DVec3::new(0.0, 0.0, -1.0));
        let c = raw.geometry(Assoc::Cell, Path::new("f")).unwrap();
        assert_eq!(c.dims, [3, 1, 2]);
        assert_eq!(c.origin, DVec3::new(1.25, 0.0, 1.0));
    }

    #[test]
    fn ascii_numbers_with_nan_and_inf() {
        let mut t = tokens(b"1.5 nan -inf Infinity\n-NaN 3");
        let v = parse_ascii(ScalarType::F32, &mut t, 6).unwrap();
        let VoxelData::F32(v) = v else { panic!() };
        assert!(
            v[1].is_nan() && v[2] == f32::NEG_INFINITY && v[3] == f32::INFINITY && v[4].is_nan()
        );
        let mut t = tokens(b"1 2");
        assert!(parse_ascii(ScalarType::U8, &mut t, 3)
            .unwrap_err()
            .contains("truncated"));
        let mut t = tokens(b"300");
        assert!(parse_ascii(ScalarType::U8, &mut t, 1).is_err());
    }

    #[test]
    fn big_and_little_endian_bytes() {
        let decode = |ty, bytes: &[u8], big| {
            let n = bytes.len() / ScalarType::size_bytes(ty);
            decode_into(ty, n, big, |dst| {
                dst.copy_from_slice(bytes);
                Ok::<(), ()>(())
            })
            .unwrap()
        };
        assert_eq!(
            decode(ScalarType::U16, &[1, 2], true),
            VoxelData::U16(vec![0x0102])
        );
        assert_eq!(
            decode(ScalarType::U16, &[1, 2], false),
            VoxelData::U16(vec![0x0201])
        );
        assert_eq!(
            decode(ScalarType::I8, &[255], false),
            VoxelData::I8(vec![-1])
        );
        assert_eq!(
            decode(ScalarType::F32, &1.5f32.to_be_bytes(), true),
            VoxelData::F32(vec![1.5])
        );
    }
}
