//! VTK's view: the in-use image rectangle, and per image row the columns that are cast (the
//! rest is the rim VTK leaves uncast).

use super::*;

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
