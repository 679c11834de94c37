//! `[scalar_clip]`, `[[slice]]` and `[[isosurface]]` -> the overlays, positioned in the
//! volume's box and coloured over its value range.

use crate::error::Result;
use crate::render::overlay::{
    Colormap, Contours, Isosurface, Overlays, ScalarClip, Slice, COLORMAP_NAMES,
};
use crate::scene::Scene;
use crate::volume::VolumeSource;
use glam::DVec3;

pub(super) fn overlays(scene: &Scene, volume: &VolumeSource) -> Result<Overlays> {
    let f = &scene.file;
    let scalar_clip = match &f.scalar_clip {
        None => None,
        Some(c) => {
            let v = c.get_ref();
            let ranges = v.ranges.get_ref();
            if let Some(r) = ranges
                .iter()
                .find(|r| !(r[0] <= r[1] && r[0].is_finite() && r[1].is_finite()))
            {
                return Err(scene.error_at(
                    v.ranges.span(),
                    format!(
                        "scalar_clip range [{}, {}]: each range is [lo, hi] with lo <= hi",
                        r[0], r[1]
                    ),
                ));
            }
            if ranges.is_empty() {
                return Err(scene.error_at(
                    v.ranges.span(),
                    "scalar_clip ranges is empty: give at least one [lo, hi] range",
                ));
            }
            if !(v.soft >= 0.0 && v.soft.is_finite()) {
                return Err(scene.error_at(c.span(), "scalar_clip soft must be >= 0"));
            }
            let ranges = ranges.iter().map(|r| (r[0] as f32, r[1] as f32)).collect();
            Some(ScalarClip {
                ranges,
                soft: v.soft as f32,
                slices: v.slices,
            })
        }
    };
    let geometry = volume.geometry();
    let (lo, hi) = geometry.world_bounds();
    let data_range = volume.value_range();
    let mut slices = Vec::new();
    for s in &f.slice {
        let v = s.get_ref();
        let bad = |m: &str| scene.error_at(s.span(), m);
        let (origin, normal) = match (v.axis, v.origin, v.normal) {
            (Some(axis), None, None) => {
                let a = axis as usize;
                let at = match (v.position.as_ref().map(|p| *p.get_ref()), v.fraction.as_ref().map(|t| *t.get_ref())) {
                    (Some(p), None) if !p.is_finite() => {
                        return Err(bad(&format!("slice position {p} must be a finite number")))
                    }
                    (None, Some(t)) if !t.is_finite() => {
                        return Err(bad(&format!("slice fraction {t} must be a finite number")))
                    }
                    (Some(p), None) => p,
                    (None, Some(t)) => lo[a] + t * (hi[a] - lo[a]),
                    _ => return Err(bad("an axis slice needs exactly one of `position` (world) or `fraction` (0..1)")),
                };
                let mut origin = (lo + hi) * 0.5;
                origin[a] = at;
                let mut normal = DVec3::ZERO;
                normal[a] = 1.0;
                (origin, normal)
            }
            (None, Some(o), Some(n)) if v.position.is_none() && v.fraction.is_none() => {
                let n = DVec3::from_array(n);
                if !(n.length() > 0.0 && n.is_finite()) {
                    return Err(bad("slice normal must be non-zero"));
                }
                if !DVec3::from_array(o).is_finite() {
                    return Err(bad("slice origin must be finite"));
                }
                (DVec3::from_array(o), n.normalize())
            }
            _ => {
                return Err(bad(
                    "a slice needs `axis` with `position` or `fraction`, or `origin` with `normal`",
                ))
            }
        };
        let colormap = match &v.colormap_table {
            Some(t) => Colormap::from_srgb(t).map_err(|m| bad(&format!("colormap_table: {m}")))?,
            None => Colormap::named(v.colormap.get_ref()).ok_or_else(|| {
                scene.error_at(
                    v.colormap.span(),
                    format!(
                        "unknown colormap `{}`; use one of {} or a colormap_table",
                        v.colormap.get_ref(),
                        COLORMAP_NAMES.join(", ")
                    ),
                )
            })?,
        };
        let range = match v.range {
            Some([a, b]) if !(a.is_finite() && b.is_finite() && a < b) => {
                return Err(bad(&format!(
                    "slice range [{a}, {b}] must be two finite values, the first below the second"
                )))
            }
            Some([a, b]) => (a as f32, b as f32),
            None => (data_range.0 as f32, data_range.1 as f32),
        };
        if !(0.0..=1.0).contains(&v.opacity) {
            return Err(bad("slice opacity must be in [0, 1]"));
        }
        let contours = match &v.contours {
            None => None,
            Some(c) if c.interval > 0.0 && c.width > 0.0 => Some(Contours {
                interval: c.interval as f32,
                width: c.width as f32,
                color: DVec3::from_array(c.color).as_vec3(),
            }),
            Some(_) => return Err(bad("contour interval and width must be positive")),
        };
        slices.push(Slice {
            origin,
            normal,
            colormap,
            range,
            opacity: v.opacity as f32,
            contours,
        });
    }
    let mut isosurfaces = Vec::new();
    for i in &f.isosurface {
        let v = i.get_ref();
        let value = *v.value.get_ref();
        if !(value.is_finite() && (0.0..=1.0).contains(&v.opacity)) {
            return Err(scene.error_at(
                i.span(),
                "an isosurface needs a finite value and opacity in [0, 1]",
            ));
        }
        isosurfaces.push(Isosurface {
            value: value as f32,
            color: DVec3::from_array(v.color).as_vec3(),
            opacity: v.opacity as f32,
        });
    }
    Ok(Overlays {
        scalar_clip,
        slices,
        isosurfaces,
    })
}
