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

use super::bytes::{cannot_read, FileBytes};
use super::sparse::{SparseBuilder, SparseVolume};
use super::{Geometry, Volume};
use crate::error::{Error, Result};
use glam::{DMat3, DVec3};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::RwLock;

pub mod check;
#[cfg(feature = "openvdb")]
mod child;
#[cfg(feature = "openvdb")]
mod native;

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

/// Where OpenVDB runs when a file is read (the validator, [`check::check`], always runs
/// first, in this process).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Reader {
    /// In this process: for the library (tests, benches) and, in the CLI, only with
    /// `VOLBATCH_VDB_IN_PROCESS=1` (files you trust).
    InProcess,
    /// In a child process running this executable (`volbatch __vdb-load`), whose answer
    /// comes back through a pipe and is checked; a crash of the child is an input error.
    Child(PathBuf),
}

/// The environment variable that makes the CLI read .vdb files in-process (`1`).
pub const IN_PROCESS_ENV: &str = "VOLBATCH_VDB_IN_PROCESS";

static READER: RwLock<Reader> = RwLock::new(Reader::InProcess);

/// Sets where OpenVDB runs for every later read in this process.
pub fn set_reader(reader: Reader) {
    *READER.write().unwrap_or_else(|e| e.into_inner()) = reader;
}

/// Where OpenVDB runs (see [`Reader`]).
pub fn reader() -> Reader {
    READER.read().unwrap_or_else(|e| e.into_inner()).clone()
}

/// The CLI's choice: a child process running this very executable (`/proc/self/exe`, so a
/// binary replaced on disk during a job is not mixed in), unless [`IN_PROCESS_ENV`] is `1`.
pub fn use_child_reader() {
    if std::env::var_os(IN_PROCESS_ENV).is_some_and(|v| v == "1") {
        set_reader(Reader::InProcess);
        return;
    }
    let exe = if Path::new("/proc/self/exe").exists() {
        PathBuf::from("/proc/self/exe")
    } else {
        std::env::current_exe().unwrap_or_else(|_| PathBuf::from("/proc/self/exe"))
    };
    set_reader(Reader::Child(exe));
}

/// Checks the file with [`check::check`] before anything else reads it; the error names the
/// file and the byte offset.
pub fn validate(path: &Path) -> Result<check::Facts> {
    if !path.is_file() {
        return Err(Error::input(path, "the volume file does not exist"));
    }
    let file = FileBytes::open(path).map_err(|e| Error::input(path, cannot_read(e)))?;
    check::check(&file).map_err(|e| Error::input(path, e))
}

/// Checks a file's bytes with [`check::check`] (the message is `byte N: what is wrong`).
pub fn check_layout(bytes: &[u8]) -> std::result::Result<check::Facts, String> {
    check::check(&bytes).map_err(|e| e.to_string())
}

/// Lists the grids of a file without reading voxels (after [`validate`]; OpenVDB reads the
/// metadata where [`reader`] says).
pub fn list_grids(path: &Path) -> Result<Vec<GridInfo>> {
    list_grids_with(path, &reader())
}

/// As [`list_grids`], with OpenVDB run where `reader` says.
pub fn list_grids_with(path: &Path, reader: &Reader) -> Result<Vec<GridInfo>> {
    #[cfg(feature = "openvdb")]
    {
        let facts = validate(path)?;
        match reader {
            Reader::InProcess => native::File::open(path)?.grids(path),
            Reader::Child(exe) => child::list(exe, path, &facts),
        }
    }
    #[cfg(not(feature = "openvdb"))]
    {
        let _ = reader;
        Err(Error::input(path, NO_FEATURE))
    }
}

/// `volbatch info file.vdb`.
pub fn describe(path: &Path) -> Result<String> {
    list_grids(path).map(|g| format_grids(path, &g))
}

/// Reads grid `requested` (see [`choose_grid`]) into a sparse volume (after [`validate`];
/// OpenVDB reads the voxels where [`reader`] says).
pub fn load(path: &Path, requested: Option<&str>) -> Result<VdbGrid> {
    load_with(path, requested, &reader())
}

/// As [`load`], with OpenVDB run where `reader` says.
pub fn load_with(path: &Path, requested: Option<&str>, reader: &Reader) -> Result<VdbGrid> {
    #[cfg(feature = "openvdb")]
    {
        let facts = validate(path)?;
        match reader {
            Reader::InProcess => {
                let mut grid = Assembler::new(path);
                native::read(path, requested, &mut grid)?;
                grid.finish()
            }
            Reader::Child(exe) => child::load(exe, path, requested, &facts),
        }
    }
    #[cfg(not(feature = "openvdb"))]
    {
        let _ = (requested, reader);
        Err(Error::input(path, NO_FEATURE))
    }
}

/// `volbatch __vdb-load`: the child's side of [`Reader::Child`]; validates the file again
/// (it may have changed since the parent did), reads it with OpenVDB in this process and
/// writes the answer (or the error) to stdout in the pipe format of `child.rs`.
pub fn serve_child(path: &Path, requested: Option<&str>, list: bool) -> Result<()> {
    #[cfg(feature = "openvdb")]
    {
        child::serve(path, requested, list)
    }
    #[cfg(not(feature = "openvdb"))]
    {
        let _ = (requested, list);
        Err(Error::input(path, NO_FEATURE))
    }
}

/// Receives a grid as OpenVDB gives it: first what it is, then its leaves and tiles.
#[cfg_attr(not(feature = "openvdb"), allow(dead_code))]
trait GridSink {
    /// `bounds`: inclusive index bounds of every leaf and tile (`None`: the grid is empty).
    fn begin(
        &mut self,
        info: &GridInfo,
        background: f32,
        bounds: Option<([i32; 3], [i32; 3])>,
        leaves: u64,
        tiles: u64,
    ) -> Result<()>;
    /// A leaf's origin and its 512 values, x fastest.
    fn leaf(&mut self, origin: [i32; 3], values: &[f32; 512]) -> Result<()>;
    /// A tile's inclusive bounds and value.
    fn tile(&mut self, min: [i32; 3], max: [i32; 3], value: f32) -> Result<()>;
}

/// Builds the [`VdbGrid`] from what a [`GridSink`] receives (pure Rust: the same for the
/// in-process and the child-process reads).
#[cfg_attr(not(feature = "openvdb"), allow(dead_code))]
struct Assembler<'a> {
    path: &'a Path,
    grid: Option<(GridInfo, f32, SparseBuilder)>,
}

#[cfg_attr(not(feature = "openvdb"), allow(dead_code))]
impl<'a> Assembler<'a> {
    fn new(path: &'a Path) -> Assembler<'a> {
        Assembler { path, grid: None }
    }

    fn builder(&mut self) -> Result<(&GridInfo, &mut SparseBuilder)> {
        match &mut self.grid {
            Some((info, _, b)) => Ok((info, b)),
            None => Err(Error::input(self.path, "a leaf came before the grid")),
        }
    }

    fn finish(self) -> Result<VdbGrid> {
        let Some((info, background, mut builder)) = self.grid else {
            return Err(Error::input(self.path, "no grid was read"));
        };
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
}

impl GridSink for Assembler<'_> {
    fn begin(
        &mut self,
        info: &GridInfo,
        background: f32,
        bounds: Option<([i32; 3], [i32; 3])>,
        _leaves: u64,
        _tiles: u64,
    ) -> Result<()> {
        let path = self.path;
        let Some(m) = info.index_to_world else {
            return Err(Error::input(path, format!("grid `{}` has a non-linear transform (e.g. a frustum); only affine transforms are supported", info.name)));
        };
        let Some((lo, hi)) = bounds else {
            return Err(Error::input(
                path,
                format!("grid `{}` is empty (no voxels and no tiles)", info.name),
            ));
        };
        if (0..3).any(|a| lo[a] > hi[a]) {
            return Err(Error::input(
                path,
                format!("grid `{}`: its bounds {lo:?}..{hi:?} are empty", info.name),
            ));
        }
        let lo64 = lo.map(i64::from);
        let dims: [usize; 3] = std::array::from_fn(|a| (hi[a] as i64 - lo[a] as i64 + 1) as usize);
        let geometry = geometry_of(&m, lo64, dims)
            .map_err(|e| Error::input(path, format!("grid `{}`: {e}", info.name)))?;
        let builder = SparseBuilder::new(geometry, lo64, background)
            .map_err(|e| Error::input(path, format!("grid `{}`: {e}", info.name)))?;
        self.grid = Some((info.clone(), background, builder));
        Ok(())
    }

    fn leaf(&mut self, origin: [i32; 3], values: &[f32; 512]) -> Result<()> {
        let path = self.path;
        let (info, b) = self.builder()?;
        let name = info.name.clone();
        b.add_leaf(origin.map(i64::from), values)
            .map_err(|e| Error::input(path, format!("grid `{name}`: {e}")))
    }

    fn tile(&mut self, min: [i32; 3], max: [i32; 3], value: f32) -> Result<()> {
        let path = self.path;
        let (info, b) = self.builder()?;
        let name = info.name.clone();
        b.add_tile(min.map(i64::from), max.map(i64::from), value)
            .map_err(|e| Error::input(path, format!("grid `{name}`: {e}")))
    }
}

/// As [`load`], as a dense f32 volume of the grid's box (for `convert` and sequences).
pub fn load_dense(path: &Path, requested: Option<&str>) -> Result<Volume> {
    let grid = load(path, requested)?;
    // The box of a sparse grid can be far larger than its voxels (two leaves far apart):
    // refuse a dense copy that cannot fit instead of aborting on the allocation.
    let dims = grid.volume.geometry.dims;
    let bytes = dims
        .iter()
        .try_fold(4u64, |acc, &d| acc.checked_mul(d as u64));
    let available = memory_available();
    let too_big = match (bytes, available) {
        (None, _) => true,
        (Some(n), Some(a)) => n > a,
        (Some(_), None) => false,
    };
    if too_big {
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        let need = bytes.map_or("more than 2^64 bytes".to_string(), |b| {
            format!("{b} bytes ({:.1} GiB)", gib(b))
        });
        let have = available.map_or(String::new(), |a| {
            format!(
                ", more than the {a} bytes ({:.1} GiB) this process can still allocate",
                gib(a)
            )
        });
        return Err(Error::input(
            path,
            format!(
                "grid `{}`: a dense copy of its {} x {} x {} voxel box needs {need}{have}; render the .vdb \
                 directly (a single `source` stays sparse) or crop the grid",
                grid.info.name, dims[0], dims[1], dims[2]
            ),
        ));
    }
    grid.volume.to_volume().map_err(|e| Error::input(path, e))
}

/// Bytes this process can still allocate: the smaller of the machine's available memory
/// (`MemAvailable` in /proc/meminfo) and what its address-space limit leaves (`Max address
/// space` in /proc/self/limits less `VmSize`); `None` when neither is known.
fn memory_available() -> Option<u64> {
    let field = |text: &str, key: &str| -> Option<u64> {
        let line = text.lines().find(|l| l.starts_with(key))?;
        line[key.len()..].split_whitespace().next()?.parse().ok()
    };
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    let free = meminfo
        .as_deref()
        .and_then(|t| field(t, "MemAvailable:"))
        .map(|kb| kb * 1024);
    let limits = std::fs::read_to_string("/proc/self/limits").ok();
    let status = std::fs::read_to_string("/proc/self/status").ok();
    let limit = limits
        .as_deref()
        .and_then(|t| field(t, "Max address space"));
    let used = status
        .as_deref()
        .and_then(|t| field(t, "VmSize:"))
        .map(|kb| kb * 1024)
        .unwrap_or(0);
    let room = limit.map(|l| l.saturating_sub(used));
    match (free, room) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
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

/// Whether `path` names an OpenVDB file (by extension).
pub fn is_vdb_path(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("vdb"))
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
