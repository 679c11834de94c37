//! Scalar volumes: the regular-grid geometry (world <-> index transforms), voxel storage
//! that keeps each file's scalar type, the value range, and the samplers the renderer uses.
//!
//! In: voxels from a reader (`vtk`) or a procedural field. Out: [`Volume`], which knows
//! nothing of scenes or frames. Index space has voxel centres on integer coordinates, so the
//! sampled domain of a grid with `dims` points is `[0, dims-1]` along each axis.

mod bytes;
pub mod grid;
pub mod histogram;
pub mod macrocells;
pub mod paged;
pub mod procedural;
mod source;
pub mod sparse;
pub mod vdb;
pub mod vtk;

pub use source::VolumeSource;

use glam::{DAffine3, DMat3, DVec3};
use std::fmt;

/// Where the grid points of a volume are in world space.
#[derive(Clone, Debug, PartialEq)]
pub struct Geometry {
    /// Number of grid points along i, j, k (each >= 1).
    pub dims: [usize; 3],
    /// World position of grid point (0, 0, 0).
    pub origin: DVec3,
    /// Distance between grid points along each index axis (each > 0).
    pub spacing: DVec3,
    /// Orthonormal rotation whose columns are the world directions of the i, j, k axes
    /// (VTK's `Direction`); identity for axis-aligned volumes.
    pub direction: DMat3,
}

impl Geometry {
    /// An axis-aligned geometry.
    pub fn new(dims: [usize; 3], origin: DVec3, spacing: DVec3) -> Self {
        Geometry {
            dims,
            origin,
            spacing,
            direction: DMat3::IDENTITY,
        }
    }

    /// Checks the invariants every renderer relies on.
    pub fn validate(&self) -> Result<(), VolumeError> {
        if self.dims.contains(&0) {
            return Err(VolumeError::new(format!(
                "dimensions {:?} contain a zero",
                self.dims
            )));
        }
        let points = self
            .dims
            .iter()
            .try_fold(1u64, |n, &d| n.checked_mul(d as u64));
        if points.is_none_or(|n| n > MAX_POINTS) {
            return Err(VolumeError::new(format!(
                "dimensions {:?} give more than 2^40 points",
                self.dims
            )));
        }
        let s = self.spacing;
        let sane = |v: f64| (1e-30..=1e30).contains(&v);
        if !(sane(s.x) && sane(s.y) && sane(s.z)) {
            return Err(VolumeError::new(format!(
                "spacing {:?} must be between 1e-30 and 1e30 on every axis",
                s.to_array()
            )));
        }
        if !(self.origin.is_finite() && self.origin.abs().max_element() <= 1e30) {
            return Err(VolumeError::new(format!(
                "origin {:?} must be finite and within 1e30",
                self.origin.to_array()
            )));
        }
        let d = self.direction;
        let orthonormal = (d.transpose() * d - DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .all(|e| e.abs() < 1e-6);
        if !orthonormal {
            return Err(VolumeError::new(format!(
                "direction matrix {:?} is not orthonormal",
                d.to_cols_array()
            )));
        }
        Ok(())
    }

    pub fn voxel_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// The affine map from continuous index coordinates to world coordinates.
    pub fn world_from_index(&self) -> DAffine3 {
        DAffine3::from_mat3_translation(
            self.direction * DMat3::from_diagonal(self.spacing),
            self.origin,
        )
    }

    /// The inverse of [`Geometry::world_from_index`].
    pub fn index_from_world(&self) -> DAffine3 {
        let linear = DMat3::from_diagonal(self.spacing.recip()) * self.direction.transpose();
        DAffine3::from_mat3_translation(linear, -(linear * self.origin))
    }

    /// The largest index coordinate along each axis (`dims - 1`).
    pub fn index_max(&self) -> DVec3 {
        DVec3::new(
            (self.dims[0] - 1) as f64,
            (self.dims[1] - 1) as f64,
            (self.dims[2] - 1) as f64,
        )
    }

    /// Axis-aligned world bounds of the sampled domain.
    pub fn world_bounds(&self) -> (DVec3, DVec3) {
        let m = self.world_from_index();
        let hi = self.index_max();
        let mut lo_w = DVec3::splat(f64::INFINITY);
        let mut hi_w = DVec3::splat(f64::NEG_INFINITY);
        for c in 0..8 {
            let p = DVec3::new(
                if c & 1 == 0 { 0.0 } else { hi.x },
                if c & 2 == 0 { 0.0 } else { hi.y },
                if c & 4 == 0 { 0.0 } else { hi.z },
            );
            let w = m.transform_point3(p);
            lo_w = lo_w.min(w);
            hi_w = hi_w.max(w);
        }
        (lo_w, hi_w)
    }

    /// Smallest grid spacing: the length of one voxel step.
    pub fn min_spacing(&self) -> f64 {
        self.spacing.min_element()
    }
}

/// The scalar types voxels may have, as in VTK.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScalarType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    U64,
    I64,
    F32,
    F64,
}

impl ScalarType {
    pub fn size_bytes(self) -> usize {
        match self {
            ScalarType::U8 | ScalarType::I8 => 1,
            ScalarType::U16 | ScalarType::I16 => 2,
            ScalarType::U32 | ScalarType::I32 | ScalarType::F32 => 4,
            ScalarType::U64 | ScalarType::I64 | ScalarType::F64 => 8,
        }
    }

    /// VTK's name of the type (as in `.vti` files).
    pub fn vtk_name(self) -> &'static str {
        match self {
            ScalarType::U8 => "UInt8",
            ScalarType::I8 => "Int8",
            ScalarType::U16 => "UInt16",
            ScalarType::I16 => "Int16",
            ScalarType::U32 => "UInt32",
            ScalarType::I32 => "Int32",
            ScalarType::U64 => "UInt64",
            ScalarType::I64 => "Int64",
            ScalarType::F32 => "Float32",
            ScalarType::F64 => "Float64",
        }
    }
}

/// One voxel value type. The renderer is generic over it, so a `u8` volume stays `u8` in
/// memory and is converted per sample.
pub trait Voxel: Copy + Send + Sync + 'static {
    const TYPE: ScalarType;
    fn to_f32(self) -> f32;
    fn to_f64(self) -> f64;
}

macro_rules! impl_voxel {
    ($($t:ty => $v:ident),*) => {$(
        impl Voxel for $t {
            const TYPE: ScalarType = ScalarType::$v;
            #[inline(always)]
            fn to_f32(self) -> f32 { self as f32 }
            #[inline(always)]
            fn to_f64(self) -> f64 { self as f64 }
        }
    )*};
}
impl_voxel!(u8 => U8, i8 => I8, u16 => U16, i16 => I16, u32 => U32, i32 => I32,
            u64 => U64, i64 => I64, f32 => F32, f64 => F64);

/// Voxel values in their own type, x fastest, then y, then z (VTK's order).
#[derive(Clone, Debug, PartialEq)]
pub enum VoxelData {
    U8(Vec<u8>),
    I8(Vec<i8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    U32(Vec<u32>),
    I32(Vec<i32>),
    U64(Vec<u64>),
    I64(Vec<i64>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// Runs `$body` with `$v` bound to the typed `Vec` inside a [`VoxelData`], so generic code
/// is monomorphised per scalar type and the match happens once, not per voxel.
#[macro_export]
macro_rules! with_voxels {
    ($data:expr, $v:ident => $body:expr) => {
        match $data {
            $crate::volume::VoxelData::U8($v) => $body,
            $crate::volume::VoxelData::I8($v) => $body,
            $crate::volume::VoxelData::U16($v) => $body,
            $crate::volume::VoxelData::I16($v) => $body,
            $crate::volume::VoxelData::U32($v) => $body,
            $crate::volume::VoxelData::I32($v) => $body,
            $crate::volume::VoxelData::U64($v) => $body,
            $crate::volume::VoxelData::I64($v) => $body,
            $crate::volume::VoxelData::F32($v) => $body,
            $crate::volume::VoxelData::F64($v) => $body,
        }
    };
}

impl VoxelData {
    pub fn len(&self) -> usize {
        with_voxels!(self, v => v.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn scalar_type(&self) -> ScalarType {
        fn ty<T: Voxel>(_: &[T]) -> ScalarType {
            T::TYPE
        }
        with_voxels!(self, v => ty(v))
    }

    pub fn size_bytes(&self) -> usize {
        self.len() * self.scalar_type().size_bytes()
    }

    /// Value at a linear index, as f64 (exact for every type but 64-bit integers > 2^53).
    pub fn get_f64(&self, i: usize) -> f64 {
        with_voxels!(self, v => v[i].to_f64())
    }
}

/// Summary of the values in a volume.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueStats {
    /// Smallest and largest finite value; `None` when no value is finite.
    pub range: Option<(f64, f64)>,
    /// Number of NaN voxels.
    pub nan_count: usize,
    /// Number of +/-Inf voxels.
    pub inf_count: usize,
}

impl ValueStats {
    /// The statistics of `data`, scanned in blocks on the current thread pool (the same
    /// result for any thread count: bounds and counts do not depend on the order).
    pub fn of(data: &VoxelData) -> ValueStats {
        use rayon::prelude::*;
        /// Voxels per block (16 MiB of float32).
        const BLOCK: usize = 1 << 22;
        let merge = ValueStats::merge;
        match data {
            #[cfg(target_arch = "x86_64")]
            VoxelData::F32(v) if crate::simd::avx2() => v
                .par_chunks(BLOCK)
                // SAFETY: the CPU has AVX2.
                .map(|b| unsafe { scan_f32_avx2(b) })
                .reduce(ValueStats::empty, merge),
            _ => {
                with_voxels!(data, v => v.par_chunks(BLOCK).map(scan).reduce(ValueStats::empty, merge))
            }
        }
    }

    /// The statistics of no voxels.
    pub(crate) fn empty() -> ValueStats {
        ValueStats {
            range: None,
            nan_count: 0,
            inf_count: 0,
        }
    }

    /// The statistics of two blocks together.
    pub(crate) fn merge(a: ValueStats, b: ValueStats) -> ValueStats {
        let range = match (a.range, b.range) {
            (Some((l0, h0)), Some((l1, h1))) => Some((l0.min(l1), h0.max(h1))),
            (r, None) | (None, r) => r,
        };
        ValueStats {
            range,
            nan_count: a.nan_count + b.nan_count,
            inf_count: a.inf_count + b.inf_count,
        }
    }
}

/// [`ValueStats::of`]'s scan of any voxel type: the finite range and the NaN and infinity
/// counts, value by value.
fn scan<T: Voxel>(v: &[T]) -> ValueStats {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut nan_count, mut inf_count) = (0, 0);
    for x in v {
        let x = x.to_f64();
        if x.is_nan() {
            nan_count += 1;
        } else if x.is_infinite() {
            inf_count += 1;
        } else {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    let range = (lo <= hi).then_some((lo, hi));
    ValueStats {
        range,
        nan_count,
        inf_count,
    }
}

/// [`scan`] of f32 voxels, eight at a time in AVX2 registers: NaN and infinity told from
/// the exponent bits, the range kept in f32 (which f64 holds exactly), the lanes' ranges
/// and counts combined at the end and the tail left to [`scan`]. The same range as
/// [`scan`]'s, but for the sign of a zero bound (which `f64::min` leaves unspecified too).
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn scan_f32_avx2(v: &[f32]) -> ValueStats {
    use std::arch::x86_64::*;
    let chunks = v.chunks_exact(8);
    let tail = scan(chunks.remainder());
    let magnitude_mask = _mm256_set1_epi32(i32::MAX);
    let exponent = _mm256_set1_epi32(0x7f80_0000);
    let (mut lo, mut hi) = (
        _mm256_set1_ps(f32::INFINITY),
        _mm256_set1_ps(f32::NEG_INFINITY),
    );
    // Per-lane counts, as negated sums of all-ones masks (each lane counts at most
    // 2^31 - 1 voxels per block, so blocks of 2^28 chunks are summed into usize).
    let (mut nan, mut inf) = (0usize, 0usize);
    for block in v[..v.len() - chunks.remainder().len()].chunks(8 << 28) {
        let (mut nan_lanes, mut inf_lanes) = (_mm256_setzero_si256(), _mm256_setzero_si256());
        for c in block.chunks_exact(8) {
            // SAFETY: c holds eight f32.
            let x = unsafe { _mm256_loadu_ps(c.as_ptr()) };
            let m = _mm256_and_si256(_mm256_castps_si256(x), magnitude_mask);
            // Signed compares are right: magnitudes are below 2^31.
            let is_nan = _mm256_cmpgt_epi32(m, exponent);
            let is_inf = _mm256_cmpeq_epi32(m, exponent);
            let finite = _mm256_castsi256_ps(_mm256_cmpgt_epi32(exponent, m));
            nan_lanes = _mm256_sub_epi32(nan_lanes, is_nan);
            inf_lanes = _mm256_sub_epi32(inf_lanes, is_inf);
            // Non-finite lanes leave the bounds as they are.
            lo = _mm256_blendv_ps(lo, _mm256_min_ps(x, lo), finite);
            hi = _mm256_blendv_ps(hi, _mm256_max_ps(x, hi), finite);
        }
        let lanes = |c: __m256i| {
            let mut out = [0u32; 8];
            // SAFETY: out has room for eight u32.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast(), c) };
            out.iter().map(|&n| n as usize).sum::<usize>()
        };
        nan += lanes(nan_lanes);
        inf += lanes(inf_lanes);
    }
    let (mut los, mut his) = ([0f32; 8], [0f32; 8]);
    // SAFETY: each array has room for eight f32.
    unsafe {
        _mm256_storeu_ps(los.as_mut_ptr(), lo);
        _mm256_storeu_ps(his.as_mut_ptr(), hi);
    }
    let (t_lo, t_hi) = tail
        .range
        .map_or((f32::INFINITY, f32::NEG_INFINITY), |(a, b)| {
            (a as f32, b as f32)
        });
    let lo = los.into_iter().fold(t_lo, f32::min);
    let hi = his.into_iter().fold(t_hi, f32::max);
    ValueStats {
        range: (lo <= hi).then_some((lo as f64, hi as f64)),
        nan_count: nan + tail.nan_count,
        inf_count: inf + tail.inf_count,
    }
}

/// A scalar field on a regular grid.
#[derive(Clone, Debug)]
pub struct Volume {
    pub geometry: Geometry,
    pub data: VoxelData,
    pub stats: ValueStats,
    /// Min/max macrocells for empty-space skipping, built on first use.
    macrocells: std::sync::OnceLock<macrocells::Macrocells>,
    /// Index-space gradients at the grid points, built on first use by shading or
    /// gradient opacity (None: over [`GRADIENT_BYTES_LIMIT`]).
    gradients: std::sync::OnceLock<Option<Vec<glam::Vec4>>>,
}

/// The most grid points a volume may have (2^40: 4 TiB of float32).
pub const MAX_POINTS: u64 = 1 << 40;

/// The largest precomputed gradient volume (16 bytes per voxel: the gradient and the value);
/// larger volumes compute
/// gradients on the fly from six samples.
pub const GRADIENT_BYTES_LIMIT: usize = 2 << 30;

impl Volume {
    /// Builds a volume, checking that the data fills the grid and the geometry is valid.
    pub fn new(geometry: Geometry, data: VoxelData) -> Result<Volume, VolumeError> {
        geometry.validate()?;
        if data.len() != geometry.voxel_count() {
            return Err(VolumeError::new(format!(
                "dimensions {:?} need {} values but the data has {}",
                geometry.dims,
                geometry.voxel_count(),
                data.len()
            )));
        }
        let stats = ValueStats::of(&data);
        Ok(Volume {
            geometry,
            data,
            stats,
            macrocells: std::sync::OnceLock::new(),
            gradients: std::sync::OnceLock::new(),
        })
    }

    /// The grid points' gradients ([`grid::GridView::point_gradients`]), built once; None
    /// when they would take more than [`GRADIENT_BYTES_LIMIT`].
    pub fn point_gradients(&self) -> Option<&[glam::Vec4]> {
        self.gradients
            .get_or_init(|| {
                (self.geometry.voxel_count() * std::mem::size_of::<glam::Vec4>()
                    <= GRADIENT_BYTES_LIMIT)
                    .then(|| crate::with_grid!(self, g => g.point_gradients()))
            })
            .as_deref()
    }

    /// Whether [`Volume::point_gradients`] has been asked for (and so built, when within
    /// the limit): a frame without shading or gradient opacity must not build it.
    pub fn gradients_built(&self) -> bool {
        self.gradients.get().is_some()
    }

    /// The volume's min/max macrocells (built once, on first use).
    pub fn macrocells(&self) -> &macrocells::Macrocells {
        self.macrocells
            .get_or_init(|| crate::with_grid!(self, g => macrocells::Macrocells::build(&g)))
    }

    /// Builds the macrocells `edge` voxels wide instead of [`macrocells::SIZE`] (`volbatch
    /// bench` measures other edges).
    pub fn rebuild_macrocells(&mut self, edge: usize) {
        let cells = crate::with_grid!(self, g => macrocells::Macrocells::build_with_edge(&g, edge));
        self.macrocells = std::sync::OnceLock::from(cells);
    }

    /// The finite value range, or (0, 0) when no voxel is finite.
    pub fn value_range(&self) -> (f64, f64) {
        self.stats.range.unwrap_or((0.0, 0.0))
    }
}

/// A volume that cannot be built as asked.
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeError {
    pub message: String,
}

impl VolumeError {
    pub fn new(message: String) -> Self {
        VolumeError { message }
    }
}

impl fmt::Display for VolumeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for VolumeError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_index_round_trip_with_rotation() {
        let mut g = Geometry::new(
            [4, 5, 6],
            DVec3::new(1.0, -2.0, 3.0),
            DVec3::new(0.5, 2.0, 1.5),
        );
        // 90 degrees about z: i -> +y, j -> -x.
        g.direction = DMat3::from_cols(DVec3::Y, -DVec3::X, DVec3::Z);
        g.validate().unwrap();
        let w = g
            .world_from_index()
            .transform_point3(DVec3::new(1.0, 1.0, 2.0));
        assert!((w - DVec3::new(1.0 - 2.0, -2.0 + 0.5, 3.0 + 3.0)).length() < 1e-12);
        let back = g.index_from_world().transform_point3(w);
        assert!((back - DVec3::new(1.0, 1.0, 2.0)).length() < 1e-12);
    }

    #[test]
    fn rejects_mismatched_data_and_bad_geometry() {
        let g = Geometry::new([2, 2, 2], DVec3::ZERO, DVec3::ONE);
        assert!(Volume::new(g.clone(), VoxelData::U8(vec![0; 7])).is_err());
        let mut bad = g.clone();
        bad.spacing.y = 0.0;
        assert!(Volume::new(bad, VoxelData::U8(vec![0; 8])).is_err());
        let mut skew = g;
        skew.direction.x_axis = DVec3::new(1.0, 0.5, 0.0);
        assert!(skew.validate().is_err());
    }

    #[test]
    fn stats_skip_non_finite_values() {
        let data = VoxelData::F32(vec![
            1.0,
            f32::NAN,
            -3.0,
            f32::INFINITY,
            2.0,
            0.0,
            0.5,
            0.25,
        ]);
        let s = ValueStats::of(&data);
        assert_eq!(s.range, Some((-3.0, 2.0)));
        assert_eq!((s.nan_count, s.inf_count), (1, 1));
        assert_eq!(ValueStats::of(&VoxelData::F64(vec![f64::NAN])).range, None);
    }

    #[test]
    fn f32_stats_are_the_generic_scans() {
        // The f32 scan (vector lanes plus a tail) against the f64 one, on lengths around
        // the lane count, with NaN, both infinities, negative zero and all-non-finite data.
        let value = |n: usize| match (n * 7919) % 97 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            2 => f32::NEG_INFINITY,
            3 => -0.0,
            r => (r as f32 - 48.0) * 1.5e-3,
        };
        for len in [0, 1, 7, 8, 9, 16, 23, 100, 1000, 4099] {
            for offset in [0, 5] {
                let v: Vec<f32> = (offset..offset + len).map(value).collect();
                let wide = VoxelData::F64(v.iter().map(|&x| x as f64).collect());
                let got = ValueStats::of(&VoxelData::F32(v));
                assert_eq!(got, ValueStats::of(&wide), "length {len}");
            }
        }
        let none: Vec<f32> = [f32::NAN, f32::INFINITY].repeat(9);
        let none = ValueStats::of(&VoxelData::F32(none));
        assert_eq!((none.range, none.nan_count, none.inf_count), (None, 9, 9));
    }

    #[test]
    fn stats_over_blocks_are_the_same_on_any_thread_count() {
        // Three blocks of the parallel scan and a tail, the extremes and the non-finite
        // values in different blocks.
        let n = (1 << 23) + 12345;
        let mut v: Vec<f32> = (0..n).map(|i| ((i * 7919) % 1000) as f32 * 1e-3).collect();
        v[(1 << 22) + 5] = f32::NAN;
        v[3] = f32::INFINITY;
        v[(1 << 23) + 100] = -7.0;
        v[(1 << 22) - 1] = 9.0;
        let data = VoxelData::F32(v);
        let on = |threads| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| ValueStats::of(&data))
        };
        let one = on(1);
        assert_eq!(one, on(2));
        assert_eq!(one.range, Some((-7.0, 9.0)));
        assert_eq!((one.nan_count, one.inf_count), (1, 1));
    }

    #[test]
    fn u8_volumes_stay_u8() {
        let v = Volume::new(
            Geometry::new([2, 1, 1], DVec3::ZERO, DVec3::ONE),
            VoxelData::U8(vec![3, 250]),
        )
        .unwrap();
        assert_eq!(v.data.scalar_type(), ScalarType::U8);
        assert_eq!(v.data.size_bytes(), 2);
        assert_eq!(v.value_range(), (3.0, 250.0));
    }

    /// Frames in flight that all ask for the gradients on a pool of more threads than
    /// cores: a rayon loop inside the `OnceLock` deadlocked here within a few rounds (a
    /// waiting thread took another frame, which waited on its own build).
    #[test]
    fn gradients_asked_for_by_many_parallel_frames_are_built_once_without_deadlock() {
        use rayon::prelude::*;
        let (done, finished) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(6)
                .build()
                .unwrap();
            let [nx, ny, nz] = [64, 64, 48];
            for _ in 0..300 {
                let g = Geometry::new([nx, ny, nz], DVec3::ZERO, DVec3::ONE);
                let values = (0..nx * ny * nz).map(|i| i as f32).collect();
                let v = Volume::new(g, VoxelData::F32(values)).unwrap();
                let built = pool.install(|| {
                    (0..64)
                        .into_par_iter()
                        .map(|_| v.point_gradients().map(|p| (p.as_ptr() as usize, p.len())))
                        .collect::<Vec<_>>()
                });
                let one = built[0].filter(|&(_, n)| n == nx * ny * nz);
                let same = one.is_some() && built.iter().all(|b| *b == one);
                done.send(same).unwrap();
            }
        });
        for _ in 0..300 {
            let same = finished.recv_timeout(std::time::Duration::from_secs(60));
            assert_eq!(
                same,
                Ok(true),
                "the frames deadlocked or saw different gradients"
            );
        }
    }
}
