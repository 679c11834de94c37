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

mod cast;
mod normals;
mod tables;
mod view;

pub use cast::{clip_to_planes, clip_to_volume, fixed_ray, FixedRay};
pub use normals::{decode_table, encode_normal, ShadeTables};
pub use tables::Tables;
pub use view::{row_bounds, RowBounds, View};

use cast::Caster;
use normals::normals;
use tables::{index_grid, is_integer, quantise};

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
    // Pixels in the in-use rectangle that are not cast are VTK's (0, 0, 0, 0) over the
    // background, which is what `empty` already is.
    let mut pixels = vec![empty; (w * h) as usize];
    let g = &volume.geometry;
    let camera = &frame.camera;
    let (near, far, _) = frame
        .clipping
        .range
        .expect("compat = \"vtk\" has a clipping range (the planner refuses a scene without)");
    let range = volume.value_range();
    let tables = Tables::new(
        range,
        is_integer(T::TYPE),
        &frame.transfer,
        spec.settings.blend,
        frame.step,
    );
    let index = index_grid(data, &tables);
    let shading = spec
        .shading
        .filter(|_| matches!(spec.settings.blend, Blend::Composite | Blend::Additive));
    let normal_codes = shading.map(|_| normals(data, g.dims, g.spacing, range));
    let shade = shading.map(|s| {
        let view_dir = (camera.focal_point - camera.position).normalize();
        ShadeTables::new(&decode_table(), &vtk_lights(frame), view_dir, &s)
    });
    let view = View::new(camera, w, h, near, far, DMat4::from(g.world_from_index()));
    let bounds = cropped_bounds(volume, frame);
    let p = g.index_from_world().transform_point3(camera.position);
    let inside = (0..3).all(|a| p[a] >= bounds[2 * a] && p[a] <= bounds[2 * a + 1]);
    if let Some(rb) = row_bounds(&view, bounds, inside) {
        let caster = Caster {
            dims: g.dims,
            index: &index,
            normals: normal_codes.as_deref(),
            shade: shade.as_ref(),
            tables: &tables,
            blend: spec.settings.blend,
            nearest: spec.settings.interpolation == Interpolation::Nearest,
        };
        let rows = cast_rows(&caster, &view, &rb, volume, frame, bounds, (w, h), bg);
        place_rows(&mut pixels, rows, &rb, (w, h));
    }
    Film {
        width: w,
        height: h,
        pixels,
        error_aov: false,
    }
}

/// The frame's lights as VTK's mapper takes them: every light directional, a point light
/// from its position toward the focal point; (direction toward the light, radiance).
fn vtk_lights(frame: &FrameParams) -> Vec<(DVec3, DVec3)> {
    frame
        .lights
        .iter()
        .map(|l| match *l {
            Light::Directional {
                direction,
                radiance,
            } => (-direction.as_dvec3().normalize(), radiance.as_dvec3()),
            Light::Point { position, radiance } => (
                (position.as_dvec3() - frame.camera.focal_point).normalize_or_zero(),
                radiance.as_dvec3(),
            ),
        })
        .collect()
}

/// The volume's index-space box `[x0, x1, y0, y1, z0, z1]`, cropped to the frame's crop box.
fn cropped_bounds(volume: &Volume, frame: &FrameParams) -> [f64; 6] {
    let g = &volume.geometry;
    let max = g.index_max();
    let mut bounds = [0.0, max.x, 0.0, max.y, 0.0, max.z];
    if let Some((lo, hi)) = frame.clipping.crop {
        let index_from_world = g.index_from_world();
        let (a, b) = (
            index_from_world.transform_point3(lo),
            index_from_world.transform_point3(hi),
        );
        for ax in 0..3 {
            bounds[2 * ax] = a[ax].min(b[ax]).clamp(0.0, max[ax]);
            bounds[2 * ax + 1] = a[ax].max(b[ax]).clamp(0.0, max[ax]);
        }
    }
    bounds
}

/// Casts the rows VTK casts (one row per parallel job, so that rows of expensive rays are
/// shared out): per row of the in-use rectangle, its cast columns and their pixels.
#[allow(clippy::too_many_arguments)]
fn cast_rows(
    caster: &Caster,
    view: &View,
    rb: &RowBounds,
    volume: &Volume,
    frame: &FrameParams,
    bounds: [f64; 6],
    (w, h): (u32, u32),
    bg: Vec3,
) -> Vec<(i32, Vec<(i32, Pixel)>)> {
    let g = &volume.geometry;
    let camera = &frame.camera;
    let world_from_index = g.world_from_index();
    let index_from_world = g.index_from_world();
    let near = frame.clipping.range.map_or(0.0, |r| r.0);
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
    let spacing = g.spacing;
    let sd = frame.step;
    let ortho = camera.projection == Projection::Orthographic;
    (0..rb.size[1])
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
        .collect()
}

/// Puts the cast rows into the image (VTK's rows count from the bottom).
fn place_rows(
    pixels: &mut [Pixel],
    rows: Vec<(i32, Vec<(i32, Pixel)>)>,
    rb: &RowBounds,
    (w, h): (u32, u32),
) {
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
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    use crate::transfer::Piecewise;
    pub(super) fn tf(
        color: &[(f64, [f64; 3])],
        opacity: &[(f64, [f64; 1])],
        unit: f32,
    ) -> TransferFunction {
        TransferFunction::new(
            Piecewise::new(color).unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(opacity).unwrap(),
                unit_distance: unit,
            },
        )
    }
}
