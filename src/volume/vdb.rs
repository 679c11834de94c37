//! OpenVDB files (`.vdb`): list the grids, read a float or double grid into a
//! [`SparseVolume`], write a volume as a float grid. The C++ side is the shim in `src/ffi/`
//! (cargo feature `openvdb`); without the feature every file function returns an error that
//! names the feature, and the pure parts (grid choice, transform, level-set mapping) remain.
//!
//! In: a path and an optional grid name. Out: [`GridInfo`] listings and [`VdbGrid`] (the
//! sparse volume, with how its values were mapped). See docs/vdb.md for the keys, the
//! level-set mapping and what to do with files from untrusted sources.
//!
//! - Grid choice: the named grid; without a name `density`, else the first float/double grid.
//! - Fog volumes (and grids of unknown class) keep their values; level sets become a density
//!   `clamp(0.5 - phi / (2 w), 0, 1)` of the signed distance `phi`, where `w` is the
//!   narrow-band half-width in world units (the grid's background): 1 inside, 0 outside, 0.5
//!   on the zero isosurface, linear across the band.
//! - Transform: a linear (affine) map whose index axes are orthogonal becomes
//!   `world_from_index` exactly (rotation, per-axis voxel size, mirror, translation); a map
//!   with shear, or a non-linear (frustum) map, is an error: `Geometry.direction` is
//!   orthonormal, and silently dropping the shear would put the data in the wrong place.

use super::bytes::{cannot_read, Bytes, FileBytes};
#[cfg(feature = "openvdb")]
use super::sparse::SparseBuilder;
use super::sparse::SparseVolume;
use super::{Geometry, Volume};
use crate::error::{Error, Result};
use glam::{DMat3, DVec3};
use std::fmt::Write as _;
use std::path::Path;

/// The grid read when the scene names none (if present and scalar).
pub const DEFAULT_GRID: &str = "density";

/// What the error says when the binary was built without `--features openvdb`.
pub const NO_FEATURE: &str = "reading and writing .vdb files needs volbatch built with the `openvdb` cargo \
    feature: `cargo build --release --features openvdb` (after `apt-get install libopenvdb-dev libboost-dev libclang-dev`)";

/// OpenVDB's grid class.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridClass {
    FogVolume,
    LevelSet,
    Staggered,
    Unknown,
}

impl GridClass {
    pub fn name(self) -> &'static str {
        match self {
            GridClass::FogVolume => "fog volume",
            GridClass::LevelSet => "level set",
            GridClass::Staggered => "staggered",
            GridClass::Unknown => "unknown class",
        }
    }
}

/// One grid of a file, from its metadata (no voxels read).
#[derive(Clone, Debug, PartialEq)]
pub struct GridInfo {
    pub name: String,
    /// OpenVDB's value type name: `float`, `double`, `vec3s`, `int32`, `bool`, ...
    pub value_type: String,
    pub class: GridClass,
    pub voxel_size: [f64; 3],
    /// OpenVDB's row-vector matrix: world = [i j k 1] * m, so row r (r < 3) is the world
    /// vector of index axis r and row 3 the translation. `None` for a non-linear map.
    pub index_to_world: Option<[[f64; 4]; 4]>,
    /// Active voxels, from the file's statistics (`None` when the file has none).
    pub active_voxels: Option<u64>,
    /// Inclusive index bounds of the active voxels, from the file's statistics.
    pub bbox: Option<([i32; 3], [i32; 3])>,
    /// Bytes in memory when written, from the file's statistics.
    pub mem_bytes: Option<u64>,
}

impl GridInfo {
    /// Whether volbatch can render it (float or double values).
    pub fn is_scalar(&self) -> bool {
        matches!(self.value_type.as_str(), "float" | "double")
    }
}

/// How the file's values became the volume's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ValueMapping {
    /// Values as stored (fog volumes and grids of other classes).
    Identity,
    /// A level set's signed distance mapped to density (see the module docs).
    LevelSetDensity { half_width: f32 },
}

/// A grid read from a file.
#[derive(Clone, Debug)]
pub struct VdbGrid {
    pub info: GridInfo,
    pub volume: SparseVolume,
    pub mapping: ValueMapping,
}

/// Picks the grid to read: `requested`, or [`DEFAULT_GRID`], or the first scalar grid. The
/// errors list the file's grids.
pub fn choose_grid<'a>(
    grids: &'a [GridInfo],
    requested: Option<&str>,
) -> std::result::Result<&'a GridInfo, String> {
    let listing = || {
        grids
            .iter()
            .map(|g| format!("`{}` ({}, {})", g.name, g.value_type, g.class.name()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if grids.is_empty() {
        return Err("the file has no grids".into());
    }
    let scalar_names = || {
        let names: Vec<String> = grids
            .iter()
            .filter(|g| g.is_scalar())
            .map(|g| format!("`{}`", g.name))
            .collect();
        if names.is_empty() {
            "the file has no float or double grid".to_string()
        } else {
            format!("scalar grids: {}", names.join(", "))
        }
    };
    let chosen = match requested {
        Some(name) => grids
            .iter()
            .find(|g| g.name == name)
            .ok_or_else(|| format!("no grid named `{name}`; the file has {}", listing()))?,
        None => grids
            .iter()
            .find(|g| g.name == DEFAULT_GRID && g.is_scalar())
            .or_else(|| grids.iter().find(|g| g.is_scalar()))
            .ok_or_else(|| {
                format!(
                    "no float or double grid to render; the file has {}",
                    listing()
                )
            })?,
    };
    if !chosen.is_scalar() {
        return Err(format!(
            "grid `{}` holds {} values; volbatch renders scalar (float or double) grids ({})",
            chosen.name,
            chosen.value_type,
            scalar_names()
        ));
    }
    Ok(chosen)
}

/// `world_from_index` for the box of `dims` voxels starting at the file's index `lo`, from
/// OpenVDB's row-vector matrix. Errors on a projective row or non-orthogonal index axes.
pub fn geometry_of(
    m: &[[f64; 4]; 4],
    lo: [i64; 3],
    dims: [usize; 3],
) -> std::result::Result<Geometry, String> {
    if m.iter().flatten().any(|v| !v.is_finite()) {
        return Err("the grid's transform is not finite".into());
    }
    if m[0][3] != 0.0 || m[1][3] != 0.0 || m[2][3] != 0.0 || m[3][3] != 1.0 {
        return Err("the grid's transform is projective, not affine".into());
    }
    let axis = |r: usize| DVec3::new(m[r][0], m[r][1], m[r][2]);
    let axes = [axis(0), axis(1), axis(2)];
    let spacing = DVec3::new(axes[0].length(), axes[1].length(), axes[2].length());
    if !(spacing.min_element() > 0.0) {
        return Err("the grid's transform has a zero voxel size".into());
    }
    for (a, b) in [(0, 1), (0, 2), (1, 2)] {
        let cos = axes[a].dot(axes[b]) / (spacing[a] * spacing[b]);
        if cos.abs() > 1e-6 {
            return Err(format!(
                "the grid's transform has shear (index axes {a} and {b} at {:.4} degrees); volbatch needs \
                 orthogonal index axes: resample the grid (e.g. openvdb::tools::resampleToMatch) onto a \
                 rotated or axis-aligned transform",
                cos.clamp(-1.0, 1.0).acos().to_degrees()
            ));
        }
    }
    let direction = DMat3::from_cols(
        axes[0] / spacing.x,
        axes[1] / spacing.y,
        axes[2] / spacing.z,
    );
    let translation = DVec3::new(m[3][0], m[3][1], m[3][2]);
    let origin =
        translation + axes[0] * lo[0] as f64 + axes[1] * lo[1] as f64 + axes[2] * lo[2] as f64;
    let geometry = Geometry {
        dims,
        origin,
        spacing,
        direction,
    };
    geometry.validate().map_err(|e| e.message)?;
    Ok(geometry)
}

/// OpenVDB's row-vector matrix of a geometry (local index 0 = the file's index 0).
pub fn index_to_world_of(g: &Geometry) -> [[f64; 4]; 4] {
    let l = g.direction * DMat3::from_diagonal(g.spacing);
    let c = |r: usize| l.col(r);
    [
        [c(0).x, c(0).y, c(0).z, 0.0],
        [c(1).x, c(1).y, c(1).z, 0.0],
        [c(2).x, c(2).y, c(2).z, 0.0],
        [g.origin.x, g.origin.y, g.origin.z, 1.0],
    ]
}

/// The density of a level set's signed distance `phi` with narrow-band half-width `w`.
#[inline]
pub fn level_set_density(phi: f32, half_width: f32) -> f32 {
    (0.5 - phi / (2.0 * half_width)).clamp(0.0, 1.0)
}

/// A listing of the grids, as `volbatch info` prints it.
pub fn format_grids(path: &Path, grids: &[GridInfo]) -> String {
    let mut s = format!(
        "{}: OpenVDB file, {} grid{}\n",
        path.display(),
        grids.len(),
        if grids.len() == 1 { "" } else { "s" }
    );
    for g in grids {
        let _ = writeln!(s, "grid `{}`: {}, {}", g.name, g.value_type, g.class.name());
        let v = g.voxel_size;
        let _ = writeln!(s, "  voxel size: {} {} {}", v[0], v[1], v[2]);
        match &g.index_to_world {
            Some(m) => {
                let _ = writeln!(s, "  index to world (row vectors, OpenVDB):");
                for row in m {
                    let _ = writeln!(s, "    [{} {} {} {}]", row[0], row[1], row[2], row[3]);
                }
            }
            None => {
                let _ = writeln!(s, "  transform: not linear (not supported)");
            }
        }
        match g.active_voxels {
            Some(n) => {
                let _ = writeln!(s, "  active voxels: {n}");
            }
            None => {
                let _ = writeln!(s, "  active voxels: unknown (no statistics in the file)");
            }
        }
        if let Some((lo, hi)) = g.bbox {
            let _ = writeln!(
                s,
                "  index bbox: [{} {} {}] .. [{} {} {}]",
                lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
            );
        }
        if let Some(b) = g.mem_bytes {
            let _ = writeln!(s, "  memory when written: {b} bytes");
        }
        if !g.is_scalar() {
            let _ = writeln!(s, "  (not renderable: not a float or double grid)");
        }
    }
    s
}

/// Lists the grids of a file without reading voxels.
pub fn list_grids(path: &Path) -> Result<Vec<GridInfo>> {
    #[cfg(feature = "openvdb")]
    {
        native::File::open(path)?.grids(path)
    }
    #[cfg(not(feature = "openvdb"))]
    {
        Err(Error::input(path, NO_FEATURE))
    }
}

/// `volbatch info file.vdb`.
pub fn describe(path: &Path) -> Result<String> {
    list_grids(path).map(|g| format_grids(path, &g))
}

/// Reads grid `requested` (see [`choose_grid`]) into a sparse volume.
pub fn load(path: &Path, requested: Option<&str>) -> Result<VdbGrid> {
    #[cfg(feature = "openvdb")]
    {
        native::load(path, requested)
    }
    #[cfg(not(feature = "openvdb"))]
    {
        let _ = requested;
        Err(Error::input(path, NO_FEATURE))
    }
}

/// As [`load`], as a dense f32 volume of the grid's box (for `convert` and sequences).
pub fn load_dense(path: &Path, requested: Option<&str>) -> Result<Volume> {
    let grid = load(path, requested)?;
    grid.volume.to_volume().map_err(|e| Error::input(path, e))
}

/// Writes `volume` as one float grid named `name`: voxels within `tolerance` of 0 are left
/// inactive (the background, 0) and constant regions are pruned to tiles. A volume whose
/// values are all >= 0 is written as a fog volume, others with class unknown. Written to a
/// temporary name, then renamed.
pub fn write(path: &Path, volume: &Volume, name: &str, tolerance: f32) -> Result<()> {
    if !(tolerance >= 0.0 && tolerance.is_finite()) {
        return Err(Error::usage(format!(
            "tolerance {tolerance} must be finite and >= 0"
        )));
    }
    #[cfg(feature = "openvdb")]
    {
        native::write(path, volume, name, tolerance)
    }
    #[cfg(not(feature = "openvdb"))]
    {
        let _ = (volume, name);
        Err(Error::output(path, NO_FEATURE))
    }
}

/// Checks a file's framing before OpenVDB reads it: the header, the file metadata and every
/// grid's descriptor, and that each grid's data ends within the file. OpenVDB itself reads
/// a file that lacks its last bytes without an error (the values are garbage), and a
/// truncated header as a file of zero grids. Only files written with grid offsets (every
/// file written by `io::File`, format 222 and later) are checked; others pass.
pub fn check_layout(bytes: &[u8]) -> std::result::Result<(), String> {
    layout(&bytes)
}

/// [`check_layout`] of `src`, reading only the numbers it checks (the names, metadata and
/// grid data between them are passed over, not read).
fn layout(src: &dyn Bytes) -> std::result::Result<(), String> {
    struct R<'a> {
        src: &'a dyn Bytes,
        at: u64,
    }
    impl R<'_> {
        /// Moves past `n` bytes, which must be in the file; where they start.
        fn skip(&mut self, n: u64) -> std::result::Result<u64, String> {
            let (start, len) = (self.at, self.src.size());
            self.at = start.checked_add(n).filter(|&e| e <= len).ok_or_else(|| {
                format!("the file is truncated (it ends at byte {len} inside its header or a grid descriptor)")
            })?;
            Ok(start)
        }
        fn take<const N: usize>(&mut self) -> std::result::Result<[u8; N], String> {
            let start = self.skip(N as u64)?;
            let mut b = [0u8; N];
            self.src.read_at(start, &mut b).map_err(cannot_read)?;
            Ok(b)
        }
        fn u32(&mut self) -> std::result::Result<u32, String> {
            Ok(u32::from_le_bytes(self.take()?))
        }
        fn i64(&mut self) -> std::result::Result<i64, String> {
            Ok(i64::from_le_bytes(self.take()?))
        }
        fn string(&mut self) -> std::result::Result<(), String> {
            let n = self.u32()?;
            self.skip(n.into()).map(|_| ())
        }
    }
    let mut r = R { src, at: 0 };
    if r.i64()
        .map_err(|_| "the file is too short to be a VDB file".to_string())?
        != 0x5644_4220
    {
        return Err("not a VDB file (wrong magic number)".into());
    }
    let version = r.u32()?;
    if version < 222 {
        return Ok(());
    }
    r.skip(8)?; // library version
    let has_offsets = r.take::<1>()?[0] != 0;
    r.skip(36)?; // uuid
    if !has_offsets {
        return Ok(());
    }
    let meta = r.u32()?;
    for _ in 0..meta {
        r.string()?; // name
        r.string()?; // type
        let n = r.u32()?;
        r.skip(n.into())?;
    }
    let grids = r.u32()?;
    for g in 0..grids {
        r.string()?; // unique name
        r.string()?; // type
        r.string()?; // instance parent
        let (grid_pos, block_pos, end_pos) = (r.i64()?, r.i64()?, r.i64()?);
        let len = src.size() as i64;
        if !(grid_pos >= 0 && grid_pos <= block_pos && block_pos <= end_pos) {
            return Err(format!(
                "grid {g}'s descriptor is corrupt (offsets {grid_pos}, {block_pos}, {end_pos})"
            ));
        }
        if end_pos > len {
            return Err(format!("the file is truncated: grid {g}'s data ends at byte {end_pos} but the file has {len} bytes"));
        }
        r.at = end_pos as u64;
    }
    Ok(())
}

/// Runs [`check_layout`] on the file, reading only its framing.
#[cfg_attr(not(feature = "openvdb"), allow(dead_code))]
fn check_file(path: &Path) -> Result<()> {
    let file = FileBytes::open(path).map_err(|e| Error::input(path, e))?;
    layout(&file).map_err(|m| Error::input(path, m))
}

/// Whether `path` names an OpenVDB file (by extension).
pub fn is_vdb_path(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("vdb"))
}

#[cfg(feature = "openvdb")]
mod native {
    use super::*;
    use crate::ffi;
    use std::ffi::{CStr, CString};

    const ERR_LEN: usize = 1024;

    fn message(buf: &[u8]) -> String {
        let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
        // OpenVDB's messages can carry garbage from a corrupt file: keep them printable.
        let text: String = String::from_utf8_lossy(&buf[..end])
            .chars()
            .map(|c| if c.is_control() { ' ' } else { c })
            .collect();
        text.trim().to_string()
    }

    fn c_path(path: &Path) -> Result<CString> {
        use std::os::unix::ffi::OsStrExt;
        CString::new(path.as_os_str().as_bytes())
            .map_err(|_| Error::input(path, "the path contains a NUL byte"))
    }

    fn c_str(buf: &[std::os::raw::c_char]) -> String {
        // SAFETY: the shim NUL-terminates every fixed-size name it fills.
        unsafe { CStr::from_ptr(buf.as_ptr()) }
            .to_string_lossy()
            .into_owned()
    }

    /// An open file (owns the shim's handle).
    pub struct File(*mut ffi::vdb_file);

    impl Drop for File {
        fn drop(&mut self) {
            // SAFETY: the handle came from vdb_file_open and is freed once.
            unsafe { ffi::vdb_file_free(self.0) }
        }
    }

    /// A grid read into OpenVDB's memory (owns the shim's handle).
    struct Grid(*mut ffi::vdb_grid);

    impl Drop for Grid {
        fn drop(&mut self) {
            // SAFETY: the handle came from vdb_file_read_grid and is freed once.
            unsafe { ffi::vdb_grid_free(self.0) }
        }
    }

    impl File {
        pub fn open(path: &Path) -> Result<File> {
            if !path.is_file() {
                return Err(Error::input(path, "the volume file does not exist"));
            }
            check_file(path)?;
            let p = c_path(path)?;
            let mut handle = std::ptr::null_mut();
            let mut err = [0u8; ERR_LEN];
            // SAFETY: valid C string, out pointer and buffer of ERR_LEN bytes.
            let code = unsafe {
                ffi::vdb_file_open(p.as_ptr(), &mut handle, err.as_mut_ptr().cast(), ERR_LEN)
            };
            if code != ffi::VDB_OK as i32 || handle.is_null() {
                return Err(Error::input(
                    path,
                    format!("OpenVDB cannot read the file: {}", message(&err)),
                ));
            }
            Ok(File(handle))
        }

        pub fn grids(&self, path: &Path) -> Result<Vec<GridInfo>> {
            // SAFETY: a live handle.
            let n = unsafe { ffi::vdb_file_grid_count(self.0) };
            let mut out = Vec::with_capacity(n);
            for i in 0..n {
                // SAFETY: vdb_grid_info is plain data; all-zero is a valid value.
                let mut info: ffi::vdb_grid_info = unsafe { std::mem::zeroed() };
                let mut err = [0u8; ERR_LEN];
                // SAFETY: live handle, index < count, valid out pointers.
                let code = unsafe {
                    ffi::vdb_file_grid_info(self.0, i, &mut info, err.as_mut_ptr().cast(), ERR_LEN)
                };
                if code != ffi::VDB_OK as i32 {
                    return Err(Error::input(
                        path,
                        format!("OpenVDB cannot read grid {i}'s metadata: {}", message(&err)),
                    ));
                }
                let m = info.index_to_world;
                out.push(GridInfo {
                    name: c_str(&info.name),
                    value_type: c_str(&info.value_type),
                    class: match info.grid_class as u32 {
                        ffi::VDB_CLASS_FOG_VOLUME => GridClass::FogVolume,
                        ffi::VDB_CLASS_LEVEL_SET => GridClass::LevelSet,
                        ffi::VDB_CLASS_STAGGERED => GridClass::Staggered,
                        _ => GridClass::Unknown,
                    },
                    voxel_size: info.voxel_size,
                    index_to_world: (info.linear != 0)
                        .then(|| std::array::from_fn(|r| std::array::from_fn(|c| m[r * 4 + c]))),
                    active_voxels: u64::try_from(info.active_voxels).ok(),
                    bbox: (info.has_bbox != 0).then_some((info.bbox_min, info.bbox_max)),
                    mem_bytes: u64::try_from(info.mem_bytes).ok(),
                });
            }
            Ok(out)
        }

        fn read_grid(&self, path: &Path, name: &str) -> Result<Grid> {
            let n = CString::new(name)
                .map_err(|_| Error::input(path, "a grid name contains a NUL byte"))?;
            let mut handle = std::ptr::null_mut();
            let mut err = [0u8; ERR_LEN];
            // SAFETY: live handle, valid C string, out pointer and buffer.
            let code = unsafe {
                ffi::vdb_file_read_grid(
                    self.0,
                    n.as_ptr(),
                    &mut handle,
                    err.as_mut_ptr().cast(),
                    ERR_LEN,
                )
            };
            if code != ffi::VDB_OK as i32 || handle.is_null() {
                return Err(Error::input(
                    path,
                    format!("OpenVDB cannot read grid `{name}`: {}", message(&err)),
                ));
            }
            Ok(Grid(handle))
        }
    }

    pub fn load(path: &Path, requested: Option<&str>) -> Result<VdbGrid> {
        let file = File::open(path)?;
        let grids = file.grids(path)?;
        let info = choose_grid(&grids, requested)
            .map_err(|m| Error::input(path, m))?
            .clone();
        let Some(m) = info.index_to_world else {
            return Err(Error::input(path, format!("grid `{}` has a non-linear transform (e.g. a frustum); only affine transforms are supported", info.name)));
        };
        let grid = file.read_grid(path, &info.name)?;
        let g = grid.0;
        let (mut lo, mut hi) = ([0i32; 3], [0i32; 3]);
        // SAFETY: live grid handle, 3-element out arrays.
        if unsafe { ffi::vdb_grid_bounds(g, lo.as_mut_ptr(), hi.as_mut_ptr()) }
            != ffi::VDB_OK as i32
        {
            return Err(Error::input(
                path,
                format!("grid `{}` is empty (no voxels and no tiles)", info.name),
            ));
        }
        let lo64 = lo.map(i64::from);
        let dims: [usize; 3] = std::array::from_fn(|a| (hi[a] as i64 - lo[a] as i64 + 1) as usize);
        let geometry = geometry_of(&m, lo64, dims)
            .map_err(|e| Error::input(path, format!("grid `{}`: {e}", info.name)))?;
        // SAFETY: live grid handle.
        let background = unsafe { ffi::vdb_grid_background(g) };
        let mut builder = SparseBuilder::new(geometry, lo64, background)
            .map_err(|e| Error::input(path, format!("grid `{}`: {e}", info.name)))?;
        let bad = |e: crate::volume::VolumeError| {
            Error::input(path, format!("grid `{}`: {e}", info.name))
        };
        // SAFETY: live grid handle.
        let (leaves, tiles) = unsafe { (ffi::vdb_grid_leaf_count(g), ffi::vdb_grid_tile_count(g)) };
        let mut values = vec![0f32; 512];
        for i in 0..leaves {
            let mut origin = [0i32; 3];
            // SAFETY: index < count, 3- and 512-element buffers.
            if unsafe { ffi::vdb_grid_leaf(g, i, origin.as_mut_ptr(), values.as_mut_ptr()) }
                != ffi::VDB_OK as i32
            {
                return Err(Error::input(
                    path,
                    format!("grid `{}`: cannot copy leaf {i}", info.name),
                ));
            }
            builder
                .add_leaf(origin.map(i64::from), &values)
                .map_err(bad)?;
        }
        for i in 0..tiles {
            let (mut a, mut b, mut v) = ([0i32; 3], [0i32; 3], 0f32);
            // SAFETY: index < count, valid out pointers.
            if unsafe { ffi::vdb_grid_tile(g, i, a.as_mut_ptr(), b.as_mut_ptr(), &mut v) }
                != ffi::VDB_OK as i32
            {
                return Err(Error::input(
                    path,
                    format!("grid `{}`: cannot copy tile {i}", info.name),
                ));
            }
            builder
                .add_tile(a.map(i64::from), b.map(i64::from), v)
                .map_err(bad)?;
        }
        drop(grid);
        let mapping = if info.class == GridClass::LevelSet {
            // The background of a level set is its narrow-band half-width (world units).
            let half_width = if background > 0.0 && background.is_finite() {
                background
            } else {
                3.0 * info.voxel_size[0] as f32
            };
            builder.map_values(|phi| level_set_density(phi, half_width));
            ValueMapping::LevelSetDensity { half_width }
        } else {
            ValueMapping::Identity
        };
        Ok(VdbGrid {
            info,
            volume: builder.build(),
            mapping,
        })
    }

    pub fn write(path: &Path, volume: &Volume, name: &str, tolerance: f32) -> Result<()> {
        let g = &volume.geometry;
        let values: Vec<f32> = (0..volume.data.len())
            .map(|i| volume.data.get_f64(i) as f32)
            .collect();
        let m = index_to_world_of(g);
        let flat: Vec<f64> = m.iter().flatten().copied().collect();
        let class = match volume.stats.range {
            Some((lo, _)) if lo >= 0.0 => ffi::VDB_CLASS_FOG_VOLUME,
            _ => ffi::VDB_CLASS_UNKNOWN,
        };
        let file_name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = path.with_file_name(format!(".{file_name}.tmp-{}", std::process::id()));
        let c_tmp = c_path(&tmp)?;
        let c_name =
            CString::new(name).map_err(|_| Error::usage("the grid name contains a NUL byte"))?;
        let mut err = [0u8; ERR_LEN];
        let offset = [0i32; 3];
        // SAFETY: valid C strings; dims (3), offset (3), values (dims product) and matrix (16)
        // buffers live for the call; error buffer of ERR_LEN bytes.
        let code = unsafe {
            ffi::vdb_write_float_grid(
                c_tmp.as_ptr(),
                c_name.as_ptr(),
                g.dims.as_ptr(),
                offset.as_ptr(),
                values.as_ptr(),
                0.0,
                tolerance,
                flat.as_ptr(),
                class as i32,
                err.as_mut_ptr().cast(),
                ERR_LEN,
            )
        };
        if code != ffi::VDB_OK as i32 {
            let _ = std::fs::remove_file(&tmp);
            return Err(Error::output(
                path,
                format!("OpenVDB cannot write the file: {}", message(&err)),
            ));
        }
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            Error::output(path, e)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(name: &str, value_type: &str) -> GridInfo {
        GridInfo {
            name: name.into(),
            value_type: value_type.into(),
            class: GridClass::FogVolume,
            voxel_size: [1.0; 3],
            index_to_world: None,
            active_voxels: None,
            bbox: None,
            mem_bytes: None,
        }
    }

    #[test]
    fn grid_choice() {
        let grids = [
            info("temperature", "float"),
            info("vel", "vec3s"),
            info("density", "double"),
        ];
        assert_eq!(choose_grid(&grids, None).unwrap().name, "density");
        assert_eq!(choose_grid(&grids[..2], None).unwrap().name, "temperature");
        assert_eq!(
            choose_grid(&grids, Some("temperature")).unwrap().name,
            "temperature"
        );
        let e = choose_grid(&grids, Some("smoke")).unwrap_err();
        assert!(
            e.contains("no grid named `smoke`") && e.contains("`vel` (vec3s, fog volume)"),
            "{e}"
        );
        let e = choose_grid(&grids, Some("vel")).unwrap_err();
        assert!(
            e.contains("vec3s") && e.contains("`temperature`, `density`"),
            "{e}"
        );
        assert!(choose_grid(&grids[1..2], None)
            .unwrap_err()
            .contains("no float or double grid"));
    }

    #[test]
    fn transforms_round_trip_and_shear_is_refused() {
        let (c, s) = (0.6f64, 0.8f64);
        let m = [
            [c * 0.5, s * 0.5, 0.0, 0.0],
            [-s * 2.0, c * 2.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 0.0],
            [1.0, 2.0, 3.0, 1.0],
        ];
        let g = geometry_of(&m, [-4, 8, 2], [10, 10, 10]).unwrap();
        assert!((g.spacing - DVec3::new(0.5, 2.0, 1.0)).length() < 1e-12);
        // Local index 0 is file index (-4, 8, 2): world = [-4 8 2 1] * m.
        let w = g.world_from_index().transform_point3(DVec3::ZERO);
        let want = DVec3::new(
            1.0 - 4.0 * c * 0.5 - 8.0 * s * 2.0,
            2.0 - 4.0 * s * 0.5 + 8.0 * c * 2.0,
            3.0 - 2.0,
        );
        assert!((w - want).length() < 1e-12, "{w} vs {want}");
        let back = geometry_of(&index_to_world_of(&g), [0; 3], g.dims).unwrap();
        assert!(
            (back.origin - g.origin).length() < 1e-12
                && (back.direction - g.direction)
                    .to_cols_array()
                    .iter()
                    .all(|e| e.abs() < 1e-12)
        );
        let mut sheared = m;
        sheared[1][0] += 0.3;
        assert!(geometry_of(&sheared, [0; 3], [2, 2, 2])
            .unwrap_err()
            .contains("shear"));
    }

    #[cfg(not(feature = "openvdb"))]
    #[test]
    fn without_the_feature_files_are_an_error_naming_it() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/vdb/fog_sphere.vdb");
        let e = load(&p, None).unwrap_err();
        assert!(
            e.message.contains("`openvdb` cargo feature") && e.message.contains("libopenvdb-dev"),
            "{}",
            e.message
        );
        assert!(list_grids(&p).is_err());
    }

    #[test]
    fn layout_check_catches_truncation() {
        assert!(check_layout(b"").unwrap_err().contains("too short"));
        assert!(check_layout(&[0u8; 16])
            .unwrap_err()
            .contains("not a VDB file"));
        let mut header = 0x5644_4220i64.to_le_bytes().to_vec();
        header.extend(224u32.to_le_bytes());
        assert!(check_layout(&header).unwrap_err().contains("truncated"));
    }

    #[test]
    fn level_set_mapping() {
        assert_eq!(level_set_density(-0.3, 0.3), 1.0);
        assert_eq!(level_set_density(0.0, 0.3), 0.5);
        assert_eq!(level_set_density(0.3, 0.3), 0.0);
        assert_eq!(level_set_density(5.0, 0.3), 0.0);
        assert!((level_set_density(0.15, 0.3) - 0.25).abs() < 1e-7);
    }
}
