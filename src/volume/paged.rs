//! Volumes read lazily by bricks: a grid whose values lie in its file as they are (raw
//! appended `.vti` data, a legacy BINARY `.vtk` array) or in compressed blocks (appended
//! zlib, lz4 or lzma `.vti` data) is rendered without a copy of it in memory, through a
//! bounded cache of bricks read on demand, so a volume larger than the memory limit
//! renders within it.
//!
//! In: the file's [`Stored`] values (`volume::vtk::locate`) and a byte budget. Out:
//! [`PagedVolume`], whose samplers give exactly the samples of the in-memory grid's (the same
//! arithmetic on the same values: a brick holds the points of [`BRICK`]^3 cells, the
//! shared faces repeated, so a cell's eight corners are always in one brick), and whose
//! statistics and macrocells are those of the in-memory grid, built in one pass over the
//! file's z slabs.
//!
//! The cache: a least-recently-used map of bricks shared by the threads, and per thread the
//! few bricks it used last (a sample finds its brick there without a lock). A brick is read
//! row by row with positioned reads (`pread`), not memory mapped: mapped file pages count in
//! the process's resident memory, read ones only in the kernel's page cache. A compressed
//! file's values are decoded once, by the statistics pass, into a scratch file that the
//! bricks are read from in place; where it cannot be written, its blocks are decoded as
//! bricks need them: a block wholly inside a read straight into it, the others through a
//! second cache of decoded blocks (a quarter of the budget). A failed read
//! (a file changed or damaged after it was opened) leaves zeros and is kept:
//! [`PagedVolume::failure`] tells the job, which then writes no frame.

use super::grid::{cell_at, nearest_point, scoped_for_each_on, tricubic_at, Field, Lerp};
use super::macrocells::{column_ranges, slab_ranges, spans, Macrocells, SIZE};
use super::vtk::{decode_into, Piece, Stored};
use super::{Geometry, ScalarType, ValueStats, Voxel as _, VoxelData};
use crate::with_voxels;
use glam::{UVec3, Vec3, Vec4};
use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// Brick edge in cells (a brick holds BRICK + 1 points per axis: 19 KiB of f32, 96 KiB with
/// gradients).
pub const BRICK: usize = 16;
/// The compressed blocks' size a thread's decoding is counted at (VTK's default block, and
/// `vtk::write_vti`'s).
const BLOCK_BYTES: u64 = 32 << 10;
/// Bricks each thread keeps beside the shared cache (direct-mapped by brick number).
const RECENT: usize = 8;

/// The next [`PagedVolume`]'s identity, for the threads' recent bricks.
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// The points of one brick, x fastest, as f32 (the value every sampler reads), as f64 for
/// the types f32 does not hold exactly (the isosurfaces' cells read those), and with their
/// gradients when a frame shades with stored gradients.
struct Brick {
    dims: [usize; 3],
    values: Box<[f32]>,
    wide: Option<Box<[f64]>>,
    /// Per point the gradient and the value, as `grid::TrilinearWithGradients` reads them.
    points: Option<Box<[Vec4]>>,
}

impl Brick {
    #[inline(always)]
    fn at(&self, l: [usize; 3]) -> f32 {
        self.values[l[0] + self.dims[0] * (l[1] + self.dims[1] * l[2])]
    }

    /// The bytes it holds.
    fn bytes(&self) -> usize {
        let n = self.values.len();
        n * 4 + self.wide.as_ref().map_or(0, |_| n * 8) + self.points.as_ref().map_or(0, |_| n * 16)
    }
}

/// One file's share of the grid ([`Piece`]), open.
struct Part {
    path: PathBuf,
    file: std::fs::File,
    stored: Stored,
    at: [i64; 3],
    dims: [usize; 3],
}

/// A grid read by bricks from its file; see the module docs.
pub struct PagedVolume {
    pub geometry: Geometry,
    pub stats: ValueStats,
    path: PathBuf,
    /// The files that hold the values, in the order their values win.
    parts: Vec<Part>,
    ty: ScalarType,
    macrocells: Macrocells,
    /// Bricks per axis.
    bricks: [usize; 3],
    max: Vec3,
    last_cell: UVec3,
    /// 1 along an axis of more than one point, else 0 (the +1 neighbour's local offset).
    step: [usize; 3],
    cache: Cache,
    /// Decoded blocks of a compressed file that bricks read part of.
    blocks: Cache<Box<[u8]>>,
    id: u64,
    failure: OnceLock<String>,
    /// Why a compressed file's blocks are decoded on demand: its scratch file could not be
    /// written.
    scratch_note: Option<String>,
}

/// The directory of the scratch files compressed volumes are decoded into (default: the
/// system's temporary directory, `TMPDIR`).
pub const SCRATCH_ENV: &str = "VOLBATCH_SCRATCH";

/// An unnamed file in [`SCRATCH_ENV`]'s directory (gone when the process ends, however it
/// ends) that the statistics pass fills with the grid's values, decoded, in the machine's
/// byte order.
struct Scratch {
    file: std::fs::File,
    plane_bytes: u64,
    dir: PathBuf,
    failure: Mutex<Option<String>>,
}

impl Scratch {
    fn new(geometry: &Geometry, ty: ScalarType) -> Result<Scratch, String> {
        let [nx, ny, nz] = geometry.dims;
        let plane_bytes = (nx * ny * ty.size_bytes()) as u64;
        let dir = std::env::var_os(SCRATCH_ENV).map_or_else(std::env::temp_dir, PathBuf::from);
        let no = |e: std::io::Error| {
            let bytes = crate::memory::human((plane_bytes * nz as u64) as u128);
            format!("no scratch file of {bytes} in {}: {e}", dir.display())
        };
        let file = tempfile::tempfile_in(&dir).map_err(no)?;
        file.set_len(plane_bytes * nz as u64).map_err(no)?;
        Ok(Scratch {
            file,
            plane_bytes,
            dir,
            failure: Mutex::new(None),
        })
    }

    /// Writes plane `k`; a failure (no room left) is kept, and the scratch not used.
    fn write(&self, k: usize, plane: &VoxelData) {
        let failed = || self.failure.lock().unwrap_or_else(|e| e.into_inner());
        // The slabs' planes are written in parallel; the lock only guards the failure.
        if failed().is_some() {
            return;
        }
        let bytes: &[u8] = with_voxels!(plane, v => {
            // SAFETY: the bytes of plain numbers, in their own memory.
            unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(&v[..])) }
        });
        if let Err(e) = self.file.write_all_at(bytes, k as u64 * self.plane_bytes) {
            *failed() = Some(format!(
                "no room for the decoded values in a scratch file in {}: {e}",
                self.dir.display()
            ));
        }
    }
}

impl std::fmt::Debug for PagedVolume {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PagedVolume")
            .field("path", &self.path)
            .field("dims", &self.geometry.dims)
            .field("bricks", &self.bricks)
            .field("cache_bricks", &self.cache.capacity)
            .finish()
    }
}

/// One macrocell row's ranges, and the statistics of the planes it is the first to hold.
type Slab = (Vec<(f32, f32)>, ValueStats);

/// Bytes the largest brick (BRICK + 1 points per axis) of a volume of type `ty` takes, with
/// its points' gradients.
pub fn brick_bytes(ty: ScalarType) -> usize {
    (BRICK + 1).pow(3) * if wide(ty) { 28 } else { 20 }
}

/// The bytes the threads' bricks may hold beside the cache, and the least budget (those and
/// a cache of 8 bricks) for values of type `ty`: every thread may hold its recent bricks and
/// one it is reading (and, from a `compressed` file, the block it decodes).
fn least_bytes(ty: ScalarType, compressed: bool) -> (u64, u64) {
    let threads = rayon::current_num_threads() as u64;
    let brick = brick_bytes(ty) as u64;
    let block = if compressed { 2 * BLOCK_BYTES } else { 0 };
    let held = threads * ((RECENT as u64 + 1) * brick + block);
    (held, held + 8 * brick)
}

/// Whether f32 does not hold every value of `ty` exactly.
fn wide(ty: ScalarType) -> bool {
    use ScalarType::*;
    matches!(ty, U32 | I32 | U64 | I64 | F64)
}

impl PagedVolume {
    /// Opens the values of `path` (of type `ty` on the grid of `geometry`) that `pieces`
    /// hold (`vtk::locate`) with a cache of at most `budget` bytes, and builds the
    /// statistics and macrocells in one pass over the files. The error says what is wrong
    /// with a file or the budget.
    pub fn open(
        path: &Path,
        geometry: Geometry,
        ty: ScalarType,
        pieces: Vec<Piece>,
        budget: u64,
    ) -> Result<PagedVolume, String> {
        PagedVolume::open_as(path, geometry, ty, pieces, budget, true)
    }

    /// [`PagedVolume::open`]; `decode_once`: compressed values go to a scratch file (else
    /// their blocks are decoded as bricks need them).
    fn open_as(
        path: &Path,
        geometry: Geometry,
        ty: ScalarType,
        pieces: Vec<Piece>,
        budget: u64,
        decode_once: bool,
    ) -> Result<PagedVolume, String> {
        geometry.validate().map_err(|e| e.message)?;
        let several = pieces.len() > 1;
        let parts = pieces
            .into_iter()
            .map(|p| {
                Part::open(p, ty).map_err(|e| match several {
                    true => format!("{}: {}", e.0.display(), e.1),
                    false => e.1,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        if parts.is_empty() {
            return Err("no file holds the values".into());
        }
        let threads = rayon::current_num_threads() as u64;
        let compressed = parts.iter().any(|p| p.stored.blocks.is_some());
        let (held, floor) = least_bytes(ty, compressed);
        if budget < floor {
            return Err(format!(
                "reading it by bricks on {threads} threads needs at least {} for bricks, and the memory limit leaves {}; raise --memory-limit or use fewer --threads",
                crate::memory::human(floor as u128),
                crate::memory::human(budget as u128)
            ));
        }
        if maps_each_brick(budget) {
            return_bricks_to_the_system();
        }
        // A compressed file's decoded blocks get a quarter: a brick reads a few rows of each
        // block it touches, and its neighbours along x the rest.
        let bricks_share = match compressed {
            true => (budget - held) / 4 * 3,
            false => budget - held,
        };
        let dims = geometry.dims;
        let bricks = dims.map(|n| (n.max(2) - 1).div_ceil(BRICK));
        let mut v = PagedVolume {
            max: Vec3::new(
                (dims[0] - 1) as f32,
                (dims[1] - 1) as f32,
                (dims[2] - 1) as f32,
            ),
            last_cell: UVec3::from_array(dims.map(|n| n.saturating_sub(2) as u32)),
            step: dims.map(|n| usize::from(n > 1)),
            geometry,
            stats: ValueStats::empty(),
            path: path.to_owned(),
            parts,
            ty,
            macrocells: Macrocells::from_ranges([1; 3], 0, [0; 3], vec![(0.0, 0.0)]),
            bricks,
            cache: Cache::new(bricks_share as usize),
            blocks: Cache::new((budget - held - bricks_share) as usize),
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
            failure: OnceLock::new(),
            scratch_note: None,
        };
        // Compressed values are decoded once, by the statistics pass, into a scratch file
        // read in place from then on; where it cannot be written, blocks are decoded on
        // demand.
        let scratch = match compressed && decode_once {
            true => Some(Scratch::new(&v.geometry, ty)),
            false => None,
        };
        v.scan(budget / 2, scratch.as_ref().and_then(|s| s.as_ref().ok()))?;
        match scratch {
            Some(Ok(s)) => match s.failure.into_inner().unwrap_or_else(|e| e.into_inner()) {
                None => {
                    v.parts = vec![Part {
                        path: path.to_owned(),
                        file: s.file,
                        stored: Stored {
                            offset: 0,
                            big_endian: cfg!(target_endian = "big"),
                            blocks: None,
                        },
                        at: [0; 3],
                        dims,
                    }];
                    let (held, _) = least_bytes(ty, false);
                    v.cache = Cache::new((budget - held) as usize);
                    v.blocks = Cache::new(0);
                }
                Some(e) => v.scratch_note = Some(e),
            },
            Some(Err(e)) => v.scratch_note = Some(e),
            None => {}
        }
        Ok(v)
    }

    /// Statistics and macrocells from the file's z slabs (each macrocell row's planes and
    /// the stencil's margin), on the job's threads as far as `budget` bytes of planes allow.
    fn scan(&mut self, budget: u64, scratch: Option<&Scratch>) -> Result<(), String> {
        let dims = self.geometry.dims;
        let spans = spans(dims, SIZE);
        let plane_bytes = (dims[0] * dims[1] * self.ty.size_bytes()) as u64;
        let slab_bytes = plane_bytes * (SIZE as u64 + 3);
        let workers = (budget / slab_bytes.max(1)).clamp(1, rayon::current_num_threads() as u64);
        let rows: Vec<_> = spans[2].iter().copied().enumerate().collect();
        let mut out: Vec<Option<Result<Slab, String>>> = (0..rows.len()).map(|_| None).collect();
        let this = &*self;
        scoped_for_each_on(
            workers as usize,
            out.iter_mut().zip(rows),
            |(slot, (b, (z0, z1)))| {
                *slot = Some(this.slab(&spans, b, z0, z1, scratch));
            },
        );
        let mut ranges = Vec::new();
        let mut stats = ValueStats::empty();
        for r in out {
            let (cells, s) = r.expect("every slab scanned")?;
            ranges.extend(cells);
            stats = ValueStats::merge(stats, s);
        }
        let cells = spans.each_ref().map(|s| s.len());
        self.macrocells = Macrocells::from_ranges(cells, SIZE.trailing_zeros(), [0; 3], ranges);
        self.stats = stats;
        Ok(())
    }

    /// Macrocell row `b` (planes `z0..=z1`) and the statistics of the planes it is the
    /// first to hold (`b SIZE` up to the next row's), which go to `scratch` too.
    fn slab(
        &self,
        spans: &[Vec<(usize, usize)>; 3],
        b: usize,
        z0: usize,
        z1: usize,
        scratch: Option<&Scratch>,
    ) -> Result<Slab, String> {
        let dims = self.geometry.dims;
        let own = (b * SIZE)..((b + 1) * SIZE).min(dims[2]);
        let mut stats = ValueStats::empty();
        let mut failed = None;
        let cells = slab_ranges(dims, spans, |lo, hi| {
            for k in z0..=z1 {
                match self.plane(k) {
                    Ok(plane) => {
                        with_voxels!(&plane, v => column_ranges(lo, hi, v));
                        if own.contains(&k) {
                            stats = ValueStats::merge(stats, ValueStats::of(&plane));
                            if let Some(s) = scratch {
                                s.write(k, &plane);
                            }
                        }
                    }
                    Err(e) => {
                        failed = Some(e);
                        return;
                    }
                }
            }
        });
        match failed {
            Some(e) => Err(e),
            None => Ok((cells, stats)),
        }
    }

    /// Plane k of the file, in its own type.
    fn plane(&self, k: usize) -> Result<VoxelData, String> {
        let [nx, ny, _] = self.geometry.dims;
        self.region([0, 0, k], [nx, ny, 1])
            .map_err(|e| format!("cannot read the file: {e}"))
    }

    /// The points `lo + [0, dims)` of the grid, in its own type, from each part that holds
    /// some (a later part's values over an earlier one's): one read per run of rows that
    /// follow each other in both the file and the region (a row, a plane's rows, or whole
    /// planes).
    fn region(&self, lo: [usize; 3], dims: [usize; 3]) -> std::io::Result<VoxelData> {
        let size = self.ty.size_bytes();
        decode_into(
            self.ty,
            dims.iter().product(),
            self.parts[0].stored.big_endian,
            |dst: &mut [u8]| {
                for (n, part) in self.parts.iter().enumerate() {
                    // The points both hold, [a, b) in the grid's indices.
                    let (mut a, mut b) = ([0usize; 3], [0usize; 3]);
                    for ax in 0..3 {
                        let from = part.at[ax].max(lo[ax] as i64);
                        let to =
                            (part.at[ax] + part.dims[ax] as i64).min((lo[ax] + dims[ax]) as i64);
                        if to <= from {
                            break;
                        }
                        (a[ax], b[ax]) = (from as usize, to as usize);
                    }
                    if (0..3).any(|ax| b[ax] <= a[ax]) {
                        continue;
                    }
                    let (w, h, d) = (b[0] - a[0], b[1] - a[1], b[2] - a[2]);
                    let rows_follow = w == part.dims[0] && w == dims[0];
                    let planes_follow = rows_follow && h == part.dims[1] && h == dims[1];
                    let (runs_k, runs_j, len) = match (rows_follow, planes_follow) {
                        (_, true) => (1, 1, w * h * d),
                        (true, false) => (d, 1, w * h),
                        (false, _) => (d, h, w),
                    };
                    for k in a[2]..a[2] + runs_k {
                        for j in a[1]..a[1] + runs_j {
                            let local = [a[0], j, k].map(|v| v as i64);
                            let p: [usize; 3] =
                                std::array::from_fn(|ax| (local[ax] - part.at[ax]) as usize);
                            let from = (p[0] + part.dims[0] * (p[1] + part.dims[1] * p[2])) * size;
                            let to = ((a[0] - lo[0])
                                + dims[0] * ((j - lo[1]) + dims[1] * (k - lo[2])))
                                * size;
                            self.read_values(n, &mut dst[to..to + len * size], from as u64)?;
                        }
                    }
                }
                Ok(())
            },
        )
    }

    /// Part `n`'s values' bytes from byte `at` of its array into `dst`, as stored: read in
    /// place, or decoded from the compressed blocks they lie in (a block wholly inside
    /// `dst` straight into it, the others through the cache of decoded blocks). An error
    /// names the part's file when there are several.
    fn read_values(&self, n: usize, dst: &mut [u8], at: u64) -> std::io::Result<()> {
        let part = &self.parts[n];
        part.read_values(dst, at, &self.blocks, |k| k * self.parts.len() + n)
            .map_err(|e| match self.parts.len() {
                1 => e,
                _ => std::io::Error::new(e.kind(), format!("{}: {e}", part.path.display())),
            })
    }
}

impl Part {
    /// Opens piece `p`'s file and checks that it holds the piece's values of type `ty`; the
    /// error gives the file and what is wrong.
    fn open(p: Piece, ty: ScalarType) -> Result<Part, (PathBuf, String)> {
        let fail = |m: String| (p.path.clone(), m);
        let file =
            std::fs::File::open(&p.path).map_err(|e| fail(format!("cannot open the file: {e}")))?;
        let need = p.dims.iter().map(|&n| n as u128).product::<u128>() * ty.size_bytes() as u128;
        let len = file
            .metadata()
            .map_err(|e| fail(format!("cannot read the file: {e}")))?
            .len();
        let end = match &p.stored.blocks {
            Some(b) if b.total as u128 != need => {
                return Err(fail(format!(
                    "the compressed blocks hold {} bytes, the grid's values {need}",
                    b.total
                )))
            }
            Some(b) => b.starts.last().copied().unwrap_or(0) as u128,
            None => p.stored.offset as u128 + need,
        };
        if end > len as u128 {
            return Err(fail(format!(
                "the file is truncated: its values need the bytes up to {end}, the file has {len}"
            )));
        }
        Ok(Part {
            file,
            path: p.path,
            stored: p.stored,
            at: p.at,
            dims: p.dims,
        })
    }

    /// [`PagedVolume::read_values`] of this part, its decoded blocks kept in `cache` under
    /// `key(block)`.
    fn read_values(
        &self,
        dst: &mut [u8],
        at: u64,
        cache: &Cache<Box<[u8]>>,
        key: impl Fn(usize) -> usize,
    ) -> std::io::Result<()> {
        let Some(blocks) = &self.stored.blocks else {
            return self.file.read_exact_at(dst, self.stored.offset + at);
        };
        let mut done = 0;
        while done < dst.len() {
            let pos = at + done as u64;
            let k = (pos / blocks.block) as usize;
            let within = (pos % blocks.block) as usize;
            let len = blocks.len_of(k);
            let n = (len - within).min(dst.len() - done);
            let to = &mut dst[done..done + n];
            if within == 0 && n == len {
                DECOMPRESSOR.with(|z| blocks.decode(&self.file, k, &mut z.borrow_mut(), to))?;
            } else {
                let block = cache.get(key(k), false, || {
                    let mut b = vec![0; len].into_boxed_slice();
                    DECOMPRESSOR
                        .with(|z| blocks.decode(&self.file, k, &mut z.borrow_mut(), &mut b))?;
                    Ok::<_, std::io::Error>(b)
                })?;
                to.copy_from_slice(&block[within..within + n]);
            }
            done += n;
        }
        Ok(())
    }
}

impl PagedVolume {
    /// The first point of brick `b` and its points per axis.
    fn brick_box(&self, b: [usize; 3]) -> ([usize; 3], [usize; 3]) {
        let n = self.geometry.dims;
        let first = b.map(|i| i * BRICK);
        let dims = std::array::from_fn(|a| (first[a] + BRICK).min(n[a] - 1) - first[a] + 1);
        (first, dims)
    }

    /// Brick `b` read from the file, with its points' gradients when `gradients` (zeros,
    /// and the failure kept, if the read fails).
    fn read_brick(&self, b: [usize; 3], gradients: bool) -> Brick {
        let n = self.geometry.dims;
        let (first, dims) = self.brick_box(b);
        // With gradients, the points one beyond the brick (within the grid) as well.
        let margin = usize::from(gradients);
        let lo: [usize; 3] = std::array::from_fn(|a| first[a].saturating_sub(margin));
        let read: [usize; 3] =
            std::array::from_fn(|a| (first[a] + dims[a] - 1 + margin).min(n[a] - 1) - lo[a] + 1);
        match self.region(lo, read) {
            Ok(data) => {
                let all: Vec<f32> =
                    with_voxels!(&data, v => v.iter().map(|x| x.to_f32()).collect());
                self.brick_in(&data, &all, lo, read, b, gradients)
            }
            Err(e) => {
                let _ = self.failure.set(format!(
                    "cannot read the bricks of {}: {e}; the frame was not written",
                    self.path.display()
                ));
                let count = dims.iter().product();
                Brick {
                    dims,
                    values: vec![0.0; count].into(),
                    wide: wide(self.ty).then(|| vec![0.0; count].into()),
                    points: gradients.then(|| vec![Vec4::ZERO; count].into()),
                }
            }
        }
    }

    /// Brick `b` from the points `lo + [0, read)` (`data`, and as f32 `all`).
    fn brick_in(
        &self,
        data: &VoxelData,
        all: &[f32],
        lo: [usize; 3],
        read: [usize; 3],
        b: [usize; 3],
        gradients: bool,
    ) -> Brick {
        let n = self.geometry.dims;
        let (first, dims) = self.brick_box(b);
        // Point (i, j, k) of the region read, and of the brick.
        let index = |p: [usize; 3]| p[0] + read[0] * (p[1] + read[1] * p[2]);
        let at = |p: [usize; 3]| all[index(p)];
        let brick_points = || {
            (0..dims[2]).flat_map(move |k| {
                (0..dims[1]).flat_map(move |j| (0..dims[0]).map(move |i| [i, j, k]))
            })
        };
        let inner =
            |l: [usize; 3]| -> [usize; 3] { std::array::from_fn(|a| l[a] + first[a] - lo[a]) };
        let values = brick_points().map(|l| at(inner(l))).collect();
        let wide = wide(self.ty).then(|| {
            with_voxels!(data, v => brick_points()
                .map(|l| v[index(inner(l))].to_f64())
                .collect())
        });
        // As `grid::GridView::point_gradients`: central differences, one-sided on the
        // border, zero along an axis of one point; the value as w.
        let points = gradients.then(|| {
            brick_points()
                .map(|l| {
                    let p = inner(l);
                    let g: [f32; 3] = std::array::from_fn(|a| {
                        let (m, q, span) = crate::volume::grid::neighbours(first[a] + l[a], n[a]);
                        if span > 0.0 {
                            let (mut hi, mut low) = (p, p);
                            hi[a] = q - lo[a];
                            low[a] = m - lo[a];
                            (at(hi) - at(low)) / span
                        } else {
                            0.0
                        }
                    });
                    Vec4::new(g[0], g[1], g[2], at(p))
                })
                .collect()
        });
        Brick {
            dims,
            values,
            wide,
            points,
        }
    }

    /// `f` of the brick numbered `b` (with its points' gradients when `gradients`), from
    /// this thread's recent bricks or the cache.
    #[inline(always)]
    fn with_brick<R>(&self, b: [usize; 3], gradients: bool, f: impl FnOnce(&Brick) -> R) -> R {
        let n = b[0] + self.bricks[0] * (b[1] + self.bricks[1] * b[2]);
        RECENT_BRICKS.with(|r| {
            let mut r = r.borrow_mut();
            if r.owner != self.id {
                r.owner = self.id;
                r.slots = Default::default();
            }
            let slot = &mut r.slots[n % RECENT];
            if let Some((m, brick)) = slot {
                if *m == n && brick.serves(gradients) {
                    return f(brick);
                }
            }
            let read = || Ok::<_, std::convert::Infallible>(self.read_brick(b, gradients));
            let Ok(brick) = self.cache.get(n, gradients, read);
            let out = f(&brick);
            *slot = Some((n, brick));
            out
        })
    }

    /// The brick holding grid point `i` along each axis and the point's place in it.
    #[inline(always)]
    fn point_brick(&self, i: [usize; 3]) -> ([usize; 3], [usize; 3]) {
        let b: [usize; 3] = std::array::from_fn(|a| (i[a] / BRICK).min(self.bricks[a] - 1));
        (b, std::array::from_fn(|a| i[a] - b[a] * BRICK))
    }

    /// The value of grid point (i, j, k).
    #[inline]
    fn at(&self, i: usize, j: usize, k: usize) -> f32 {
        let (b, l) = self.point_brick([i, j, k]);
        self.with_brick(b, false, |brick| brick.at(l))
    }

    /// The volume's min/max macrocells (those the in-memory grid would have).
    pub fn macrocells(&self) -> &Macrocells {
        &self.macrocells
    }

    /// The finite value range, or (0, 0) when no voxel is finite.
    pub fn value_range(&self) -> (f64, f64) {
        self.stats.range.unwrap_or((0.0, 0.0))
    }

    /// Whether shading interpolates the points' gradients (as the grid in memory does when
    /// they take at most `volume::GRADIENT_BYTES_LIMIT`), rather than differencing samples.
    pub fn stores_gradients(&self) -> bool {
        self.geometry.voxel_count() * std::mem::size_of::<Vec4>() <= super::GRADIENT_BYTES_LIMIT
    }

    /// Why a compressed file's blocks are decoded as bricks need them (much slower than
    /// reading its decoded values from a scratch file), when they are.
    pub fn scratch_note(&self) -> Option<&str> {
        self.scratch_note.as_deref()
    }

    /// Why the values read so far are not the file's, if a read failed.
    pub fn failure(&self) -> Option<&str> {
        self.failure.get().map(String::as_str)
    }

    /// Whether a part's values are read from their compressed blocks.
    #[cfg(test)]
    fn compressed(&self) -> bool {
        self.parts.iter().any(|p| p.stored.blocks.is_some())
    }

    /// Bricks read from the file so far, and the most bytes the cache holds.
    #[cfg(test)]
    fn cache_figures(&self) -> (u64, usize) {
        (
            self.cache.reads.load(Ordering::Relaxed),
            self.cache.capacity,
        )
    }

    /// The bytes this volume may hold: its cache, every thread's recent bricks, and the
    /// macrocells.
    pub fn memory_bytes(&self) -> usize {
        let threads = rayon::current_num_threads();
        self.cache.capacity
            + self.blocks.capacity
            + threads * (RECENT + 1) * brick_bytes(self.ty)
            + self.macrocells.ranges().len() * 8
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Makes the C allocator map every allocation of a brick's size on its own and unmap it when
/// freed, so that evicted bricks leave the process: by default glibc keeps freed memory in
/// each thread's arena for reuse: a shaded render of a 55 MiB volume under a 28 MiB limit
/// measured 35 MB peak RSS on two threads, 28 MB on one, and 22 MB with this.
fn return_bricks_to_the_system() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn mallopt(param: std::ffi::c_int, value: std::ffi::c_int) -> std::ffi::c_int;
        }
        /// glibc's `M_MMAP_THRESHOLD`.
        const M_MMAP_THRESHOLD: std::ffi::c_int = -3;
        // SAFETY: mallopt only sets the allocator's parameter; every brick is larger.
        unsafe { mallopt(M_MMAP_THRESHOLD, 16 << 10) };
    }
}

/// Whether a cache of `budget` bytes may have each brick mapped on its own: the kernel
/// gives a process at most `vm.max_map_count` mappings (65530 by default), and a brick
/// takes up to three (values, wide values, gradients). An 11 GiB cache of a 2048^3 float32
/// volume, each brick mapped, failed an allocation ("memory allocation of 34816 bytes
/// failed") at 1.4 GB resident; a cache of at most 16384 bricks' values stays under it.
fn maps_each_brick(budget: u64) -> bool {
    const MOST_MAPPED_BRICKS: u64 = 16384;
    budget / ((BRICK as u64 + 1).pow(3) * 4) <= MOST_MAPPED_BRICKS
}

/// Each thread's last bricks, of the volume `owner`.
struct Recent {
    owner: u64,
    slots: [Option<(usize, Arc<Brick>)>; RECENT],
}

thread_local! {
    static RECENT_BRICKS: RefCell<Recent> = const {
        RefCell::new(Recent { owner: 0, slots: [const { None }; RECENT] })
    };
}

/// What a [`Cache`] holds: bricks, or decoded blocks of a compressed file.
trait Held {
    /// The bytes it takes.
    fn bytes(&self) -> usize;
    /// Whether it serves a request that needs gradients (`gradients`).
    fn serves(&self, gradients: bool) -> bool;
}

impl Held for Brick {
    fn bytes(&self) -> usize {
        Brick::bytes(self)
    }

    fn serves(&self, gradients: bool) -> bool {
        self.points.is_some() || !gradients
    }
}

impl Held for Box<[u8]> {
    fn bytes(&self) -> usize {
        self.len()
    }

    fn serves(&self, _: bool) -> bool {
        true
    }
}

thread_local! {
    /// Each thread's zlib decoder for compressed blocks.
    static DECOMPRESSOR: RefCell<libdeflater::Decompressor> =
        RefCell::new(libdeflater::Decompressor::new());
}

/// The shared least-recently-used bricks (or blocks).
struct Cache<T = Brick> {
    /// The most bytes held.
    capacity: usize,
    state: Mutex<CacheState<T>>,
    /// Items read from the file.
    reads: AtomicU64,
}

struct CacheState<T> {
    /// Item number -> the item and when it was last used.
    bricks: HashMap<usize, (Arc<T>, u64)>,
    /// When last used -> item number, oldest first.
    order: BTreeMap<u64, usize>,
    clock: u64,
    bytes: usize,
}

impl<T: Held> Cache<T> {
    fn new(capacity: usize) -> Cache<T> {
        Cache {
            capacity,
            state: Mutex::new(CacheState {
                bricks: HashMap::new(),
                order: BTreeMap::new(),
                clock: 0,
                bytes: 0,
            }),
            reads: AtomicU64::new(0),
        }
    }

    /// Item `n` (serving `gradients`), read by `read` (outside the lock) when the cache
    /// does not hold it so; a failed read is not kept.
    fn get<E>(
        &self,
        n: usize,
        gradients: bool,
        read: impl FnOnce() -> Result<T, E>,
    ) -> Result<Arc<T>, E> {
        let lock = || self.state.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(hit) = lock().touch(n, gradients) {
            return Ok(hit);
        }
        let brick = Arc::new(read()?);
        let mut s = lock();
        // Another thread may have read it meanwhile: one copy is kept.
        if let Some(hit) = s.touch(n, gradients) {
            return Ok(hit);
        }
        self.reads.fetch_add(1, Ordering::Relaxed);
        if let Some((old, used)) = s.bricks.remove(&n) {
            s.order.remove(&used);
            s.bytes -= old.bytes();
        }
        s.clock += 1;
        let now = s.clock;
        s.bytes += brick.bytes();
        s.bricks.insert(n, (brick.clone(), now));
        s.order.insert(now, n);
        while s.bytes > self.capacity {
            let Some((_, old)) = s.order.pop_first() else {
                break;
            };
            if let Some((b, _)) = s.bricks.remove(&old) {
                s.bytes -= b.bytes();
            }
        }
        Ok(brick)
    }
}

impl<T: Held> CacheState<T> {
    /// Item `n` if held (serving `gradients`), marked as used now.
    fn touch(&mut self, n: usize, gradients: bool) -> Option<Arc<T>> {
        self.clock += 1;
        let now = self.clock;
        let (brick, used) = self.bricks.get_mut(&n)?;
        if !brick.serves(gradients) {
            return None;
        }
        let old = std::mem::replace(used, now);
        let brick = brick.clone();
        self.order.remove(&old);
        self.order.insert(now, n);
        Some(brick)
    }
}

/// The [`Field`] methods every sampler over a [`PagedVolume`] (its `.0`) shares.
macro_rules! paged_field_methods {
    () => {
        fn index_max(&self) -> Vec3 {
            self.0.max
        }

        fn grid_dims(&self) -> Option<[usize; 3]> {
            Some(self.0.geometry.dims)
        }

        fn cell(&self, c: [usize; 3]) -> [f64; 8] {
            let g = self.0;
            let b: [usize; 3] = std::array::from_fn(|a| (c[a] / BRICK).min(g.bricks[a] - 1));
            g.with_brick(b, false, |brick| {
                std::array::from_fn(|n| {
                    let l: [usize; 3] = std::array::from_fn(|a| {
                        (c[a] - b[a] * BRICK + ((n >> a) & 1)).min(brick.dims[a] - 1)
                    });
                    let i = l[0] + brick.dims[0] * (l[1] + brick.dims[1] * l[2]);
                    match &brick.wide {
                        Some(w) => w[i],
                        None => brick.values[i] as f64,
                    }
                })
            })
        }
    };
}

/// Trilinear interpolation of a [`PagedVolume`].
#[derive(Clone, Copy)]
pub struct PagedTrilinear<'a>(pub &'a PagedVolume);
/// Nearest-neighbour sampling of a [`PagedVolume`].
#[derive(Clone, Copy)]
pub struct PagedNearest<'a>(pub &'a PagedVolume);
/// Tricubic Catmull-Rom interpolation of a [`PagedVolume`] (each point through the cache).
#[derive(Clone, Copy)]
pub struct PagedTricubic<'a>(pub &'a PagedVolume);

/// Trilinear interpolation at `p` of the per-point `points` of the bricks (their values, or
/// their gradients with `gradients`), as `grid::GridView::trilinear` does it.
#[inline(always)]
fn trilinear<Q: Lerp>(
    g: &PagedVolume,
    p: Vec3,
    gradients: bool,
    points: impl FnOnce(&Brick) -> &[Q],
) -> Q {
    let (c, f) = cell_at(g.max, g.last_cell, p);
    let c = [c.x as usize, c.y as usize, c.z as usize];
    let b = c.map(|i| i / BRICK);
    g.with_brick(b, gradients, |brick| {
        let [dx, dy, _] = brick.dims;
        let l: [usize; 3] = std::array::from_fn(|a| c[a] - b[a] * BRICK);
        let base = l[0] + dx * (l[1] + dy * l[2]);
        let (sx, sy, sz) = (g.step[0], g.step[1] * dx, g.step[2] * dx * dy);
        let data = points(brick);
        let v = |o: usize| data[base + o];
        let x00 = Q::lerp(v(0), v(sx), f.x);
        let x10 = Q::lerp(v(sy), v(sy + sx), f.x);
        let x01 = Q::lerp(v(sz), v(sz + sx), f.x);
        let x11 = Q::lerp(v(sz + sy), v(sz + sy + sx), f.x);
        Q::lerp(Q::lerp(x00, x10, f.y), Q::lerp(x01, x11, f.y), f.z)
    })
}

/// The points' gradients of a brick read with them.
fn gradients(b: &Brick) -> &[Vec4] {
    b.points.as_deref().expect("a brick read with gradients")
}

impl Field for PagedTrilinear<'_> {
    paged_field_methods!();

    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        trilinear(self.0, p, false, |b| &b.values)
    }
}

/// Trilinear interpolation of a [`PagedVolume`] with its points' gradients, as
/// `grid::TrilinearWithGradients` of the grid in memory.
#[derive(Clone, Copy)]
pub struct PagedTrilinearWithGradients<'a>(pub &'a PagedVolume);

impl Field for PagedTrilinearWithGradients<'_> {
    paged_field_methods!();

    const GRADIENT_WITH_SAMPLE: bool = true;

    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        trilinear(self.0, p, false, |b| &b.values)
    }

    #[inline]
    fn gradient(&self, p: Vec3) -> Vec3 {
        trilinear(self.0, p, true, gradients).truncate()
    }

    #[inline]
    fn sample_with_gradient(&self, p: Vec3) -> (f32, Vec3) {
        let q = trilinear(self.0, p, true, gradients);
        (q.w, q.truncate())
    }
}

impl Field for PagedNearest<'_> {
    paged_field_methods!();

    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        let g = self.0;
        let q = nearest_point(g.max, p);
        g.at(q.x as usize, q.y as usize, q.z as usize)
    }
}

impl Field for PagedTricubic<'_> {
    paged_field_methods!();

    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        let g = self.0;
        tricubic_at(g.max, g.geometry.dims, p, |i, j, k| g.at(i, j, k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::grid::{GridView, Nearest, Tricubic, Trilinear, TrilinearWithGradients};
    use crate::volume::vtk::{locate, write_vti_as, ArraySelect, Compression};
    use crate::volume::{Volume, Voxel};
    use glam::DVec3;

    /// Values with no two neighbours equal, and brick borders on every axis.
    fn values<T: Voxel>(dims: [usize; 3], f: impl Fn(f64) -> T) -> Vec<T> {
        (0..dims.iter().product::<usize>())
            .map(|n| f(((n as f64 * 0.618_034).fract() - 0.3) * 200.0))
            .collect()
    }

    fn open(path: &Path, budget: u64) -> PagedVolume {
        open_as(path, budget, true)
    }

    /// `open`, compressed values decoded `once` into a scratch file or on demand.
    fn open_as(path: &Path, budget: u64, once: bool) -> PagedVolume {
        let l = locate(path, &ArraySelect::default()).unwrap().unwrap();
        PagedVolume::open_as(path, l.geometry, l.ty, l.pieces, budget, once).unwrap()
    }

    /// The smallest budget [`PagedVolume::open`] takes: the cache holds 8 bricks.
    /// The least budget for the array `path` holds.
    fn least_budget(path: &Path, select: &ArraySelect) -> u64 {
        let l = locate(path, select).unwrap().unwrap();
        let compressed = l.pieces.iter().any(|p| p.stored.blocks.is_some());
        least_bytes(l.ty, compressed).1
    }

    /// Positions over the whole box and past it, on cell faces, and NaN.
    fn positions(dims: [usize; 3]) -> Vec<Vec3> {
        let mut s = 7u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let max = Vec3::from_array(dims.map(|n| (n - 1) as f32));
        let mut out: Vec<Vec3> = (0..4000)
            .map(|_| Vec3::new(next(), next(), next()) * (max + 2.0) - 1.0)
            .collect();
        out.extend((0..200).map(|i| Vec3::new(32.0, (i % 40) as f32, 64.0 - (i % 7) as f32)));
        out.extend([max, Vec3::ZERO, Vec3::splat(f32::NAN), max + 0.5]);
        out
    }

    /// Every sampler, the cells, the statistics and the macrocells of the bricks read from
    /// the file are bit for bit those of the grid in memory, through a cache small enough
    /// to evict.
    /// Checks a file's volume read by bricks against the volume in memory.
    fn file_as_in_memory(volume: &Volume, path: &Path) {
        let budget = least_budget(path, &ArraySelect::default());
        same_as_in_memory(volume, open(path, budget));
        let paged = open_as(path, budget, false);
        if paged.compressed() {
            same_as_in_memory(volume, paged);
        }
    }

    fn same_as_in_memory(volume: &Volume, paged: PagedVolume) {
        let dims = volume.geometry.dims;
        assert_eq!(paged.stats, volume.stats);
        let (a, b) = (paged.macrocells(), volume.macrocells());
        assert_eq!((a.cells(), a.shift()), (b.cells(), b.shift()));
        let bits = |r: &[(f32, f32)]| -> Vec<(u32, u32)> {
            r.iter().map(|(l, h)| (l.to_bits(), h.to_bits())).collect()
        };
        assert_eq!(bits(a.ranges()), bits(b.ranges()));
        crate::with_grid!(volume, g => {
            let g: GridView<_> = g;
            let points = g.point_gradients();
            for p in positions(dims) {
                let t = Trilinear(g).sample(p);
                assert_eq!(PagedTrilinear(&paged).sample(p).to_bits(), t.to_bits(), "{p}");
                let n = Nearest(g).sample(p);
                assert_eq!(PagedNearest(&paged).sample(p).to_bits(), n.to_bits(), "{p}");
                let c = Tricubic(g).sample(p);
                assert_eq!(PagedTricubic(&paged).sample(p).to_bits(), c.to_bits(), "{p}");
                assert_eq!(
                    PagedTrilinear(&paged).gradient(p),
                    Trilinear(g).gradient(p),
                    "{p}"
                );
                let stored = TrilinearWithGradients(g, &points);
                let paged = PagedTrilinearWithGradients(&paged);
                assert_eq!(paged.sample_with_gradient(p), stored.sample_with_gradient(p), "{p}");
                assert_eq!(paged.gradient(p), stored.gradient(p), "{p}");
            }
            if dims.iter().all(|&n| n >= 2) {
                for c in [[0, 0, 0], [31, 31, 31], [32, 0, 31], [99, 99, 99]] {
                    let c: [usize; 3] = std::array::from_fn(|a| c[a].min(dims[a] - 2));
                    assert_eq!(PagedTrilinear(&paged).cell(c), g.cell(c), "{c:?}");
                }
            }
        });
        let (reads, capacity) = paged.cache_figures();
        let bricks = paged.bricks.iter().product::<usize>() as u64;
        assert!(
            reads >= bricks.min(capacity as u64 + 1),
            "{reads} reads of {bricks} bricks"
        );
        assert!(paged.failure().is_none());
    }

    #[test]
    fn raw_vti_bricks_sample_as_the_grid_in_memory_for_each_type() {
        let dir = tempfile::tempdir().unwrap();
        let geometry = |dims| Geometry::new(dims, DVec3::ZERO, DVec3::ONE);
        let grids = [
            (
                [70, 37, 66],
                VoxelData::F32(values([70, 37, 66], |v| v as f32)),
            ),
            (
                [65, 33, 40],
                VoxelData::U8(values([65, 33, 40], |v| (v + 100.0) as u8)),
            ),
            (
                [40, 1, 34],
                VoxelData::I16(values([40, 1, 34], |v| (v * 90.0) as i16)),
            ),
            (
                [33, 66, 3],
                VoxelData::F64(values([33, 66, 3], |v| v * 1e-3 + 1e9)),
            ),
        ];
        for (i, (dims, data)) in grids.into_iter().enumerate() {
            let volume = Volume::new(geometry(dims), data).unwrap();
            // As they are, and in zlib blocks of 32 KiB (which straddle rows and planes).
            for compression in [Compression::None, Compression::Zlib] {
                let path = dir.path().join(format!("v{i}{compression:?}.vti"));
                write_vti_as(&path, &volume, "v", compression).unwrap();
                file_as_in_memory(&volume, &path);
            }
        }
    }

    #[test]
    fn legacy_binary_bricks_sample_as_the_grid_in_memory() {
        let dir = tempfile::tempdir().unwrap();
        let dims = [67, 34, 35];
        let v: Vec<f32> = values(dims, |v| v as f32);
        let mut file = format!(
            "# vtk DataFile Version 3.0\nt\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS {} {} {}\n\
             ORIGIN 0 0 0\nSPACING 1 1 1\nPOINT_DATA {}\nSCALARS v float 1\nLOOKUP_TABLE default\n",
            dims[0], dims[1], dims[2], v.len()
        )
        .into_bytes();
        file.extend(v.iter().flat_map(|x| x.to_be_bytes()));
        let path = dir.path().join("v.vtk");
        std::fs::write(&path, file).unwrap();
        let geometry = Geometry::new(dims, DVec3::ZERO, DVec3::ONE);
        file_as_in_memory(&Volume::new(geometry, VoxelData::F32(v)).unwrap(), &path);
    }

    /// A float32 volume of `dims` written to `dir/v.vti` uncompressed.
    fn raw_vti(dir: &Path, dims: [usize; 3]) -> (Volume, std::path::PathBuf) {
        let volume = Volume::new(
            Geometry::new(dims, DVec3::ZERO, DVec3::ONE),
            VoxelData::F32(values(dims, |v| v as f32)),
        )
        .unwrap();
        let path = dir.join("v.vti");
        write_vti_as(&path, &volume, "v", Compression::None).unwrap();
        (volume, path)
    }

    #[test]
    fn a_file_cut_short_after_opening_is_a_failure_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let (_, path) = raw_vti(dir.path(), [66, 66, 66]);
        let paged = open(&path, least_budget(&path, &ArraySelect::default()));
        let len = std::fs::metadata(&path).unwrap().len();
        std::fs::OpenOptions::new()
            .write(true)
            .open(&path)
            .unwrap()
            .set_len(len / 2)
            .unwrap();
        assert_eq!(PagedTrilinear(&paged).sample(Vec3::splat(65.0)), 0.0);
        let why = paged.failure().expect("the failed read is kept");
        assert!(
            why.contains("v.vti") && why.contains("not written"),
            "{why}"
        );
        // Opened again, the short file is refused before anything renders.
        let l = locate(&path, &ArraySelect::default());
        assert!(l.is_err(), "{l:?}");
    }

    #[test]
    fn pvti_pieces_with_ghost_layers_sample_as_the_image_assembled_in_memory() {
        // Written by VTK: four pieces of raw appended lz4 blocks, overlapping by a ghost
        // layer.
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/vtk");
        let path = dir.join("pvti_ghost_raw_lz4.pvti");
        for array in ["point:RTData", "point:twice"] {
            let select = ArraySelect {
                array: Some(array.into()),
                ..Default::default()
            };
            let l = locate(&path, &select).unwrap().unwrap();
            assert_eq!(l.pieces.len(), 4);
            assert_eq!(l.pieces[3].at, [3, 2, 0]);
            let volume = crate::volume::vtk::load(&path, &select).unwrap();
            assert_eq!(l.geometry, volume.geometry);
            // The pieces decoded once into a scratch file, and block by block on demand.
            for once in [true, false] {
                let budget = least_budget(&path, &select);
                let (g, pieces) = (l.geometry.clone(), l.pieces.clone());
                let paged = PagedVolume::open_as(&path, g, l.ty, pieces, budget, once).unwrap();
                assert_eq!(paged.compressed(), !once);
                same_as_in_memory(&volume, paged);
            }
        }
        // A piece left out of the list: the first point no piece holds, as the reader
        // in memory names it.
        let tmp = tempfile::tempdir().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let last = text.lines().find(|l| l.contains("_3.vti")).unwrap();
        let gap = tmp.path().join("gap.pvti");
        std::fs::write(&gap, text.replace(last, "")).unwrap();
        for n in 0..3 {
            let piece = format!("pvti_ghost_raw_lz4_{n}.vti");
            std::fs::copy(dir.join(&piece), tmp.path().join(&piece)).unwrap();
        }
        let lazy = locate(&gap, &ArraySelect::default()).unwrap_err().message;
        let whole = crate::volume::vtk::load(&gap, &ArraySelect::default()).unwrap_err();
        assert!(
            lazy.contains("index (3, 7, 0)") && whole.message.contains("index (3, 7, 0)"),
            "{lazy} / {}",
            whole.message
        );
    }

    #[test]
    fn a_compressed_block_damaged_after_opening_is_a_failure_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let (volume, path) = raw_vti(dir.path(), [66, 66, 66]);
        write_vti_as(&path, &volume, "v", Compression::Zlib).unwrap();
        let paged = open_as(&path, least_budget(&path, &ArraySelect::default()), false);
        let blocks = paged.parts[0]
            .stored
            .blocks
            .clone()
            .expect("zlib blocks are located");
        assert_eq!(blocks.starts.len(), 66usize.pow(3) * 4 / (32 << 10) + 2);
        // The first block's compressed bytes overwritten (the statistics pass decoded it
        // first, and the later planes' blocks have taken its place in the small cache).
        std::fs::OpenOptions::new()
            .write(true)
            .open(&path)
            .unwrap()
            .write_all_at(&[0xff; 64], blocks.starts[0])
            .unwrap();
        assert_eq!(PagedTrilinear(&paged).sample(Vec3::splat(0.5)), 0.0);
        let why = paged.failure().expect("the damaged block is kept");
        assert!(
            why.contains("v.vti") && why.contains("zlib block 0 is damaged"),
            "{why}"
        );
        // A block not damaged reads as before.
        let p = Vec3::new(60.5, 61.25, 64.5);
        crate::with_grid!(&volume, g => {
            let g: GridView<_> = g;
            assert_eq!(PagedTrilinear(&paged).sample(p), Trilinear(g).sample(p));
        });
    }

    #[test]
    fn only_small_caches_map_each_brick() {
        assert!(maps_each_brick(256 << 20));
        assert!(!maps_each_brick(11 << 30));
    }

    #[test]
    fn a_budget_below_the_threads_bricks_is_refused_with_the_figures() {
        let dir = tempfile::tempdir().unwrap();
        let (_, path) = raw_vti(dir.path(), [9, 9, 9]);
        let l = locate(&path, &ArraySelect::default()).unwrap().unwrap();
        let e = PagedVolume::open(
            &path,
            l.geometry,
            l.ty,
            l.pieces,
            least_budget(&path, &ArraySelect::default()) - 1,
        )
        .unwrap_err();
        assert!(e.contains("--memory-limit") && e.contains("MiB"), "{e}");
        // ASCII values are not located: the reason names their storage.
        let ascii = dir.path().join("a.vtk");
        std::fs::write(
            &ascii,
            "# vtk DataFile Version 3.0\na\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 2 1 1\n\
             ORIGIN 0 0 0\nSPACING 1 1 1\nPOINT_DATA 2\nSCALARS v float 1\nLOOKUP_TABLE default\n0 1\n",
        )
        .unwrap();
        let why = locate(&ascii, &ArraySelect::default())
            .unwrap()
            .unwrap_err();
        assert!(why.contains("ascii"), "{why}");
    }
}
