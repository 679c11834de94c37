//! Warnings before anything renders: values that are valid but would render nothing of
//! what they name -- a transfer function that shows none of the data's values, an isovalue
//! or a scalar-clip range outside them, a slice outside the volume, a camera whose rays all
//! miss the volume's box, colours written on a 0-255 scale. Each names the scene key
//! (`file:line:column` where the value is written); `--strict` makes them errors.

use crate::anim::Animation;
use crate::render::camera::{Camera, Projection};
use crate::render::clip_to_box;
use crate::scene::Scene;
use crate::transfer::VisibleRanges;
use crate::volume::{Geometry, VolumeSource};
use glam::DVec3;
use std::ops::Range;

/// The most frames whose camera and transfer function are checked (a longer job checks
/// this many, spread evenly).
const MOST_FRAMES: usize = 4096;

/// The warnings of a job rendering `frames` of `scene` (planned into `animation` and
/// `volume`, at `size` pixels).
pub(super) fn warnings(
    scene: &Scene,
    animation: &Animation,
    volume: &VolumeSource,
    frames: &[i64],
    size: (u32, u32),
) -> Vec<String> {
    // Every frame of the job, or as many spread evenly over a very long one.
    let frames: Vec<i64> = if frames.len() <= MOST_FRAMES {
        frames.to_vec()
    } else {
        (0..MOST_FRAMES)
            .map(|i| frames[i * frames.len() / MOST_FRAMES])
            .collect()
    };
    let frames = &frames[..];
    let mut out = Vec::new();
    let mut warn = |span: Range<usize>, message: String| {
        out.push(scene.error_at(span, message).message);
    };
    if let (VolumeSource::Paged(v), Some(source)) = (volume, &scene.file.volume.source) {
        if let Some(why) = v.scratch_note() {
            warn(
                source.span(),
                format!(
                    "{why}; its compressed blocks are decoded as the bricks need them, many times \
                     slower: free room there (or set VOLBATCH_SCRATCH to a directory with room), or store it uncompressed (`volbatch convert {} OUT.vti \
                     --compression none`)",
                    v.path().display()
                ),
            );
        }
    }
    let (lo, hi) = volume.value_range();
    let data = format!("the data's values [{}, {}]", num(lo), num(hi));
    let f = &scene.file;
    let outside = |a: f64, b: f64| b < lo || a > hi;

    // The transfer function, frame by frame (tracks may scale and shift it).
    let overlays = &animation.overlays;
    let has_overlays = !overlays.slices.is_empty() || !overlays.isosurfaces.is_empty();
    let mut hidden = Vec::new();
    let mut shown = None;
    for &frame in frames {
        let p = animation.frame(frame);
        let Some(visible) = VisibleRanges::of(&p.transfer, None) else {
            break;
        };
        match visible.span() {
            // Opacity 0 everywhere next to slices or isosurfaces is a choice.
            None if has_overlays => {}
            Some((a, b)) if !outside(a as f64, b as f64) => {}
            span => {
                shown = shown.or(Some(span));
                hidden.push(frame);
            }
        }
    }
    if let Some(span) = shown {
        let key = f
            .transfer
            .opacity
            .as_ref()
            .or(f.transfer.extinction.as_ref());
        let shows = match span {
            Some((a, b)) => format!("it shows values in [{}, {}]", num(a as f64), num(b as f64)),
            None => "its opacity is 0 everywhere".to_string(),
        };
        let frames = if hidden.len() == frames.len() {
            String::new()
        } else {
            format!(
                " in {} of the frames checked ({})",
                hidden.len(),
                frame_list(&hidden)
            )
        };
        warn(
            key.map_or(f.transfer.color.span(), |k| k.span()),
            format!(
                "the transfer function shows none of {data}{frames} ({shows}): the volume is \
                 invisible; `volbatch info` prints the data's histogram"
            ),
        );
    }
    for i in &f.isosurface {
        let v = *i.get_ref().value.get_ref();
        if outside(v, v) {
            warn(
                i.get_ref().value.span(),
                format!(
                    "isosurface value {} is outside {data}: the surface is never drawn",
                    num(v)
                ),
            );
        }
    }
    if let Some(c) = &f.scalar_clip {
        let soft = c.get_ref().soft;
        let ranges = &c.get_ref().ranges;
        let out_of_data: Vec<&[f64; 2]> = ranges
            .get_ref()
            .iter()
            .filter(|r| outside(r[0] - soft, r[1] + soft))
            .collect();
        if !out_of_data.is_empty() {
            let list: Vec<String> = out_of_data
                .iter()
                .map(|r| format!("[{}, {}]", num(r[0]), num(r[1])))
                .collect();
            let what = if out_of_data.len() == ranges.get_ref().len() {
                "scalar_clip keeps none of the data: the volume is invisible"
            } else {
                "those ranges keep nothing"
            };
            warn(
                ranges.span(),
                format!(
                    "scalar_clip range(s) {} lie outside {data}: {what}",
                    list.join(", ")
                ),
            );
        }
    }

    // Slices, against the volume's box.
    let geometry = volume.geometry();
    let corners = box_corners(geometry);
    let (wlo, whi) = geometry.world_bounds();
    for (s, slice) in f.slice.iter().zip(&overlays.slices) {
        let d: Vec<f64> = corners
            .iter()
            .map(|c| (*c - slice.origin).dot(slice.normal))
            .collect();
        let misses = d.iter().all(|&x| x > 0.0) || d.iter().all(|&x| x < 0.0);
        if !misses {
            continue;
        }
        let v = s.get_ref();
        let (span, what) = match (v.axis, &v.fraction, &v.position) {
            (Some(_), Some(t), _) => (
                t.span(),
                format!("slice fraction {} is outside [0, 1]", num(*t.get_ref())),
            ),
            (Some(axis), None, Some(p)) => {
                let a = axis as usize;
                (
                    p.span(),
                    format!(
                        "slice position {} is outside the volume's extent [{}, {}] along {}",
                        num(*p.get_ref()),
                        num(wlo[a]),
                        num(whi[a]),
                        ["x", "y", "z"][a]
                    ),
                )
            }
            _ => (
                s.span(),
                "the slice plane misses the volume's box".to_string(),
            ),
        };
        warn(span, format!("{what}: the slice is never drawn"));
    }

    // The camera, in every frame the job renders.
    let blind: Vec<i64> = frames
        .iter()
        .copied()
        .filter(|&frame| !sees_box(&animation.frame(frame).camera, size, geometry))
        .collect();
    if !blind.is_empty() {
        let which = if blind.len() == frames.len() {
            "in any frame of the job".to_string()
        } else {
            format!(
                "in {} of the frames checked ({})",
                blind.len(),
                frame_list(&blind)
            )
        };
        warn(
            f.camera.position.span(),
            format!(
                "no primary ray hits the volume's box {which}: the camera looks away from the \
                 volume (its box is {} .. {}); `[camera] fit = true` frames it",
                vec3(wlo),
                vec3(whi)
            ),
        );
    }

    // Colours written on a 0-255 scale.
    let mut colours: Vec<(Range<usize>, &str, Vec<f64>)> = vec![(
        f.transfer.color.span(),
        "[transfer] color",
        f.transfer
            .color
            .get_ref()
            .iter()
            .flat_map(|n| n[1..].to_vec())
            .collect(),
    )];
    colours.push((0..0, "[render] background", f.render.background.to_vec()));
    for i in &f.isosurface {
        colours.push((i.span(), "[[isosurface]] color", i.get_ref().color.to_vec()));
    }
    for l in &f.light {
        colours.push((l.span(), "[[light]] color", l.get_ref().color.to_vec()));
    }
    for s in &f.slice {
        if let Some(c) = &s.get_ref().contours {
            colours.push((s.span(), "slice contours color", c.color.to_vec()));
        }
    }
    for (span, key, values) in colours {
        if looks_8bit(&values) {
            warn(
                span,
                format!(
                    "{key} has components up to {}: colours are linear RGB with 1 as full \
                     intensity, and these look like 0-255 values (divide them by 255)",
                    num(values.iter().copied().fold(0.0, f64::max))
                ),
            );
        }
    }
    out
}

/// Whether colour components look like 8-bit values: some above 1, all whole numbers up to
/// 255.
fn looks_8bit(values: &[f64]) -> bool {
    values.iter().any(|&v| v > 1.0)
        && values
            .iter()
            .all(|&v| (0.0..=255.0).contains(&v) && v.fract() == 0.0)
}

/// The eight world corners of the volume's box.
fn box_corners(g: &Geometry) -> Vec<DVec3> {
    let m = g.world_from_index();
    let hi = g.index_max();
    (0..8)
        .map(|i| {
            let pick = |bit: usize, v: f64| if i & bit != 0 { v } else { 0.0 };
            m.transform_point3(DVec3::new(pick(1, hi.x), pick(2, hi.y), pick(4, hi.z)))
        })
        .collect()
}

/// Whether some primary ray of a `size` image seen by `camera` hits the volume's box: a
/// grid of rays over the image, and the box's corners and centre projected (a box smaller
/// than the grid's spacing).
fn sees_box(camera: &Camera, (w, h): (u32, u32), g: &Geometry) -> bool {
    if camera.validate().is_err() {
        return true;
    }
    let index_from_world = g.index_from_world();
    let hi = g.index_max();
    let rays = camera.rays(w, h);
    const N: u64 = 32;
    for j in 0..=N {
        for i in 0..=N {
            let x = (i * (w as u64 - 1) / N) as u32;
            let y = (j * (h as u64 - 1) / N) as u32;
            let r = rays.ray(x, y);
            let o = index_from_world.transform_point3(r.origin);
            let d = index_from_world.transform_vector3(r.direction);
            if clip_to_box(o, d, hi).is_some() {
                return true;
            }
        }
    }
    let forward = (camera.focal_point - camera.position).normalize();
    let right = forward.cross(camera.up).normalize();
    let up = right.cross(forward);
    let aspect = w as f64 / h as f64;
    let mut points = box_corners(g);
    points.push(g.world_from_index().transform_point3(0.5 * hi));
    points.iter().any(|p| {
        let v = *p - camera.position;
        let z = v.dot(forward);
        let (half_h, depth) = match camera.projection {
            Projection::Perspective => ((camera.fov_degrees.to_radians() * 0.5).tan(), z),
            Projection::Orthographic => (camera.parallel_scale, 1.0),
        };
        z > 0.0
            && (v.dot(right) / (depth * half_h * aspect)).abs() <= 1.0
            && (v.dot(up) / (depth * half_h)).abs() <= 1.0
    })
}

/// A number as short as it reads well.
fn num(v: f64) -> String {
    format!("{}", (v * 1e6).round() / 1e6)
}

fn vec3(v: DVec3) -> String {
    format!("({}, {}, {})", num(v.x), num(v.y), num(v.z))
}

/// Frame numbers as runs (`0-3, 7, 9-12`), the first few runs.
fn frame_list(frames: &[i64]) -> String {
    crate::anim::frames::runs(frames, 8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eight_bit_colours_and_frame_runs() {
        assert!(looks_8bit(&[255.0, 128.0, 0.0]));
        assert!(!looks_8bit(&[1.0, 0.5, 0.0]));
        assert!(!looks_8bit(&[2.5, 1.0, 0.0]));
        assert!(!looks_8bit(&[300.0, 1.0, 0.0]));
        assert_eq!(frame_list(&[0, 1, 2, 5, 7, 8]), "0-2, 5, 7-8");
    }

    #[test]
    fn a_camera_looking_away_sees_no_box() {
        let g = Geometry::new([3, 3, 3], DVec3::splat(-1.0), DVec3::ONE);
        let mut c = Camera {
            projection: Projection::Perspective,
            position: DVec3::new(0.0, 0.0, 5.0),
            focal_point: DVec3::ZERO,
            up: DVec3::Y,
            fov_degrees: 30.0,
            parallel_scale: 1.0,
        };
        assert!(sees_box(&c, (64, 48), &g));
        c.focal_point = DVec3::new(0.0, 0.0, 10.0);
        assert!(!sees_box(&c, (64, 48), &g));
        // A box far smaller than the ray grid's spacing is seen by its projected corners.
        let tiny = Geometry::new([2, 2, 2], DVec3::new(0.31, 0.17, 0.0), DVec3::splat(1e-4));
        c.focal_point = DVec3::ZERO;
        assert!(sees_box(&c, (64, 48), &tiny));
        c.projection = Projection::Orthographic;
        assert!(sees_box(&c, (64, 48), &tiny));
    }
}
