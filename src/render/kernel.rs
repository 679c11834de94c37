//! Eight emission-absorption segments at once along a ray through a grid of f32 or 8- or
//! 16-bit integers classified by a [`ClassTable`], with AVX2: trilinear values
//! (`volume/grid/avx2.rs`), the table's colour and step opacity, optionally the stored
//! gradients and Phong shading (`shade/avx2.rs`), and [`Segment::absorbing`] (or, for a
//! segment shorter than the step or a bin without step opacity, [`Segment::new`] of the
//! table's extinction), per lane the same IEEE operations as the scalar path (so frames do
//! not depend on the CPU). Lanes the table does not cover (exact bins and sub-bins, values
//! outside it) are left to the scalar path.

//!
//! [`applies`] is the one rule for which frames take it.

use crate::render::integrate::Segment;
use crate::render::settings::{Blend, Integrator, Interpolation, OpticalModel, Order};
use crate::render::shade::RayShading;
use crate::render::RenderSpec;
use crate::simd::{lanes_in, LANES};
use crate::transfer::{
    refine, ClassTable, TransferFunction, VisibleRanges, CLASS_TABLE_BINS, FINE_BINS,
};
use crate::volume::grid::avx2::{self, each3, lane_layout, lane_type, LaneGrid};
use crate::volume::{VolumeSource, GRADIENT_BYTES_LIMIT};
use glam::{DVec3, Mat3, Vec4};
use std::fmt;

/// Why a frame's samples take the scalar path instead of the vector kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScalarReason {
    /// The AVX2 paths do not run in this process ([`crate::simd::scalar_reason`]).
    Simd(&'static str),
    /// `compat = "vtk"` renders with its own caster.
    VtkEngine,
    Model(OpticalModel),
    Blend(Blend),
    BackToFront,
    Integrator(Integrator),
    ScalarClip,
    /// The transfer function has no value-only classification table (gradient opacity,
    /// Levoy contours, or nodes that span no value range).
    NoClassTable,
    Interpolation(Interpolation),
    Analytic,
    Sparse,
    /// The volume is read by bricks from its file ([`crate::volume::paged`]).
    Paged,
    /// The grid's voxel type or size has no lanes.
    Grid,
    /// Shading needs gradients stored with the values, and the volume's would exceed
    /// [`GRADIENT_BYTES_LIMIT`].
    GradientsNotStored,
}

impl fmt::Display for ScalarReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = |v: &dyn fmt::Debug| format!("{v:?}").to_lowercase();
        match self {
            ScalarReason::Simd(why) => write!(f, "{why}"),
            ScalarReason::VtkEngine => write!(f, "compat = \"vtk\" casts with its own code"),
            ScalarReason::Model(m) => {
                write!(f, "the kernel holds emission-absorption, not {}", name(m))
            }
            ScalarReason::Blend(b) => write!(f, "the kernel composites, blend = {}", name(b)),
            ScalarReason::BackToFront => write!(f, "the kernel composites front to back"),
            ScalarReason::Integrator(i) => write!(
                f,
                "integrator = \"{}\" (the kernel takes \"exact\" and \"riemann\")",
                i.name()
            ),
            ScalarReason::ScalarClip => write!(f, "scalar clipping weighs every sample"),
            ScalarReason::NoClassTable => write!(
                f,
                "the transfer function has no value-only table (gradient opacity or Levoy contours)"
            ),
            ScalarReason::Interpolation(i) => {
                write!(f, "interpolation = \"{}\" (the kernel is trilinear)", name(i))
            }
            ScalarReason::Analytic => write!(f, "an analytic field has no grid"),
            ScalarReason::Sparse => write!(f, "sparse volumes take the scalar sampler"),
            ScalarReason::Paged => write!(f, "volumes read by bricks take the scalar sampler"),
            ScalarReason::Grid => write!(
                f,
                "the grid's voxel type or size has no lanes (f32, 8- and 16-bit integers, under 2^31 points)"
            ),
            ScalarReason::GradientsNotStored => write!(
                f,
                "shading needs stored gradients, which this volume would make larger than the limit"
            ),
        }
    }
}

/// Whether a frame takes the vector kernel: a front-to-back emission-absorption composite
/// (unshaded or shaded, unlit by scattering, unclipped by scalar range) by a fixed-step
/// integrator, classified by a value-only table, of a trilinear grid of f32 or 8- or
/// 16-bit integers (with its gradients stored when shaded), on a CPU with AVX2. `clipped`:
/// the frame's scalar clipping removes values the data has; `has_table`: the frame's
/// classification table exists.
pub fn applies(
    spec: &RenderSpec,
    volume: &VolumeSource,
    transfer: &TransferFunction,
    clipped: bool,
    has_table: bool,
) -> Result<(), ScalarReason> {
    let s = &spec.settings;
    if let Some(why) = crate::simd::scalar_reason() {
        return Err(ScalarReason::Simd(why));
    }
    if s.model != OpticalModel::EmissionAbsorption {
        return Err(ScalarReason::Model(s.model));
    }
    if s.blend != Blend::Composite {
        return Err(ScalarReason::Blend(s.blend));
    }
    if s.order != Order::FrontToBack {
        return Err(ScalarReason::BackToFront);
    }
    if !matches!(s.integrator, Integrator::Exact | Integrator::Riemann) {
        return Err(ScalarReason::Integrator(s.integrator));
    }
    if clipped {
        return Err(ScalarReason::ScalarClip);
    }
    if transfer.needs_gradient() || !has_table {
        return Err(ScalarReason::NoClassTable);
    }
    let v = match volume {
        VolumeSource::Analytic { .. } => return Err(ScalarReason::Analytic),
        VolumeSource::Sparse(_) => return Err(ScalarReason::Sparse),
        VolumeSource::Paged(_) => return Err(ScalarReason::Paged),
        VolumeSource::Grid(_) if s.interpolation != Interpolation::Trilinear => {
            return Err(ScalarReason::Interpolation(s.interpolation))
        }
        VolumeSource::Grid(v) => v,
    };
    if !(lane_type(v.data.scalar_type()) && lane_layout(v.geometry.dims)) {
        return Err(ScalarReason::Grid);
    }
    let gradient_bytes = v.geometry.voxel_count() * std::mem::size_of::<Vec4>();
    if spec.shading.is_some() && gradient_bytes > GRADIENT_BYTES_LIMIT {
        return Err(ScalarReason::GradientsNotStored);
    }
    Ok(())
}

/// A frame's grid and class table, for blocks of a ray's segments of the nominal `step`.
pub struct TableLanes<'a> {
    grid: LaneGrid<'a>,
    /// The table's first value, bins per value unit and, per bin, colour and step opacity
    /// at its start, then their change over the bin; the opacity is NaN where the table
    /// evaluates the bin exactly (unless it is transparent: then all is 0) or has no
    /// opacity for it.
    lo: f64,
    per_bin: f64,
    /// Per bin, then per sub-bin of the refined bins (the table's layout).
    rows: Vec<Row>,
    /// Per bin: where its sub-bins start in `rows` (0: not refined).
    refined: Vec<u32>,
    /// Per bin: extinction at its start and its change (0 where the row is empty), which
    /// decide which samples shading sees.
    sigma: Vec<[f32; 2]>,
    step: f64,
    /// For shaded frames: the gradient (and value) at each grid point, and the map of
    /// index-space gradients to world space.
    gradients: Option<(&'a [Vec4], Mat3)>,
}

/// One bin's channels, for one aligned load of each half.
#[derive(Clone, Copy)]
#[repr(C, align(32))]
struct Row([f32; 8]);

/// The sum of the trilinear values of `grid` at the index positions `o + d t` for
/// `t = t0, t0 + step, ...` below `t1`, eight at a time as the kernel takes them, and how
/// many were taken (blocks [`avx2::values`] leaves to the scalar path count as zeros): the
/// bench's sampling ceiling, the whole loop compiled for AVX2 with the sum in a register.
/// None on a CPU without AVX2.
pub fn ray_sum(
    grid: &LaneGrid,
    o: DVec3,
    d: DVec3,
    (t0, t1): (f64, f64),
    step: f64,
) -> Option<(f32, u64)> {
    if !crate::simd::avx2() {
        return None;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: AVX2 is available.
    unsafe {
        Some(ray_sum_avx2(grid, o, d, (t0, t1), step))
    }
    #[cfg(not(target_arch = "x86_64"))]
    unreachable!("no AVX2 here")
}

/// [`ray_sum`] on an AVX2 CPU.
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn ray_sum_avx2(
    grid: &LaneGrid,
    o: DVec3,
    d: DVec3,
    interval: (f64, f64),
    step: f64,
) -> (f32, u64) {
    // SAFETY: AVX2; the grid is a LaneGrid's.
    avx2::with_grid!(grid, g => unsafe { ray_sum_of(g, o, d, interval, step) })
}

/// [`ray_sum`] on `g`, one copy per voxel type as [`TableLanes::block`]'s kernel.
///
/// # Safety
/// The CPU has AVX2 and `g` is a [`LaneGrid`]'s.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn ray_sum_of<T: crate::volume::Voxel>(
    g: &crate::volume::grid::GridView<T>,
    o: DVec3,
    d: DVec3,
    (t0, t1): (f64, f64),
    step: f64,
) -> (f32, u64) {
    use std::arch::x86_64::*;
    let mut sum = _mm256_setzero_ps();
    let (mut t, mut count) = (t0, 0u64);
    while t < t1 {
        let mut ts = [0.0; LANES];
        for (j, x) in ts.iter_mut().enumerate() {
            *x = t + step * j as f64;
        }
        // SAFETY: the caller's contract.
        let cells = unsafe { avx2::cells(g, o, d, &ts) };
        if let Some(v) = unsafe { avx2::values(g, &cells) } {
            sum = _mm256_add_ps(sum, v);
        }
        t += step * LANES as f64;
        count += LANES as u64;
    }
    let mut lanes = [0.0f32; LANES];
    // SAFETY: 8 f32.
    unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), sum) };
    (lanes.iter().sum(), count)
}

impl<'a> TableLanes<'a> {
    /// None where the AVX2 paths do not run (or `gradients` are not one per grid point). Shaded
    /// blocks need the `gradients` of [`crate::volume::grid::GridView::point_gradients`]
    /// and their map to world space.
    pub fn new(
        grid: LaneGrid<'a>,
        table: &ClassTable,
        step: f64,
        gradients: Option<(&'a [Vec4], Mat3)>,
    ) -> Option<Self> {
        if gradients.is_some_and(|(g, _)| g.len() != grid.points()) {
            return None;
        }
        let (transfer, lo, per_bin, bins, refined) = table.parts();
        // Each row's bin positions: a bin's, or a sub-bin's of it.
        let mut spans: Vec<(f64, f64)> = (0..CLASS_TABLE_BINS)
            .map(|i| (i as f64, i as f64 + 1.0))
            .collect();
        spans.resize(bins.len(), (0.0, 0.0));
        let fine = 1.0 / FINE_BINS as f64;
        for (i, &at) in refined.iter().enumerate().filter(|(_, &at)| at != 0) {
            for k in 0..FINE_BINS {
                let u = i as f64 + k as f64 * fine;
                spans[at as usize + k] = (u, u + fine);
            }
        }
        // An exact bin where the transfer function is transparent (with a hundredth of a
        // bin to spare on each side) gives empty segments, which compositing skips: no need
        // to evaluate it (values at a node, such as the zeros around a CT scan, are common).
        let visible = VisibleRanges::of(transfer, None);
        let at = |u: f64| (lo + u / per_bin) as f32;
        let transparent = |r: usize| {
            let (a, b) = spans[r];
            let margin = 0.01 * (b - a);
            let bin = (at(a - margin), at(b + margin));
            visible.as_ref().is_some_and(|v| !v.intersects(bin))
        };
        let (rows, sigma): (Vec<Row>, Vec<[f32; 2]>) = bins
            .iter()
            .enumerate()
            .map(|(i, b)| match b[7].is_nan() {
                false => (
                    Row([b[0], b[1], b[2], b[8], b[4], b[5], b[6], b[9]]),
                    [b[3], b[7]],
                ),
                true if transparent(i) => (Row([0.0; 8]), [0.0; 2]),
                true => (Row([f32::NAN; 8]), [f32::NAN; 2]),
            })
            .unzip();
        // Every bin has its row (the kernel reads a clamped bin's row unchecked).
        assert!(rows.len() >= CLASS_TABLE_BINS);
        crate::simd::avx2().then_some(TableLanes {
            grid,
            lo,
            per_bin,
            rows,
            refined: refined.to_vec(),
            sigma,
            step,
            gradients,
        })
    }

    /// The segment length whose opacity the rows hold (the frame's step).
    pub fn step(&self) -> f64 {
        self.step
    }

    /// The segments of the samples at the ray distances `ts` (index position `o + d t`),
    /// `dts` long, of the emission-absorption model with the opacity of [`Self::step`]
    /// tabulated, into `out`: the lanes it returns (bit j for lane j); the others are for
    /// the scalar path. With `shade`, each sample of positive extinction is shaded as the
    /// scalar path shades it, by that ray shading of a ray whose origin and direction in
    /// world space follow (without gradients, [`Self::new`], every lane is left).
    #[inline(always)]
    pub fn block(
        &self,
        o: DVec3,
        d: DVec3,
        ts: &[f64; LANES],
        dts: &[f64; LANES],
        shade: Option<(&RayShading, DVec3, DVec3)>,
        out: &mut [Segment; LANES],
    ) -> u32 {
        // Shading needs the stored gradients: without them every lane is left.
        if shade.is_some() && self.gradients.is_none() {
            return 0;
        }
        #[cfg(target_arch = "x86_64")]
        {
            // SAFETY: `new` checked AVX2; the grid is a LaneGrid's.
            avx2::with_grid!(&self.grid, g => unsafe { self.kernel(g, o, d, ts, dts, shade, out) })
        }
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("no TableLanes without AVX2")
    }

    /// [`Self::block`] on `g`, the frame's grid: one copy per voxel type, with the
    /// trilinear read compiled into it.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn kernel<T: crate::volume::Voxel>(
        &self,
        g: &crate::volume::grid::GridView<T>,
        o: DVec3,
        d: DVec3,
        ts: &[f64; LANES],
        dts: &[f64; LANES],
        shader: Option<(&RayShading, DVec3, DVec3)>,
        out: &mut [Segment; LANES],
    ) -> u32 {
        use std::arch::x86_64::*;
        // SAFETY: the caller's contract: AVX2, and `g` is a LaneGrid's.
        let cells = unsafe { avx2::cells(g, o, d, ts) };
        let Some(v) = (unsafe { avx2::values(g, &cells) }) else {
            return 0;
        };
        let (lo, per_bin) = (self.lo, self.per_bin);
        // Per half of the lanes (f64): the bin position u = (v - lo) per_bin, whether it is
        // in the table (false for NaN), its bin (clamped so that every lane reads a bin) and
        // the fraction (u - bin) as f32; and whether the length is the step's
        // (`tabulates`: |dt - step| <= 1e-9 step). `inside` also needs a length > 0: past a
        // ray's end the padding lanes (length 0) are not segments, and without this they
        // would be most of the lanes left to `with_extinction` (one call per ray's end).
        let half = |v: __m128, dt: __m256d| {
            let u = _mm256_mul_pd(
                _mm256_sub_pd(_mm256_cvtps_pd(v), _mm256_set1_pd(lo)),
                _mm256_set1_pd(per_bin),
            );
            let bins_f = _mm256_set1_pd(CLASS_TABLE_BINS as f64);
            let inside = _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_GE_OQ>(u, _mm256_setzero_pd()),
                _mm256_cmp_pd::<_CMP_LT_OQ>(u, bins_f),
            );
            let clamped = _mm256_min_pd(
                _mm256_max_pd(u, _mm256_setzero_pd()),
                _mm256_set1_pd(CLASS_TABLE_BINS as f64 - 1.0),
            );
            let bin = _mm256_cvttpd_epi32(clamped);
            let f = _mm256_cvtpd_ps(_mm256_sub_pd(u, _mm256_cvtepi32_pd(bin)));
            let off = _mm256_andnot_pd(
                _mm256_set1_pd(-0.0),
                _mm256_sub_pd(dt, _mm256_set1_pd(self.step)),
            );
            let full = _mm256_cmp_pd::<_CMP_LE_OQ>(off, _mm256_set1_pd(1e-9 * self.step));
            let long = _mm256_cmp_pd::<_CMP_GT_OQ>(dt, _mm256_setzero_pd());
            (
                _mm256_movemask_pd(_mm256_and_pd(inside, long)) as u32,
                _mm256_movemask_pd(_mm256_and_pd(inside, full)) as u32,
                bin,
                f,
                u,
            )
        };
        // SAFETY: `dts` holds 8 f64.
        let (dt_lo, dt_hi) = unsafe {
            (
                _mm256_loadu_pd(dts.as_ptr()),
                _mm256_loadu_pd(dts.as_ptr().add(4)),
            )
        };
        let (in_lo, m_lo, bin_lo, f_lo, u_lo) = half(_mm256_castps256_ps128(v), dt_lo);
        let (in_hi, m_hi, bin_hi, f_hi, u_hi) = half(_mm256_extractf128_ps::<1>(v), dt_hi);
        let mut bins = [0i32; LANES];
        let mut fs = [0.0f32; LANES];
        let mut us = [0.0f64; LANES];
        // SAFETY: 4 i32, 4 f32 and 4 f64 per half.
        unsafe {
            _mm_storeu_si128(bins.as_mut_ptr().cast(), bin_lo);
            _mm_storeu_si128(bins.as_mut_ptr().add(4).cast(), bin_hi);
            _mm_storeu_ps(fs.as_mut_ptr(), f_lo);
            _mm_storeu_ps(fs.as_mut_ptr().add(4), f_hi);
            _mm256_storeu_pd(us.as_mut_ptr(), u_lo);
            _mm256_storeu_pd(us.as_mut_ptr().add(4), u_hi);
        }
        let mut done = m_hi << 4 | m_lo;
        // Per lane, the four channels (colour, step opacity) of its bin: start + change f,
        // one vector per channel across the lanes (each lane's row is one aligned load,
        // then an 8x8 transpose); where the bin is exact and refined, of its sub-bin
        // (`refine`, as the scalar path finds it). A lane of the step's length with an
        // opacity >= 0 takes it (`tabulated`). Of the others, those whose row has an
        // extinction (a segment shorter than the step, as each ray's last; no opacity
        // tabulated) take [`Segment::new`] of it, as the scalar path does; exact rows
        // (NaN) are left. `rows` holds the row of each lane's bin or sub-bin.
        let mut rows = [0usize; LANES];
        for (row, &b) in rows.iter_mut().zip(&bins) {
            *row = b as usize;
        }
        // SAFETY: a Row is 8 f32, aligned to 32 bytes; a bin is clamped to the table's
        // bins, each of which has a row (`new`).
        let load =
            |j: usize| unsafe { _mm256_load_ps(self.rows.get_unchecked(rows[j]).0.as_ptr()) };
        let ch = transpose8([
            load(0),
            load(1),
            load(2),
            load(3),
            load(4),
            load(5),
            load(6),
            load(7),
        ]);
        let f = _mm256_set_m128(f_hi, f_lo);
        let lerp = |c: usize| _mm256_add_ps(ch[c], _mm256_mul_ps(ch[c + 4], f));
        let [mut r, mut g, mut b, mut alpha] = [lerp(0), lerp(1), lerp(2), lerp(3)];
        let zero = _mm256_setzero_ps();
        let exact = !(_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(alpha, zero)) as u32) & 0xff;
        if exact != 0 {
            let mut x = [[0.0f32; LANES]; 4];
            for (a, v) in x.iter_mut().zip([r, g, b, alpha]) {
                // SAFETY: 8 f32.
                unsafe { _mm256_storeu_ps(a.as_mut_ptr(), v) };
            }
            done &= !self.refine_lanes(exact, &mut x, &mut rows, &mut fs, &us);
            // SAFETY: 8 f32 each.
            [r, g, b, alpha] = unsafe {
                [
                    _mm256_loadu_ps(x[0].as_ptr()),
                    _mm256_loadu_ps(x[1].as_ptr()),
                    _mm256_loadu_ps(x[2].as_ptr()),
                    _mm256_loadu_ps(x[3].as_ptr()),
                ]
            };
        }
        let tabulated = done;
        let rest = (in_hi << 4 | in_lo) & !tabulated;
        if rest != 0 {
            done |= self.with_extinction(rest, &rows);
        }
        if let (Some((shading, wo, wd)), Some((points, m))) = (shader, self.gradients) {
            // The scalar path shades where the extinction is positive, with the gradient
            // taken there only: the points' trilinear gradient mapped to world space
            // (`Mat3 * Vec3`: (x_axis g.x + y_axis g.y) + z_axis g.z), at the world position.
            let mut lit = 0u32;
            for j in lanes_in(done) {
                let [s0, ds] = self.sigma[rows[j]];
                if s0 + ds * fs[j] > 0.0 {
                    lit |= 1 << j;
                }
            }
            if lit != 0 {
                // SAFETY: AVX2; the cells are the grid's and the points one per grid point.
                let [gx, gy, gz, _] = unsafe { avx2::point_values(points, &cells, lit) };
                // Channel c from row c of the map: x_axis[c] g.x + y_axis[c] g.y, + z_axis[c] g.z.
                let gradient = each3([m.row(0), m.row(1), m.row(2)], |r| {
                    let xy = _mm256_add_ps(
                        _mm256_mul_ps(_mm256_set1_ps(r.x), gx),
                        _mm256_mul_ps(_mm256_set1_ps(r.y), gy),
                    );
                    _mm256_add_ps(xy, _mm256_mul_ps(_mm256_set1_ps(r.z), gz))
                });
                // SAFETY: AVX2.
                let x = unsafe { avx2::positions(wo, wd, ts) };
                // Every lane is shaded (in registers); only the lit ones are kept.
                // SAFETY: AVX2.
                let [sr, sg, sb] = unsafe { shading.shade_lanes([r, g, b], gradient, x) };
                let bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
                let keep = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
                    _mm256_and_si256(_mm256_set1_epi32(lit as i32), bit),
                    bit,
                ));
                r = _mm256_blendv_ps(r, sr, keep);
                g = _mm256_blendv_ps(g, sg, keep);
                b = _mm256_blendv_ps(b, sb, keep);
            }
        }
        // The segments of every lane (the tabulated ones are kept; the others are written
        // again below or by the scalar path, or are not used): `visible` (a colour with a
        // non-finite channel is black, else max(c, 0)), then radiance c alpha and
        // transmittance 1 - alpha, in f64.
        let inf = _mm256_set1_ps(f32::INFINITY);
        let finite =
            |v: __m256| _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_andnot_ps(_mm256_set1_ps(-0.0), v), inf);
        let visible = _mm256_and_ps(finite(r), _mm256_and_ps(finite(g), finite(b)));
        let [vr, vg, vb] = each3([r, g, b], |c| {
            _mm256_and_ps(_mm256_max_ps(c, zero), visible)
        });
        let half = |lo: bool| {
            let pick = |v: __m256| {
                _mm256_cvtps_pd(if lo {
                    _mm256_castps256_ps128(v)
                } else {
                    _mm256_extractf128_ps::<1>(v)
                })
            };
            let a = pick(alpha);
            let [rr, rg, rb] = each3([vr, vg, vb], |c| _mm256_mul_pd(pick(c), a));
            let t = _mm256_sub_pd(_mm256_set1_pd(1.0), a);
            // A 4x4 transpose: lane j's (r, g, b, transmittance).
            let (rg02, rg13) = (_mm256_unpacklo_pd(rr, rg), _mm256_unpackhi_pd(rr, rg));
            let (bt02, bt13) = (_mm256_unpacklo_pd(rb, t), _mm256_unpackhi_pd(rb, t));
            [
                _mm256_permute2f128_pd::<0x20>(rg02, bt02),
                _mm256_permute2f128_pd::<0x20>(rg13, bt13),
                _mm256_permute2f128_pd::<0x31>(rg02, bt02),
                _mm256_permute2f128_pd::<0x31>(rg13, bt13),
            ]
        };
        let (lo, hi) = (half(true), half(false));
        for (j, segment) in lo.into_iter().chain(hi).enumerate() {
            // One store of the whole segment, which the compositing loop loads whole (a
            // load over several smaller stores would wait for them to reach the cache).
            // SAFETY: a Segment is four f64 (`Segment::as_mut_f64s`).
            unsafe { _mm256_storeu_pd(out[j].as_mut_f64s().as_mut_ptr(), segment) };
        }
        if done != tabulated {
            let mut color = [[0.0f32; LANES]; 3];
            for (c, v) in color.iter_mut().zip([r, g, b]) {
                // SAFETY: 8 f32.
                unsafe { _mm256_storeu_ps(c.as_mut_ptr(), v) };
            }
            self.extinction_segments(done & !tabulated, &color, &rows, &fs, dts, out);
        }
        done
    }

    /// Of the lanes `rest`, those whose row has an extinction (not NaN).
    #[cold]
    #[inline(never)]
    fn with_extinction(&self, rest: u32, rows: &[usize; LANES]) -> u32 {
        lanes_in(rest)
            .filter(|&j| !self.sigma[rows[j]][1].is_nan())
            .fold(0, |m, j| m | 1 << j)
    }

    /// The lanes `lanes` (bit j for lane j) of an exact bin refined to their sub-bin's row
    /// (`refine`, as the scalar path finds it): their channels `x` (r, g, b, step opacity
    /// per lane) from that row at the new fraction, and `rows` and `fs` updated; returns
    /// those whose sub-bin has no step opacity either.
    #[cold]
    #[inline(never)]
    fn refine_lanes(
        &self,
        lanes: u32,
        x: &mut [[f32; LANES]; 4],
        rows: &mut [usize; LANES],
        fs: &mut [f32; LANES],
        us: &[f64; LANES],
    ) -> u32 {
        let mut none = 0;
        for j in lanes_in(lanes) {
            let (row, f) = refine(&self.refined, rows[j], us[j]);
            let at = &self.rows[row].0;
            for (c, x) in x.iter_mut().enumerate() {
                x[j] = at[c] + at[c + 4] * f;
            }
            (rows[j], fs[j]) = (row, f);
            if !(x[3][j] >= 0.0) {
                none |= 1 << j;
            }
        }
        none
    }

    /// [`Segment::new`] of the lanes `lanes`: colour from `color` (shaded; one array per
    /// channel), extinction from their rows at the fractions `fs`, lengths `dts`; as the
    /// scalar path classifies them (`ClassTable::classify`: start + change f).
    #[cold]
    #[inline(never)]
    fn extinction_segments(
        &self,
        lanes: u32,
        color: &[[f32; LANES]; 3],
        rows: &[usize; LANES],
        fs: &[f32; LANES],
        dts: &[f64; LANES],
        out: &mut [Segment; LANES],
    ) {
        for j in lanes_in(lanes) {
            let [s0, ds] = self.sigma[rows[j]];
            out[j] = Segment::new(
                OpticalModel::EmissionAbsorption,
                glam::Vec3::new(color[0][j], color[1][j], color[2][j]),
                s0 + ds * fs[j],
                dts[j],
            );
        }
    }
}

/// The 8x8 transpose of `m`: vector c holds channel c of each of the eight rows, in order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn transpose8(m: [std::arch::x86_64::__m256; 8]) -> [std::arch::x86_64::__m256; 8] {
    use std::arch::x86_64::*;
    // Within each 128-bit half: pairs of rows interleaved, then quads.
    let pairs = |a: __m256, b: __m256| (_mm256_unpacklo_ps(a, b), _mm256_unpackhi_ps(a, b));
    let (t0, t1) = pairs(m[0], m[1]);
    let (t2, t3) = pairs(m[2], m[3]);
    let (t4, t5) = pairs(m[4], m[5]);
    let (t6, t7) = pairs(m[6], m[7]);
    let quads = |a: __m256, b: __m256| {
        (
            _mm256_shuffle_ps::<0b01_00_01_00>(a, b),
            _mm256_shuffle_ps::<0b11_10_11_10>(a, b),
        )
    };
    // u0: channels 0 and 4 of rows 0-3; u1: 1 and 5; u2: 2 and 6; u3: 3 and 7 (u4-u7: rows 4-7).
    let (u0, u1) = quads(t0, t2);
    let (u2, u3) = quads(t1, t3);
    let (u4, u5) = quads(t4, t6);
    let (u6, u7) = quads(t5, t7);
    let (lo, hi) = (
        |a: __m256, b: __m256| _mm256_permute2f128_ps::<0x20>(a, b),
        |a: __m256, b: __m256| _mm256_permute2f128_ps::<0x31>(a, b),
    );
    [
        lo(u0, u4),
        lo(u1, u5),
        lo(u2, u6),
        lo(u3, u7),
        hi(u0, u4),
        hi(u1, u5),
        hi(u2, u6),
        hi(u3, u7),
    ]
}

/// The scalar path's segment `dt` long at value `v` (the table's opacity of `step` long
/// segments), as `RaySource::at` and `segment_for` make it.
#[cfg(test)]
fn scalar_segment(table: &ClassTable, v: f32, dt: f64, step: f64) -> Segment {
    let (color, sigma_t, step_opacity) = table.classify(v);
    let sample = crate::render::integrate::Sample {
        color,
        sigma_t,
        value: v,
        step_opacity,
        source_error: 0.0,
    };
    crate::render::integrate::segment_for(OpticalModel::EmissionAbsorption, sample, dt, Some(step))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::{Opacity, Piecewise, TransferFunction};
    use crate::volume::grid::{Field, GridView, Trilinear};

    /// A ray's block: origin and direction in index space, distances and lengths.
    type RayBlock = (DVec3, DVec3, [f64; LANES], [f64; LANES]);

    /// Each lane of `blocks` through the grid `data` of `dims`, classified by `tf` with the
    /// opacity of a `step` long segment: its value and whether the kernel took it. Every lane
    /// the kernel takes must be the scalar path's segment, bit for bit.
    fn kernel_lanes(
        data: &[f32],
        dims: [usize; 3],
        tf: &TransferFunction,
        step: f64,
        blocks: impl Iterator<Item = RayBlock>,
    ) -> Vec<(f32, bool)> {
        let grid = GridView::new(data, dims);
        let table = ClassTable::build(tf, Some(step)).unwrap();
        let lanes = TableLanes::new(grid.lane_grid().unwrap(), &table, step, None).unwrap();
        let field = Trilinear(grid);
        let mut out = Vec::new();
        for (o, d, ts, dts) in blocks {
            let mut segments = [Segment::EMPTY; LANES];
            let done = lanes.block(o, d, &ts, &dts, None, &mut segments);
            for (j, t) in ts.iter().enumerate() {
                let v = field.sample((o + d * *t).as_vec3());
                let taken = done & (1 << j) != 0;
                if taken {
                    assert_eq!(
                        segments[j],
                        scalar_segment(&table, v, dts[j], step),
                        "lane {j} v {v} dt {}",
                        dts[j]
                    );
                }
                out.push((v, taken));
            }
        }
        out
    }

    /// Every lane the kernel composites is the scalar path's segment, bit for bit, on rays
    /// through a grid with values outside the table, NaN voxels and short segments (which
    /// the kernel takes too, with an `exp` of the table's extinction).
    #[test]
    fn lanes_match_the_scalar_segments() {
        if !crate::simd::vector_tests_run("lanes_match_the_scalar_segments") {
            return;
        }
        let dims = [9usize, 7, 6];
        let n = dims[0] * dims[1] * dims[2];
        let data: Vec<f32> = (0..n)
            .map(|i| match i % 61 {
                0 => f32::NAN,
                5 => -3.0,
                7 => 9.0,
                _ => (i as f32 * 0.37).sin() * 0.45 + 0.5,
            })
            .collect();
        let tf = TransferFunction::new(
            Piecewise::new(&[
                (0.0, [0.1, 0.2, 0.9]),
                (0.4, [1.0, 0.3, 0.0]),
                (1.0, [0.9, 0.9, 0.9]),
            ])
            .unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(&[(0.0, [0.0]), (0.3, [0.0]), (0.31, [0.6]), (1.0, [0.2])])
                    .unwrap(),
                unit_distance: 0.5,
            },
        );
        let step = 0.37;
        let blocks = (0..40).map(|r| {
            let o = DVec3::new(-1.0 + 0.3 * r as f64, 0.2 * r as f64 % 7.0, -0.5);
            let d = DVec3::new(0.6, 0.33 - 0.01 * r as f64, 0.7).normalize();
            let ts = std::array::from_fn(|j| 0.5 + step * j as f64 + 0.01 * r as f64);
            let dts = std::array::from_fn(|j| if j == 3 { 0.5 * step } else { step });
            (o, d, ts, dts)
        });
        let lanes = kernel_lanes(&data, dims, &tf, step, blocks);
        let checked = lanes.iter().filter(|(_, taken)| *taken).count();
        let left = lanes.len() - checked;
        // Lane 3 of each block is the short one.
        let short = lanes.iter().skip(3).step_by(LANES);
        let short_taken = short.filter(|(_, taken)| *taken).count();
        // Most lanes are in interpolated bins or sub-bins, short or not; NaN values, values
        // outside the table and the exact sub-bins at the ramp's nodes are left.
        assert!(
            checked > 200 && left >= 40 && short_taken >= 20,
            "{checked} checked, {left} left, {short_taken} of 40 short lanes taken"
        );
    }

    /// Lanes in the sub-bins of a steep opacity ramp are the kernel's (not the scalar
    /// path's), and the scalar path's segments bit for bit.
    #[test]
    fn refined_bins_are_the_kernels() {
        if !crate::simd::vector_tests_run("refined_bins_are_the_kernels") {
            return;
        }
        // Values across the ramp 0.84..0.86 along x, a little different per row.
        let dims = [64usize, 3, 3];
        let data: Vec<f32> = (0..dims.iter().product::<usize>())
            .map(|i| 0.835 + 0.03 * (i % 64) as f32 / 63.0 + 1e-4 * (i / 64) as f32)
            .collect();
        let tf = crate::transfer::steep_ramp(0.5);
        let step = 0.37;
        let blocks = (0..40).flat_map(|r| {
            let o = DVec3::new(0.1, 0.2 + 0.04 * r as f64, 1.0 + 0.02 * r as f64);
            (0..20).map(move |b| {
                let ts = std::array::from_fn(|j| step * (8 * b + j) as f64 + 0.013 * r as f64);
                (o, DVec3::X, ts, [step; LANES])
            })
        });
        let lanes = kernel_lanes(&data, dims, &tf, step, blocks);
        let ramp: Vec<bool> = lanes
            .iter()
            .filter(|(v, _)| *v > 0.8405 && *v < 0.8595)
            .map(|(_, taken)| *taken)
            .collect();
        let taken = ramp.iter().filter(|t| **t).count();
        assert!(
            ramp.len() > 1000 && taken * 10 > ramp.len() * 9,
            "{taken} of {} in the ramp",
            ramp.len()
        );
    }
}
