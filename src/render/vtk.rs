//! `compat = "vtk"`: a ray caster that follows `vtkFixedPointVolumeRayCastMapper`'s
//! conventions (docs/vtk-semantics.md has what VTK computes, docs/vtk-compat.md what this
//! mode reproduces and what is left) so that frames match VTK's internal ray-cast image.
//!
//! It owns, for that mode only: the in-use image rectangle and the per-row bounds (the
//! missing rim), rays from the near to the far clipping plane in voxel coordinates, the
//! 0.01-voxel box shrink, clip planes and the sub-volume crop box, the sample lattice
//! anchored at the near plane with 15-bit fixed-point positions, the 15-bit colour and
//! opacity tables over the data range (opacity-corrected in composite mode only),
//! trilinear interpolation of table indices, VTK's integer compositing and early
//! termination, the quantised (spherically encoded) normals and the per-normal diffuse /
//! specular tables interpolated over the 8 cell corners, and MIP / MinIP on the
//! interpolated index. The planner refuses what this mode cannot mimic ([`refusal`]).
//!
//! Rows are cast in parallel; each pixel depends only on its own ray, so frames are
//! bit-identical for any thread count.

use crate::render::camera::Projection;
use crate::render::film::{Film, Pixel};
use crate::render::frame::FrameParams;
use crate::render::settings::{Blend, Interpolation, OpticalModel, Order};
use crate::render::shade::{Light, ShadingModel};
use crate::render::RenderSpec;
use crate::transfer::{Opacity, TransferFunction};
use crate::volume::{ScalarType, Volume, Voxel};
use crate::with_voxels;
use glam::{DMat4, DVec3, DVec4, Vec3};
use rayon::prelude::*;

/// `VTKKW_FP_SHIFT`, `VTKKW_FP_MASK`, `VTKKW_FP_SCALE`.
pub const FP_SHIFT: u32 = 15;
pub const FP_MASK: u32 = 0x7fff;
pub const FP_SCALE: f64 = 32767.0;
/// Compositing stops when the remaining transmittance (15 bit) drops below this.
pub const EARLY_TERMINATION: u32 = 0xff;
/// The code of the zero normal (`vtkSphericalDirectionEncoder`).
pub const ZERO_NORMAL: u16 = 255 * 256;

// ------------------------------------------------------------------------ planner check

/// What `compat = "vtk"` cannot mimic: the scene key and why.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Refusal {
    pub key: &'static str,
    pub why: &'static str,
}

/// The first thing of a job that compat mode cannot mimic, if any (the planner refuses the
/// scene with it, naming the key). `clipping_range`: the camera has one; `point_light`:
/// some light is a point light; `analytic`: the volume is a field evaluated in closed form.
pub fn refusal(
    spec: &RenderSpec,
    transfer: &TransferFunction,
    clipping_range: bool,
    point_light: bool,
    analytic: bool,
) -> Option<Refusal> {
    let no = |key, why| Some(Refusal { key, why });
    let s = &spec.settings;
    if !clipping_range {
        return no(
            "camera.clipping_range",
            "VTK anchors the samples of every ray at the near clipping plane, so set \
             camera.clipping_range = [near, far] (to the range the VTK scene uses)",
        );
    }
    if s.model != OpticalModel::EmissionAbsorption {
        return no(
            "render.model",
            "VTK's mapper has the emission-absorption model only",
        );
    }
    if s.blend == Blend::Average {
        return no(
            "render.blend = \"average\"",
            "the fixed-point mapper has no average blend",
        );
    }
    if s.interpolation == Interpolation::Tricubic {
        return no(
            "render.interpolation = \"tricubic\"",
            "VTK has nearest and trilinear only",
        );
    }
    if s.order == Order::BackToFront {
        return no(
            "render.order = \"back-to-front\"",
            "VTK composites front to back",
        );
    }
    if analytic {
        return no(
            "volume.evaluate = \"analytic\"",
            "VTK samples a grid; use evaluate = \"grid\"",
        );
    }
    match &transfer.opacity {
        Opacity::PerUnitDistance { .. } => {}
        Opacity::Extinction(_) => {
            return no(
                "transfer.extinction",
                "VTK's tables hold opacity per unit distance; give `opacity`",
            )
        }
        Opacity::Levoy { .. } => {
            return no("[[transfer.levoy]]", "VTK has no Levoy classification")
        }
    }
    if transfer.gradient_opacity.is_some() {
        return no(
            "transfer.gradient_opacity",
            "not implemented in compat mode",
        );
    }
    if let Some(sh) = &spec.shading {
        if sh.model == ShadingModel::Phong {
            return no(
                "shading.model = \"phong\"",
                "VTK shades with the Blinn-Phong half vector",
            );
        }
        if matches!(s.blend, Blend::Maximum | Blend::Minimum) {
            return no(
                "[shading] with blend = maximum/minimum",
                "VTK does not shade projections",
            );
        }
    }
    if point_light {
        return no(
            "light.kind = \"point\"",
            "VTK's mapper uses every light as a directional one",
        );
    }
    None
}

// ------------------------------------------------------------------------ transfer tables

/// VTK's colour and opacity tables of one frame (`UpdateColorTable`).
#[derive(Clone, Debug, PartialEq)]
pub struct Tables {
    /// Entries: 32768 for float data or wide integer ranges, else one per integer value.
    pub size: usize,
    /// index(v) = unsigned((v + shift) * scale), in f32 (f64 for double data).
    pub shift: f32,
    pub scale: f32,
    /// 15-bit colour per entry (not premultiplied).
    pub color: Vec<[u16; 3]>,
    /// 15-bit opacity per entry (opacity-corrected for the composite blend).
    pub opacity: Vec<u16>,
}

/// A piecewise-linear function as VTK's `GetTable` evaluates it: clamped at the ends, a
/// node at equal value replaces the earlier one (`AddPoint`).
fn vtk_eval<const N: usize>(nodes: &[(f64, [f64; N])], x: f64) -> [f64; N] {
    let idx = nodes.partition_point(|n| x > n.0);
    if idx == 0 {
        return nodes[0].1;
    }
    if idx == nodes.len() {
        return nodes[idx - 1].1;
    }
    let ((x1, y1), (x2, y2)) = (nodes[idx - 1], nodes[idx]);
    let s = (x - x1) / (x2 - x1);
    std::array::from_fn(|k| (1.0 - s) * y1[k] + s * y2[k])
}

fn dedup<const N: usize>(nodes: impl Iterator<Item = (f32, [f32; N])>) -> Vec<(f64, [f64; N])> {
    let mut out: Vec<(f64, [f64; N])> = Vec::new();
    for (x, y) in nodes {
        let n = (x as f64, y.map(|v| v as f64));
        match out.last_mut() {
            Some(last) if last.0 == n.0 => *last = n,
            _ => out.push(n),
        }
    }
    out
}

/// `uint16(x * 32767 + 0.5)` (saturating).
#[inline]
fn quantise(x: f64) -> u16 {
    (x * FP_SCALE + 0.5).clamp(0.0, 65535.0) as u16
}

impl Tables {
    /// The tables for data with value range `range` (`integer`: an integer scalar type),
    /// a frame's transfer function, blend mode and sample distance (world units).
    pub fn new(
        range: (f64, f64),
        integer: bool,
        transfer: &TransferFunction,
        blend: Blend,
        sample_distance: f64,
    ) -> Tables {
        let (lo, hi) = range;
        let (size, shift, scale) = if integer && hi - lo < 32767.0 {
            ((hi - lo) as usize + 1, (-lo) as f32, 1.0f32)
        } else {
            let scale = if hi - lo != 0.0 {
                32767.0 / (hi - lo)
            } else {
                1.0
            };
            (32768, (-lo) as f32, scale as f32)
        };
        let color_nodes = dedup(transfer.color.nodes());
        let (opacity_nodes, unit) = match &transfer.opacity {
            Opacity::PerUnitDistance {
                opacity,
                unit_distance,
            } => (dedup(opacity.nodes()), *unit_distance as f64),
            _ => (vec![(0.0, [0.0])], 1.0),
        };
        let factor = sample_distance / unit;
        let at = |i: usize| {
            if size > 1 {
                lo + (i as f64 / (size - 1) as f64) * (hi - lo)
            } else {
                0.5 * (lo + hi)
            }
        };
        let mut color = Vec::with_capacity(size);
        let mut opacity = Vec::with_capacity(size);
        for i in 0..size {
            let x = at(i);
            let c = vtk_eval(&color_nodes, x);
            color.push(c.map(|v| quantise(v as f32 as f64)));
            let mut a = vtk_eval(&opacity_nodes, x)[0] as f32;
            if blend == Blend::Composite && a > 0.0001 {
                a = (1.0 - (1.0 - a as f64).powf(factor)) as f32;
            }
            opacity.push(quantise(a as f64));
        }
        Tables {
            size,
            shift,
            scale,
            color,
            opacity,
        }
    }

    /// The table index of a value (f32 arithmetic, as VTK does for all but double data).
    #[inline]
    pub fn index_f32(&self, v: f32) -> u16 {
        let i = ((v + self.shift) * self.scale) as u32;
        i.min(self.size as u32 - 1) as u16
    }

    /// The table index of a double value.
    #[inline]
    pub fn index_f64(&self, v: f64) -> u16 {
        let i = ((v + self.shift as f64) * self.scale as f64) as u32;
        i.min(self.size as u32 - 1) as u16
    }

    /// Premultiplied 15-bit colour and opacity of entry `i` (`LookupColorUS`).
    #[inline]
    fn lookup(&self, i: u16) -> [u32; 4] {
        let a = self.opacity[i as usize] as u32;
        let c = self.color[i as usize];
        let m = |k: usize| (c[k] as u32 * a + 0x7fff) >> FP_SHIFT;
        [m(0), m(1), m(2), a]
    }
}

/// Table indices of every voxel.
fn index_grid<T: Voxel>(data: &[T], tables: &Tables) -> Vec<u16> {
    if T::TYPE == ScalarType::F64 {
        data.par_iter()
            .map(|v| tables.index_f64(v.to_f64()))
            .collect()
    } else {
        data.par_iter()
            .map(|v| tables.index_f32(v.to_f32()))
            .collect()
    }
}

fn is_integer(t: ScalarType) -> bool {
    !matches!(t, ScalarType::F32 | ScalarType::F64)
}

// ------------------------------------------------------------------------ normals

/// `vtkSphericalDirectionEncoder::GetEncodedDirection`.
pub fn encode_normal(n: [f32; 3]) -> u16 {
    if n == [0.0; 3] {
        return ZERO_NORMAL;
    }
    let mut theta = ((n[1] as f64).atan2(n[0] as f64).to_degrees()) as f32;
    let phi = ((n[2] as f64).clamp(-1.0, 1.0).asin().to_degrees()) as f32;
    if theta < 0.0 {
        theta += 360.0;
    }
    if theta >= 360.0 {
        theta -= 360.0;
    }
    let phi = phi + 90.0;
    let lo = ((theta as f64 * 255.0 / 359.0 + 0.5) as i32).clamp(0, 255);
    let hi = ((phi as f64 * 254.0 / 180.0 + 0.5) as i32).clamp(0, 254);
    (lo + hi * 256) as u16
}

/// `InitializeDecodedGradientTable`: the unit normal of every code (row 255: zero).
pub fn decode_table() -> Vec<[f32; 3]> {
    let mut t = Vec::with_capacity(65536);
    for j in 0..256 {
        let phi = (-89.5f32 + j as f32 * (179.0f32 / 254.0)) as f64;
        for i in 0..256 {
            if j == 255 {
                t.push([0.0; 3]);
                continue;
            }
            let theta = (i as f32 * (359.0f32 / 255.0)) as f64;
            let (p, th) = (phi.to_radians(), theta.to_radians());
            t.push([
                (p.cos() * th.cos()) as f32,
                (p.cos() * th.sin()) as f32,
                p.sin() as f32,
            ]);
        }
    }
    t
}

/// Encoded normals per voxel, as VTK's mapper computes them with one thread: small
/// integer types by un-doubled one-sided differences at the borders, all others in float
/// with doubled one-sided differences and retries at distance 2 and 3.
fn normals<T: Voxel>(data: &[T], dims: [usize; 3], spacing: DVec3, range: (f64, f64)) -> Vec<u16> {
    let avg = (spacing.x + spacing.y + spacing.z) / 3.0;
    let aspect = [
        spacing.x * 2.0 / avg,
        spacing.y * 2.0 / avg,
        spacing.z * 2.0 / avg,
    ];
    let [nx, ny, nz] = dims;
    let at = |x: usize, y: usize, z: usize| data[x + nx * (y + ny * z)];
    let cs1c = matches!(T::TYPE, ScalarType::U8 | ScalarType::U16 | ScalarType::I16);
    let tolerance = (0.00001 * (range.1 - range.0)) as f32;
    let slice = |z: usize| -> Vec<u16> {
        let mut out = Vec::with_capacity(nx * ny);
        for y in 0..ny {
            for x in 0..nx {
                let mut n = [0f32; 3];
                if cs1c {
                    let v = |x: usize, y: usize, z: usize| at(x, y, z).to_f64() as i64;
                    let d = [
                        v(x.saturating_sub(1), y, z) - v((x + 1).min(nx - 1), y, z),
                        v(x, y.saturating_sub(1), z) - v(x, (y + 1).min(ny - 1), z),
                        v(x, y, z.saturating_sub(1)) - v(x, y, (z + 1).min(nz - 1)),
                    ];
                    for a in 0..3 {
                        n[a] = (d[a] as f32 as f64 / aspect[a]) as f32;
                    }
                    let t = ((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) as f64).sqrt() as f32;
                    if t > 0.0 {
                        n = n.map(|c| c / t);
                    } else {
                        n = [0.0; 3];
                    }
                } else {
                    let v = |x: usize, y: usize, z: usize| {
                        at(x.min(nx - 1), y.min(ny - 1), z.min(nz - 1)).to_f32()
                    };
                    for d in 1..=3usize {
                        let p = [x, y, z];
                        for a in 0..3 {
                            let step = |k: isize| {
                                let mut q = p;
                                q[a] = (p[a] as isize + k).max(0) as usize;
                                v(q[0], q[1], q[2])
                            };
                            let here = v(x, y, z);
                            let di = d as isize;
                            n[a] = if p[a] < d {
                                2.0 * (here - step(di))
                            } else if p[a] >= dims[a] - d {
                                2.0 * (step(-di) - here)
                            } else {
                                step(-di) - step(di)
                            };
                            n[a] = (n[a] as f64 / (d as f64 * aspect[a])) as f32;
                        }
                        let t = ((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) as f64).sqrt() as f32;
                        if t > tolerance {
                            n = n.map(|c| c / t);
                            break;
                        }
                        n = [0.0; 3];
                    }
                }
                out.push(encode_normal(n));
            }
        }
        out
    };
    (0..nz)
        .into_par_iter()
        .map(slice)
        .collect::<Vec<_>>()
        .concat()
}

/// Diffuse and specular 15-bit tables per normal code (`BuildShadingTable`, all lights
/// directional, light ambient colour 0 so the ambient coefficient drops out).
#[derive(Clone, Debug)]
pub struct ShadeTables {
    pub diffuse: Vec<[u16; 3]>,
    pub specular: Vec<[u16; 3]>,
}

impl ShadeTables {
    /// `lights`: unit direction toward each light and its colour times intensity;
    /// `view`: the unit view direction (camera -> focal point).
    pub fn new(
        decoded: &[[f32; 3]],
        lights: &[(DVec3, DVec3)],
        view: DVec3,
        shading: &crate::render::shade::Shading,
    ) -> ShadeTables {
        let (kd, ks, power) = (
            shading.diffuse as f64,
            shading.specular as f64,
            shading.specular_power as f64,
        );
        let mut diffuse = Vec::with_capacity(decoded.len());
        let mut specular = Vec::with_capacity(decoded.len());
        for n in decoded {
            let mut d = [0f32; 3];
            let mut s = [0f32; 3];
            if *n != [0.0; 3] {
                let n = DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64);
                for &(l, color) in lights {
                    let h = (l - view).normalize_or_zero();
                    let (mut ndl, mut ndh) = (n.dot(l), n.dot(h));
                    if shading.two_sided && n.dot(view) > 0.0 {
                        ndl = -ndl;
                        ndh = -ndh;
                    }
                    if ndl > 0.0 {
                        for k in 0..3 {
                            d[k] += (kd * ndl * color[k]) as f32;
                        }
                        if ndh > 0.001 {
                            let sv = ks * ndh.powf(power);
                            for k in 0..3 {
                                s[k] += (sv * color[k]) as f32;
                            }
                        }
                    }
                }
            }
            diffuse.push(d.map(|v| quantise(v as f64)));
            specular.push(s.map(|v| quantise(v as f64)));
        }
        ShadeTables { diffuse, specular }
    }
}

// ------------------------------------------------------------------------ view and rays

/// The camera matrices of one frame (`ComputeMatrices`).
pub struct View {
    pub width: u32,
    pub height: u32,
    pub voxels_to_view: DMat4,
    pub view_to_voxels: DMat4,
}

impl View {
    pub fn new(
        camera: &crate::render::camera::Camera,
        width: u32,
        height: u32,
        near: f64,
        far: f64,
        voxels_to_world: DMat4,
    ) -> View {
        let back = (camera.position - camera.focal_point).normalize();
        let side = camera.up.cross(back).normalize();
        let up = back.cross(side);
        let rot = DMat4::from_cols(
            DVec4::new(side.x, up.x, back.x, 0.0),
            DVec4::new(side.y, up.y, back.y, 0.0),
            DVec4::new(side.z, up.z, back.z, 0.0),
            DVec4::W,
        );
        let view = rot * DMat4::from_translation(-camera.position);
        let aspect = width as f64 / height as f64;
        let mut p = DMat4::ZERO;
        match camera.projection {
            Projection::Perspective => {
                let tmp = (camera.fov_degrees.to_radians() / 2.0).tan();
                let (w, h) = (near * tmp * aspect, near * tmp);
                // glFrustum(-w, w, -h, h, near, far)
                p.x_axis.x = 2.0 * near / (2.0 * w);
                p.y_axis.y = 2.0 * near / (2.0 * h);
                p.z_axis.z = -(near + far) / (far - near);
                p.w_axis.z = -2.0 * near * far / (far - near);
                p.z_axis.w = -1.0;
            }
            Projection::Orthographic => {
                let (w, h) = (camera.parallel_scale * aspect, camera.parallel_scale);
                p.x_axis.x = 2.0 / (2.0 * w);
                p.y_axis.y = 2.0 / (2.0 * h);
                p.z_axis.z = -2.0 / (far - near);
                p.w_axis.z = -(near + far) / (far - near);
                p.w_axis.w = 1.0;
            }
        }
        // AdjustZBuffer(-1, 1, 0, 1): z' = (z + w) / 2.
        let adjust = DMat4::from_cols(
            DVec4::X,
            DVec4::Y,
            DVec4::new(0.0, 0.0, 0.5, 0.0),
            DVec4::new(0.0, 0.0, 0.5, 1.0),
        );
        let voxels_to_view = adjust * p * view * voxels_to_world;
        View {
            width,
            height,
            voxels_to_view,
            view_to_voxels: voxels_to_view.inverse(),
        }
    }
}

/// The cast part of the image (`ComputeRowBounds`): in-use origin and size (viewport
/// pixels, row 0 = bottom) and, per in-use row, the first and last pixel cast (first >
/// last: none).
#[derive(Clone, Debug, PartialEq)]
pub struct RowBounds {
    pub origin: [i32; 2],
    pub size: [i32; 2],
    pub rows: Vec<(i32, i32)>,
}

/// `bounds`: the voxel box cast (the volume's or the crop box); `inside`: the camera is
/// inside the volume's world bounds.
pub fn row_bounds(view: &View, bounds: [f64; 6], inside: bool) -> Option<RowBounds> {
    let (w, h) = (view.width as f32, view.height as f32);
    let m = view.voxels_to_view.as_mat4();
    let mut vp = [[0f32; 3]; 8];
    let (mut min_x, mut min_y, mut max_x, mut max_y, mut min_z, mut max_z) =
        (1f32, 1f32, -1f32, -1f32, 1f32, 0f32);
    let mut inside = inside;
    if inside {
        (min_x, max_x, min_y, max_y, min_z, max_z) = (-1.0, 1.0, -1.0, 1.0, 0.001, 0.001);
    } else {
        let mut idx = 0;
        for k in 0..2 {
            for j in 0..2 {
                for i in 0..2 {
                    let p = glam::Vec4::new(
                        bounds[i] as f32,
                        bounds[2 + j] as f32,
                        bounds[4 + k] as f32,
                        1.0,
                    );
                    let b = m * p;
                    let v = if b.w != 1.0 {
                        [b.x / b.w, b.y / b.w, b.z / b.w]
                    } else {
                        [b.x, b.y, b.z]
                    };
                    min_x = min_x.min(v[0]);
                    min_y = min_y.min(v[1]);
                    max_x = max_x.max(v[0]);
                    max_y = max_y.max(v[1]);
                    min_z = min_z.min(v[2]);
                    max_z = max_z.max(v[2]);
                    vp[idx] = v;
                    idx += 1;
                }
            }
        }
    }
    if min_z < 0.001 || max_z > 0.9999 {
        (min_x, max_x, min_y, max_y) = (-1.0, 1.0, -1.0, 1.0);
        inside = true;
    }
    let mut min_x = (min_x + 1.0) * 0.5 * w - 2.0;
    let mut min_y = (min_y + 1.0) * 0.5 * h - 2.0;
    let mut max_x = (max_x + 1.0) * 0.5 * w + 2.0;
    let mut max_y = (max_y + 1.0) * 0.5 * h + 2.0;
    if (min_x < 0.0 && max_x < 0.0)
        || (min_y < 0.0 && max_y < 0.0)
        || (min_x > w - 1.0 && max_x > w - 1.0)
        || (min_y > h - 1.0 && max_y > h - 1.0)
    {
        return None;
    }
    min_x = min_x.max(0.0);
    min_y = min_y.max(0.0);
    max_x = max_x.min(w - 1.0);
    max_y = max_y.min(h - 1.0);
    let size = [(max_x - min_x + 1.0) as i32, (max_y - min_y + 1.0) as i32];
    let origin = [min_x as i32, min_y as i32];
    if inside {
        return Some(RowBounds {
            origin,
            size,
            rows: vec![(0, size[0] - 1); size[1].max(0) as usize],
        });
    }
    const EDGES: [[usize; 2]; 12] = [
        [0, 1],
        [2, 3],
        [4, 5],
        [6, 7],
        [0, 2],
        [1, 3],
        [4, 6],
        [5, 7],
        [0, 4],
        [1, 5],
        [2, 6],
        [3, 7],
    ];
    let lines: Vec<[f32; 4]> = EDGES
        .iter()
        .map(|e| {
            let px = |i: usize| (vp[i][0] + 1.0) * 0.5 * w - origin[0] as f32;
            let py = |i: usize| (vp[i][1] + 1.0) * 0.5 * h - origin[1] as f32;
            let (x1, y1, x2, y2) = (px(e[0]), py(e[0]), px(e[1]), py(e[1]));
            if y1 < y2 {
                [x1, y1, x2, y2]
            } else {
                [x2, y2, x1, y1]
            }
        })
        .collect();
    let clamp = |v: i32| v.clamp(0, size[0] - 1);
    let rows = (0..size[1])
        .map(|j| {
            let jf = j as f32;
            let (mut lo, mut hi) = (size[0], 0);
            for l in &lines {
                if jf >= l[1] && jf <= l[3] && l[1] != l[3] {
                    let x = l[0] + (jf - l[1]) * (l[2] - l[0]) / (l[3] - l[1]);
                    lo = lo.min(clamp((x + 1.5) as i32));
                    hi = hi.max(clamp((x - 1.0) as i32));
                }
            }
            if lo == hi {
                (size[0], 0)
            } else {
                (lo, hi)
            }
        })
        .collect();
    Some(RowBounds { origin, size, rows })
}

/// A ray in fixed point: first sample, signed step, number of samples, and the number of
/// steps from the near plane to the first sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixedRay {
    pub pos: [u32; 3],
    pub dir: [u32; 3],
    pub negative: [bool; 3],
    pub steps: u32,
    pub first: i64,
}

/// `ClipRayAgainstVolume`: moves `start` / `end` inside `bounds` shrunk by 0.01 voxel, then
/// both inwards by 0.1 % of the segment.
pub fn clip_to_volume(start: &mut Vec3, end: &mut Vec3, dir: Vec3, b: [f32; 6]) -> bool {
    let outside = |p: Vec3| (0..3).any(|a| p[a] >= b[2 * a + 1] || p[a] < b[2 * a]);
    if outside(*start) {
        for a in 0..3 {
            let diff = if start[a] < b[2 * a] + 0.01 {
                (b[2 * a] + 0.01) - start[a]
            } else if start[a] > b[2 * a + 1] - 0.01 {
                (b[2 * a + 1] - 0.01) - start[a]
            } else {
                0.0
            };
            if diff != 0.0 {
                let t = if dir[a] != 0.0 { diff / dir[a] } else { -1.0 };
                if t > 0.0 {
                    *start += dir * t;
                }
            }
        }
    }
    if outside(*start) {
        return false;
    }
    if outside(*end) {
        for a in 0..3 {
            let diff = if end[a] < b[2 * a] + 0.01 {
                (b[2 * a] + 0.01) - end[a]
            } else if end[a] > b[2 * a + 1] - 0.01 {
                (b[2 * a + 1] - 0.01) - end[a]
            } else {
                0.0
            };
            if diff != 0.0 {
                let t = if dir[a] != 0.0 { diff / dir[a] } else { 1.0 };
                if t < 0.0 {
                    *end += dir * t;
                }
            }
        }
    }
    let off = (*end - *start) * 0.001;
    *start += off;
    *end -= off;
    if outside(*end) {
        return false;
    }
    !(0..3).any(|a| (end[a] - start[a]) * dir[a] < 0.0)
}

/// `ClipRayAgainstClippingPlanes`; planes are `(normal, d)` in voxel coordinates, keeping
/// `normal . x + d >= 0`.
pub fn clip_to_planes(start: &mut Vec3, end: &mut Vec3, planes: &[(Vec3, f32)]) -> bool {
    let mut dir = *end - *start;
    for &(n, d) in planes {
        let dp = n.dot(dir);
        if dp != 0.0 {
            let t = -(n.dot(*start) + d) / dp;
            if t > 0.0 && t < 1.0 {
                let p = *start + dir * t;
                if dp > 0.0 {
                    *start = p;
                } else {
                    *end = p;
                }
                dir = *end - *start;
            } else if (dp >= 0.0 && t >= 1.0) || (dp <= 0.0 && t <= 0.0) {
                return false;
            }
        } else if n.dot(*start) + d < 0.0 {
            return false;
        }
    }
    true
}

/// `ComputeRayInfo` after clipping: the lattice anchored at `orig_start` (the near plane)
/// with `sample_distance` world units per step, its first point after `start`.
pub fn fixed_ray(
    orig_start: Vec3,
    orig_end: Vec3,
    start: Vec3,
    end: Vec3,
    spacing: DVec3,
    sample_distance: f64,
) -> FixedRay {
    let none = FixedRay {
        pos: [0; 3],
        dir: [0; 3],
        negative: [false; 3],
        steps: 0,
        first: 0,
    };
    let dir0 = orig_end - orig_start;
    let world_len = (dir0.as_dvec3() * spacing).length() / sample_distance;
    let step = Vec3::from_array([0, 1, 2].map(|a| (dir0[a] as f64 / world_len) as f32));
    let diff = Vec3::from_array(
        [0, 1, 2].map(|a| (start[a] - orig_start[a]) * if step[a] < 0.0 { -1.0 } else { 1.0 }),
    );
    let mut n: i64 = -1;
    for a in 0..3 {
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        if diff[a] >= diff[b] && diff[a] >= diff[c] && step[a] != 0.0 {
            n = 1 + (diff[a] / step[a].abs()) as i64;
        }
    }
    let first = if n > 0 {
        orig_start + step * n as f32
    } else {
        start
    };
    if !(first.x > 0.0 && first.y > 0.0 && first.z > 0.0) {
        return none;
    }
    let fp = |v: f32| (v as f64 * FP_SCALE + 0.5) as u32;
    let pos = [fp(first.x), fp(first.y), fp(first.z)];
    let dir = [0, 1, 2].map(|a| (step[a].abs() as f64 * FP_SCALE + 0.5) as u32);
    let negative = [0, 1, 2].map(|a| step[a] < 0.0);
    let mut steps: Option<u32> = None;
    for a in 0..3 {
        if dir[a] == 0 {
            continue;
        }
        let end_fp = fp(end[a].max(0.0));
        let s = if negative[a] {
            if pos[a] > end_fp {
                1 + (pos[a] - end_fp) / dir[a]
            } else {
                0
            }
        } else if end_fp > pos[a] {
            1 + (end_fp - pos[a]) / dir[a]
        } else {
            0
        };
        steps = Some(steps.map_or(s, |m: u32| m.min(s)));
    }
    FixedRay {
        pos,
        dir,
        negative,
        steps: steps.unwrap_or(0),
        first: n.max(0),
    }
}

// ------------------------------------------------------------------------ casting

/// Everything a ray needs.
struct Caster<'a> {
    dims: [usize; 3],
    index: &'a [u16],
    normals: Option<&'a [u16]>,
    shade: Option<&'a ShadeTables>,
    tables: &'a Tables,
    blend: Blend,
    nearest: bool,
}

impl Caster<'_> {
    #[inline]
    fn lin(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    /// The ray's 15-bit premultiplied RGBA and the sample number of the first visible sample.
    fn cast(&self, ray: &FixedRay) -> ([u32; 4], Option<u32>) {
        let mut pos = ray.pos;
        let hi = [0, 1, 2].map(|a| self.dims[a].saturating_sub(if self.nearest { 1 } else { 2 }));
        let stride = [1, self.dims[0], self.dims[0] * self.dims[1]];
        let step_of = |a: usize| if self.dims[a] > 1 { stride[a] } else { 0 };
        let (sx, sy, sz) = (step_of(0), step_of(1), step_of(2));
        let mut color = [0u32; 3];
        let mut remaining: u32 = 0x7fff;
        let mut first_visible = None;
        let mip = matches!(self.blend, Blend::Maximum | Blend::Minimum);
        let mut best: Option<u16> = None;
        for k in 0..ray.steps {
            if k > 0 {
                pos = [0, 1, 2].map(|a| {
                    if ray.negative[a] {
                        pos[a].wrapping_sub(ray.dir[a])
                    } else {
                        pos[a].wrapping_add(ray.dir[a])
                    }
                });
            }
            let cell = [0, 1, 2].map(|a| ((pos[a] >> FP_SHIFT) as usize).min(hi[a]));
            let base = self.lin(cell);
            let corners = [
                base,
                base + sx,
                base + sy,
                base + sx + sy,
                base + sz,
                base + sx + sz,
                base + sy + sz,
                base + sx + sy + sz,
            ];
            let (val, weights) = if self.nearest {
                (self.index[base], [0u32; 8])
            } else {
                let w2 = [0, 1, 2].map(|a| pos[a] & FP_MASK);
                let w1 = w2.map(|w| !w & FP_MASK);
                let xy = [
                    (0x4000 + w1[0] * w1[1]) >> FP_SHIFT,
                    (0x4000 + w2[0] * w1[1]) >> FP_SHIFT,
                    (0x4000 + w1[0] * w2[1]) >> FP_SHIFT,
                    (0x4000 + w2[0] * w2[1]) >> FP_SHIFT,
                ];
                let w: [u32; 8] = std::array::from_fn(|c| {
                    (0x4000 + xy[c % 4] * if c < 4 { w1[2] } else { w2[2] }) >> FP_SHIFT
                });
                let mut sum: u64 = 0x7fff;
                for c in 0..8 {
                    sum += self.index[corners[c]] as u64 * w[c] as u64;
                }
                ((sum >> FP_SHIFT) as u16, w)
            };
            if mip {
                best = Some(match (best, self.blend) {
                    (None, _) => val,
                    (Some(b), Blend::Maximum) => b.max(val),
                    (Some(b), _) => b.min(val),
                });
                continue;
            }
            let mut tmp = self.tables.lookup(val);
            if tmp[3] == 0 {
                continue;
            }
            if let (Some(normals), Some(shade)) = (self.normals, self.shade) {
                let (d, s) = if self.nearest {
                    let code = normals[base] as usize;
                    (
                        shade.diffuse[code].map(|v| v as u32),
                        shade.specular[code].map(|v| v as u32),
                    )
                } else {
                    let mut d = [0x7fffu64; 3];
                    let mut s = [0x7fffu64; 3];
                    for c in 0..8 {
                        let code = normals[corners[c]] as usize;
                        for ch in 0..3 {
                            d[ch] += shade.diffuse[code][ch] as u64 * weights[c] as u64;
                            s[ch] += shade.specular[code][ch] as u64 * weights[c] as u64;
                        }
                    }
                    (
                        d.map(|v| (v >> FP_SHIFT) as u32),
                        s.map(|v| (v >> FP_SHIFT) as u32),
                    )
                };
                for ch in 0..3 {
                    let c = ((d[ch] * tmp[ch] + 0x7fff) >> FP_SHIFT) as u16;
                    tmp[ch] = c.wrapping_add(((s[ch] * tmp[3] + 0x7fff) >> FP_SHIFT) as u16) as u32;
                }
            }
            first_visible.get_or_insert(k);
            for ch in 0..3 {
                color[ch] += (tmp[ch] * remaining + 0x7fff) >> FP_SHIFT;
            }
            remaining = (remaining * (!tmp[3] & FP_MASK) + 0x7fff) >> FP_SHIFT;
            if remaining < EARLY_TERMINATION {
                break;
            }
        }
        if mip {
            return match best {
                None => ([0; 4], None),
                Some(i) => {
                    let a = self.tables.opacity[i as usize] as u32;
                    let c = self.tables.color[i as usize];
                    let rgb =
                        [0, 1, 2].map(|k| ((c[k] as u32 * a + 0x7fff) >> FP_SHIFT).min(32767));
                    ([rgb[0], rgb[1], rgb[2], a], (a > 0).then_some(0))
                }
            };
        }
        let c = color.map(|v| v.min(32767));
        ([c[0], c[1], c[2], (!remaining) & FP_MASK], first_visible)
    }
}

/// Renders one frame of `volume` the way `vtkFixedPointVolumeRayCastMapper` does (the
/// planner has refused what this mode cannot mimic, see [`refusal`]).
pub fn render(spec: &RenderSpec, volume: &Volume, frame: &FrameParams) -> Film {
    with_voxels!(&volume.data, d => render_grid(spec, volume, d.as_slice(), frame))
}

fn render_grid<T: Voxel>(
    spec: &RenderSpec,
    volume: &Volume,
    data: &[T],
    frame: &FrameParams,
) -> Film {
    let (w, h) = (spec.width, spec.height);
    let bg = spec.settings.background;
    let empty = Pixel {
        rgba: [bg.x, bg.y, bg.z, 0.0],
        depth: f32::INFINITY,
        error: 0.0,
    };
    let mut pixels = vec![empty; (w * h) as usize];
    let g = &volume.geometry;
    let dims = g.dims;
    let camera = &frame.camera;
    let (near, far, _) = frame
        .clipping
        .range
        .expect("compat = \"vtk\" has a clipping range (the planner refuses a scene without)");
    let range = volume.value_range();
    let integer = is_integer(T::TYPE);
    let tables = Tables::new(
        range,
        integer,
        &frame.transfer,
        spec.settings.blend,
        frame.step,
    );
    let index = index_grid(data, &tables);
    let shading = spec
        .shading
        .filter(|_| matches!(spec.settings.blend, Blend::Composite | Blend::Additive));
    let normal_codes = shading.map(|_| normals(data, dims, g.spacing, range));
    let view_dir = (camera.focal_point - camera.position).normalize();
    let shade = shading.map(|s| {
        let lights: Vec<(DVec3, DVec3)> = frame
            .lights
            .iter()
            .map(|l| match *l {
                Light::Directional {
                    direction,
                    radiance,
                } => (-direction.as_dvec3().normalize(), radiance.as_dvec3()),
                Light::Point { position, radiance } => (
                    (position.as_dvec3() - camera.focal_point).normalize_or_zero(),
                    radiance.as_dvec3(),
                ),
            })
            .collect();
        ShadeTables::new(&decode_table(), &lights, view_dir, &s)
    });

    let world_from_index = g.world_from_index();
    let index_from_world = g.index_from_world();
    let voxels_to_world = DMat4::from(world_from_index);
    let view = View::new(camera, w, h, near, far, voxels_to_world);
    let max = g.index_max();
    let mut bounds = [0.0, max.x, 0.0, max.y, 0.0, max.z];
    if let Some((lo, hi)) = frame.clipping.crop {
        let (a, b) = (
            index_from_world.transform_point3(lo),
            index_from_world.transform_point3(hi),
        );
        for ax in 0..3 {
            bounds[2 * ax] = a[ax].min(b[ax]).clamp(0.0, max[ax]);
            bounds[2 * ax + 1] = a[ax].max(b[ax]).clamp(0.0, max[ax]);
        }
    }
    let p = index_from_world.transform_point3(camera.position);
    let inside = (0..3).all(|a| p[a] >= bounds[2 * a] && p[a] <= bounds[2 * a + 1]);
    let Some(rb) = row_bounds(&view, bounds, inside) else {
        return Film {
            width: w,
            height: h,
            pixels,
            error_aov: false,
        };
    };
    let planes: Vec<(Vec3, f32)> = frame
        .clipping
        .planes
        .iter()
        .map(|pl| {
            let o = index_from_world.transform_point3(pl.origin);
            let n =
                (world_from_index.matrix3.as_mat3().transpose() * pl.normal.as_vec3()).normalize();
            (n, -(n.as_dvec3().dot(o)) as f32)
        })
        .collect();
    let bounds32 = bounds.map(|b| b as f32);
    let v2v = view.view_to_voxels.as_mat4();
    let caster = Caster {
        dims,
        index: &index,
        normals: normal_codes.as_deref(),
        shade: shade.as_ref(),
        tables: &tables,
        blend: spec.settings.blend,
        nearest: spec.settings.interpolation == Interpolation::Nearest,
    };
    let spacing = g.spacing;
    let sd = frame.step;
    let ortho = camera.projection == Projection::Orthographic;
    // One row per job, so that rows of expensive rays are shared out (as in `render`).
    let rows: Vec<(i32, Vec<(i32, Pixel)>)> = (0..rb.size[1])
        .into_par_iter()
        .with_max_len(1)
        .map(|j| {
            let (first, last) = rb.rows[j as usize];
            let mut out = Vec::new();
            let vy = (((j + rb.origin[1]) as f32 / h as f32) as f64 * 2.0 - 1.0
                + (1.0 / h as f32) as f64) as f32;
            for i in first..=last {
                let vx = (((i + rb.origin[0]) as f32 / w as f32) as f64 * 2.0 - 1.0
                    + (1.0 / w as f32) as f64) as f32;
                let f = |z: f32| {
                    let b = v2v * glam::Vec4::new(vx, vy, z, 1.0);
                    if b.w != 1.0 {
                        b.truncate() / b.w
                    } else {
                        b.truncate()
                    }
                };
                let (os, oe) = (f(0.0), f(1.0));
                let (mut s, mut e) = (os, oe);
                let mut rgba = [0u32; 4];
                let mut depth = f32::INFINITY;
                if clip_to_volume(&mut s, &mut e, oe - os, bounds32)
                    && (planes.is_empty() || clip_to_planes(&mut s, &mut e, &planes))
                {
                    let ray = fixed_ray(os, oe, s, e, spacing, sd);
                    let (c, first_visible) = caster.cast(&ray);
                    rgba = c;
                    if let Some(k) = first_visible {
                        let start_world = world_from_index.transform_point3(os.as_dvec3());
                        let to_near = if ortho {
                            near
                        } else {
                            (start_world - camera.position).length()
                        };
                        depth = (to_near + (ray.first + k as i64) as f64 * sd) as f32;
                    }
                }
                let src = rgba.map(|v| v as f32 / 32767.0f32);
                let a = src[3];
                let px = Pixel {
                    rgba: [
                        src[0] + (1.0 - a) * bg.x,
                        src[1] + (1.0 - a) * bg.y,
                        src[2] + (1.0 - a) * bg.z,
                        a,
                    ],
                    depth,
                    error: 0.0,
                };
                out.push((i, px));
            }
            (j, out)
        })
        .collect();
    for (j, row) in rows {
        let y = h as i32 - 1 - (j + rb.origin[1]);
        if y < 0 || y >= h as i32 {
            continue;
        }
        for (i, px) in row {
            let x = i + rb.origin[0];
            if x >= 0 && x < w as i32 {
                pixels[(y as u32 * w + x as u32) as usize] = px;
            }
        }
    }
    // Pixels in the in-use rectangle that were not cast are VTK's (0, 0, 0, 0) over the
    // background, which is what `empty` already is.
    Film {
        width: w,
        height: h,
        pixels,
        error_aov: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::Piecewise;

    fn tf(color: &[(f64, [f64; 3])], opacity: &[(f64, [f64; 1])], unit: f32) -> TransferFunction {
        TransferFunction::new(
            Piecewise::new(color).unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(opacity).unwrap(),
                unit_distance: unit,
            },
        )
    }

    #[test]
    fn tables_for_u8_data_have_one_entry_per_value() {
        let t = tf(
            &[(0.0, [0.0, 0.0, 0.0]), (255.0, [1.0, 1.0, 1.0])],
            &[(0.0, [0.0]), (255.0, [1.0])],
            1.0,
        );
        let tables = Tables::new((10.0, 200.0), true, &t, Blend::Maximum, 0.5);
        assert_eq!(tables.size, 191);
        assert_eq!(tables.index_f32(10.0), 0);
        assert_eq!(tables.index_f32(11.0), 1);
        assert_eq!(tables.index_f32(200.0), 190);
        // Entry i is the function at value 10 + i, quantised to 15 bits.
        assert_eq!(
            tables.opacity[90],
            quantise((100.0f64 / 255.0) as f32 as f64)
        );
        assert_eq!(
            tables.color[190][0],
            quantise((200.0f64 / 255.0) as f32 as f64)
        );
    }

    #[test]
    fn tables_for_float_data_span_the_data_range_in_32768_entries() {
        let t = tf(
            &[(0.0, [1.0, 0.5, 0.0])],
            &[(-1.0, [0.0]), (3.0, [1.0])],
            1.0,
        );
        let tables = Tables::new((-1.0, 3.0), false, &t, Blend::Additive, 0.5);
        assert_eq!(tables.size, 32768);
        assert_eq!(tables.index_f32(-1.0), 0);
        assert_eq!(tables.index_f32(1.0), 16383);
        assert!(tables.index_f32(3.0) >= 32766);
        assert_eq!(
            tables.index_f32(-5.0),
            0,
            "below the range clamps to entry 0"
        );
        // Uncorrected (additive): a linear ramp 0..1 over the entries, uint16(a * 32767 + 0.5).
        assert_eq!(tables.opacity[0], 0);
        assert_eq!(tables.opacity[32767], 32767);
        assert_eq!(
            tables.opacity[16384],
            quantise((16384.0 / 32767.0) as f32 as f64)
        );
        assert_eq!(tables.color[5], [32767, quantise(0.5), 0]);
        // A wide integer range also uses 32768 scaled entries.
        assert_eq!(
            Tables::new((0.0, 70000.0), true, &t, Blend::Additive, 0.5).size,
            32768
        );
    }

    #[test]
    fn opacity_correction_only_in_composite_and_before_quantisation() {
        let t = tf(
            &[(0.0, [1.0, 1.0, 1.0])],
            &[(0.0, [0.00005]), (1.0, [0.3])],
            0.25,
        );
        let comp = Tables::new((0.0, 1.0), false, &t, Blend::Composite, 0.5);
        let add = Tables::new((0.0, 1.0), false, &t, Blend::Additive, 0.5);
        let max = Tables::new((0.0, 1.0), false, &t, Blend::Maximum, 0.5);
        // factor 2: 1 - 0.7^2 = 0.51.
        assert_eq!(
            comp.opacity[32767],
            quantise((1.0 - 0.7f64.powf(2.0)) as f32 as f64)
        );
        assert_eq!(add.opacity[32767], quantise(0.3f32 as f64));
        assert_eq!(add.opacity, max.opacity);
        // Entries <= 0.0001 are not corrected: 0.00005 stays, quantised to 2.
        assert_eq!(comp.opacity[0], 2);
        assert_eq!(add.opacity[0], 2);
    }

    #[test]
    fn rim_rule_on_an_axis_aligned_box() {
        // Orthographic view down -z of the voxel box [0, 8]^2 (x, y) spanning pixels
        // 8.25 .. 23.75 of a 32 x 32 image: pixels 9 ..= 22 are cast, 8 and 23 (centres
        // inside the silhouette) are the rim.
        let camera = crate::render::camera::Camera {
            projection: Projection::Orthographic,
            position: DVec3::new(4.0, 4.0, 20.0),
            focal_point: DVec3::new(4.0, 4.0, 0.0),
            up: DVec3::Y,
            fov_degrees: 30.0,
            parallel_scale: 4.0 * 16.0 / 7.75,
        };
        let view = View::new(&camera, 32, 32, 5.0, 40.0, DMat4::IDENTITY);
        let rb = row_bounds(&view, [0.0, 8.0, 0.0, 8.0, 0.0, 8.0], false).unwrap();
        assert_eq!(rb.origin, [6, 6]);
        let (first, last) = rb.rows[10];
        assert_eq!((first + rb.origin[0], last + rb.origin[0]), (9, 22));
        // Rows: in-use rows 3 ..= 17 (edges at 2.25 and 17.75) have pixels.
        assert!(
            rb.rows[2].0 > rb.rows[2].1
                && rb.rows[3].0 <= rb.rows[3].1
                && rb.rows[17].0 <= rb.rows[17].1
        );
        assert!(rb.rows[18].0 > rb.rows[18].1);
    }

    #[test]
    fn early_termination_at_0xff() {
        let t = tf(&[(0.0, [1.0, 1.0, 1.0])], &[(0.0, [0.3])], 1.0);
        let tables = Tables::new((0.0, 0.0), false, &t, Blend::Composite, 1.0);
        let index = vec![0u16; 8 * 8 * 8];
        let caster = Caster {
            dims: [8; 3],
            index: &index,
            normals: None,
            shade: None,
            tables: &tables,
            blend: Blend::Composite,
            nearest: false,
        };
        let pos = [(3.5 * FP_SCALE) as u32, (3.5 * FP_SCALE) as u32, 100];
        let ray = FixedRay {
            pos,
            dir: [0, 0, 100],
            negative: [false; 3],
            steps: 1000,
            first: 0,
        };
        let (rgba, _) = caster.cast(&ray);
        let a = quantise(0.3f32 as f64) as u32;
        let mut r = 0x7fffu32;
        let mut n = 0;
        while r >= EARLY_TERMINATION {
            r = (r * (0x7fff - a) + 0x7fff) >> FP_SHIFT;
            n += 1;
        }
        assert_eq!(rgba[3], 0x7fff - r);
        assert!(
            n < 20 && r < 0xff && r * 2 > 0xff / 2,
            "stopped after {n} samples at {r}"
        );
    }

    #[test]
    fn normal_encoding_round_trips_within_the_quantisation() {
        let decoded = decode_table();
        assert_eq!(encode_normal([0.0; 3]), ZERO_NORMAL);
        assert_eq!(decoded[ZERO_NORMAL as usize], [0.0; 3]);
        for n in [
            [1.0f32, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.6, -0.8, 0.0],
            [0.48, 0.6, -0.64],
        ] {
            let d = decoded[encode_normal(n) as usize];
            let dot = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
            assert!(dot > 0.9995, "{n:?} -> {d:?}");
        }
    }

    #[test]
    fn clipping_shrinks_the_box_by_a_hundredth_of_a_voxel() {
        let b = [0.0, 10.0, 0.0, 10.0, 0.0, 10.0];
        let (mut s, mut e) = (Vec3::new(-5.0, 5.0, 5.0), Vec3::new(15.0, 5.0, 5.0));
        let d = e - s;
        assert!(clip_to_volume(&mut s, &mut e, d, b));
        let len = 9.98;
        assert!(
            (s.x - (0.01 + 0.001 * len)).abs() < 1e-5 && (e.x - (9.99 - 0.001 * len)).abs() < 1e-5,
            "{s} {e}"
        );
        let (mut s, mut e) = (Vec3::new(-5.0, 11.0, 5.0), Vec3::new(15.0, 11.0, 5.0));
        let d = e - s;
        assert!(!clip_to_volume(&mut s, &mut e, d, b));
    }

    #[test]
    fn lattice_is_anchored_at_the_near_plane() {
        // Near plane at x = -2.3, box entry at 0.01: samples at -2.3 + n * 0.5 with n = 5.
        let sp = DVec3::ONE;
        let (os, oe) = (Vec3::new(-2.3, 5.0, 5.0), Vec3::new(17.7, 5.0, 5.0));
        let (mut s, mut e) = (os, oe);
        assert!(clip_to_volume(
            &mut s,
            &mut e,
            oe - os,
            [0.0, 10.0, 0.0, 10.0, 0.0, 10.0]
        ));
        let r = fixed_ray(os, oe, s, e, sp, 0.5);
        assert_eq!(r.first, 5);
        assert_eq!(
            r.pos[0],
            ((-2.3f32 + 5.0 * 0.5f32) as f64 * FP_SCALE + 0.5) as u32
        );
        assert_eq!(r.dir[0], (0.5 * FP_SCALE + 0.5) as u32);
        // From 0.2 to the exit at about 9.98: 20 samples (0.2, 0.7, ..., 9.7).
        assert_eq!(r.steps, 20);
    }
}
