//! Overlays composited with the volume in depth order along each ray: scalar-range
//! clipping (which values may contribute), slices (planes colour-mapped by the sampled
//! value, with optional contour lines) and isosurfaces (hit exactly within each trilinear
//! cell as the root of the cubic along the ray).
//!
//! In: the resolved overlay settings of a frame and per-ray geometry. Out: surface hits
//! (distance, premultiplied colour, opacity) that the renderer interleaves with the
//! volume integral.

use crate::transfer::Piecewise;
use crate::volume::grid::Field;
use crate::volume::macrocells::Macrocells;
use glam::{DVec3, Vec3};

/// Scalar-range clipping: only values inside one of the ranges contribute; outside, the
/// weight ramps down linearly over `soft` (0 = a hard cut).
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarClip {
    pub ranges: Vec<(f32, f32)>,
    pub soft: f32,
    /// Also hide slice pixels whose value is clipped.
    pub slices: bool,
}

impl ScalarClip {
    /// The factor (0..=1) on the extinction of a sample of value `v`.
    #[inline]
    pub fn weight(&self, v: f32) -> f32 {
        let mut w = 0.0f32;
        for &(lo, hi) in &self.ranges {
            let d = if v < lo {
                lo - v
            } else if v > hi {
                v - hi
            } else {
                0.0
            };
            let this = if d == 0.0 {
                1.0
            } else if self.soft > 0.0 {
                (1.0 - d / self.soft).max(0.0)
            } else {
                0.0
            };
            w = w.max(this);
        }
        w
    }

    /// Whether one range holds every value in `[lo, hi]` strictly inside (so it never clips
    /// a sample there, and no range boundary is crossed).
    pub fn keeps_all_of(&self, lo: f32, hi: f32) -> bool {
        self.ranges.iter().any(|&(a, b)| a < lo && hi < b)
    }

    /// The value ranges with non-zero weight.
    pub fn support(&self) -> Vec<(f32, f32)> {
        self.ranges
            .iter()
            .map(|&(lo, hi)| (lo - self.soft, hi + self.soft))
            .collect()
    }
}

/// A named or user colour map over [0, 1], in linear RGB.
#[derive(Clone, Debug, PartialEq)]
pub struct Colormap(pub Piecewise<3>);

/// Matplotlib's viridis and magma (sampled), Moreland's cool-warm, and gray, as sRGB
/// control points; converted to linear RGB when built.
const VIRIDIS: &[[f64; 4]] = &[
    [0.0, 0.267004, 0.004874, 0.329415],
    [0.125, 0.282623, 0.140926, 0.457517],
    [0.25, 0.253935, 0.265254, 0.529983],
    [0.375, 0.206756, 0.371758, 0.553117],
    [0.5, 0.163625, 0.471133, 0.558148],
    [0.625, 0.127568, 0.566949, 0.550556],
    [0.75, 0.134692, 0.658636, 0.517649],
    [0.875, 0.477504, 0.821444, 0.318195],
    [1.0, 0.993248, 0.906157, 0.143936],
];
const MAGMA: &[[f64; 4]] = &[
    [0.0, 0.001462, 0.000466, 0.013866],
    [0.125, 0.078815, 0.054184, 0.211667],
    [0.25, 0.232077, 0.059889, 0.437695],
    [0.375, 0.390384, 0.100379, 0.501864],
    [0.5, 0.550287, 0.161158, 0.505719],
    [0.625, 0.716387, 0.214982, 0.47529],
    [0.75, 0.868793, 0.287728, 0.409303],
    [0.875, 0.967671, 0.439703, 0.35981],
    [1.0, 0.987053, 0.991438, 0.749504],
];
const COOL_WARM: &[[f64; 4]] = &[
    [0.0, 0.230, 0.299, 0.754],
    [0.25, 0.552, 0.690, 0.996],
    [0.5, 0.865, 0.865, 0.865],
    [0.75, 0.958, 0.604, 0.482],
    [1.0, 0.706, 0.016, 0.150],
];
const GRAY: &[[f64; 4]] = &[[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]];

/// The names [`Colormap::named`] knows.
pub const COLORMAP_NAMES: &[&str] = &["viridis", "magma", "gray", "cool-warm"];

impl Colormap {
    pub fn named(name: &str) -> Option<Colormap> {
        let table = match name {
            "viridis" => VIRIDIS,
            "magma" => MAGMA,
            "gray" => GRAY,
            "cool-warm" => COOL_WARM,
            _ => return None,
        };
        Some(Colormap::from_srgb(table).expect("built-in tables are valid"))
    }

    /// A map from `[t, r, g, b]` rows with t in [0, 1] increasing and sRGB colours.
    pub fn from_srgb(rows: &[[f64; 4]]) -> Result<Colormap, String> {
        let nodes: Vec<(f64, [f64; 3])> = rows
            .iter()
            .map(|r| {
                (
                    r[0],
                    [
                        srgb_to_linear(r[1]),
                        srgb_to_linear(r[2]),
                        srgb_to_linear(r[3]),
                    ],
                )
            })
            .collect();
        Piecewise::new(&nodes).map(Colormap)
    }

    #[inline]
    pub fn eval(&self, t: f32) -> Vec3 {
        Vec3::from_array(self.0.eval(t.clamp(0.0, 1.0)))
    }
}

fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Contour lines drawn on a slice every `interval` in value, `width` world units wide.
#[derive(Clone, Debug, PartialEq)]
pub struct Contours {
    pub interval: f32,
    pub width: f32,
    pub color: Vec3,
}

/// A plane through the volume, colour-mapped by the sampled value.
#[derive(Clone, Debug, PartialEq)]
pub struct Slice {
    pub origin: DVec3,
    /// Unit normal.
    pub normal: DVec3,
    pub colormap: Colormap,
    /// The value range spread over the colour map.
    pub range: (f32, f32),
    pub opacity: f32,
    pub contours: Option<Contours>,
}

impl Slice {
    /// Ray distance of the plane, if the ray is not parallel to it.
    #[inline]
    pub fn hit(&self, origin: DVec3, dir: DVec3) -> Option<f64> {
        let rate = dir.dot(self.normal);
        (rate != 0.0).then(|| (self.origin - origin).dot(self.normal) / rate)
    }

    /// Colour and opacity of the slice where the value is `v` and the world gradient `g`.
    pub fn shade(&self, v: f32, g: Vec3) -> (Vec3, f32) {
        let (lo, hi) = self.range;
        let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
        let mut color = self.colormap.eval(t);
        if let Some(c) = &self.contours {
            let n = self.normal.as_vec3();
            let in_plane = (g - n * g.dot(n)).length();
            let nearest = (v / c.interval).round() * c.interval;
            let distance = if in_plane > 0.0 {
                (v - nearest).abs() / in_plane
            } else {
                f32::INFINITY
            };
            if distance <= 0.5 * c.width {
                color = c.color;
            }
        }
        (color, self.opacity)
    }
}

/// An isosurface of the trilinear field.
#[derive(Clone, Debug, PartialEq)]
pub struct Isosurface {
    pub value: f32,
    pub color: Vec3,
    pub opacity: f32,
}

/// Everything overlaid on the volume in one frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overlays {
    pub scalar_clip: Option<ScalarClip>,
    pub slices: Vec<Slice>,
    pub isosurfaces: Vec<Isosurface>,
}

impl Overlays {
    /// These overlays without a scalar clip that keeps every value a sample of the volume
    /// can take (`values`; None when unknown): such a clip costs time and changes nothing.
    pub fn without_unused_clip(
        &self,
        values: Option<(f32, f32)>,
    ) -> std::borrow::Cow<'_, Overlays> {
        match (&self.scalar_clip, values) {
            (Some(c), Some((lo, hi))) if c.keeps_all_of(lo, hi) => {
                std::borrow::Cow::Owned(Overlays {
                    scalar_clip: None,
                    ..self.clone()
                })
            }
            _ => std::borrow::Cow::Borrowed(self),
        }
    }

    /// Whether rays must look for surface hits: slices, isosurfaces, or the boundaries
    /// of hard scalar clip ranges (which split segments so clipping is exact).
    pub fn has_surfaces(&self) -> bool {
        let hard_clip = self.scalar_clip.as_ref().is_some_and(|c| c.soft == 0.0);
        !self.slices.is_empty() || !self.isosurfaces.is_empty() || hard_clip
    }
}

/// The cubic `c[0] + c[1] t + c[2] t^2 + c[3] t^3` of a trilinear cell along a ray: the
/// cell's corner values `v[i + 2j + 4k]`, the ray's start `u0` in cell coordinates
/// ([0, 1]^3) and direction `du` (per unit t).
pub fn cell_cubic(v: &[f64; 8], u0: DVec3, du: DVec3) -> [f64; 4] {
    let a0 = v[0];
    let a1 = v[1] - v[0];
    let a2 = v[2] - v[0];
    let a3 = v[4] - v[0];
    let a4 = v[3] - v[1] - v[2] + v[0];
    let a5 = v[6] - v[2] - v[4] + v[0];
    let a6 = v[5] - v[1] - v[4] + v[0];
    let a7 = v[7] - v[3] - v[5] - v[6] + v[1] + v[2] + v[4] - v[0];
    let (x, y, z) = ([u0.x, du.x], [u0.y, du.y], [u0.z, du.z]);
    let mul = |p: [f64; 2], q: [f64; 2]| [p[0] * q[0], p[0] * q[1] + p[1] * q[0], p[1] * q[1]];
    let xy = mul(x, y);
    let yz = mul(y, z);
    let xz = mul(x, z);
    let xyz = [
        xy[0] * z[0],
        xy[0] * z[1] + xy[1] * z[0],
        xy[1] * z[1] + xy[2] * z[0],
        xy[2] * z[1],
    ];
    [
        a0 + a1 * x[0] + a2 * y[0] + a3 * z[0] + a4 * xy[0] + a5 * yz[0] + a6 * xz[0] + a7 * xyz[0],
        a1 * x[1] + a2 * y[1] + a3 * z[1] + a4 * xy[1] + a5 * yz[1] + a6 * xz[1] + a7 * xyz[1],
        a4 * xy[2] + a5 * yz[2] + a6 * xz[2] + a7 * xyz[2],
        a7 * xyz[3],
    ]
}

/// Gradient of the trilinear interpolant of a cell at cell coordinates `u`.
pub fn cell_gradient(v: &[f64; 8], u: DVec3) -> DVec3 {
    let l = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let (x, y, z) = (u.x, u.y, u.z);
    let dx = l(
        l(v[1] - v[0], v[3] - v[2], y),
        l(v[5] - v[4], v[7] - v[6], y),
        z,
    );
    let dy = l(
        l(v[2] - v[0], v[3] - v[1], x),
        l(v[6] - v[4], v[7] - v[5], x),
        z,
    );
    let dz = l(
        l(v[4] - v[0], v[5] - v[1], x),
        l(v[6] - v[2], v[7] - v[3], x),
        y,
    );
    DVec3::new(dx, dy, dz)
}

/// The roots of the cubic `c` in `[ta, tb]`, ascending. The interval is split at the
/// extrema (roots of the derivative), so every sign change is bracketed however thin
/// the feature; each bracket is refined by bisection to `tolerance` in t.
pub fn cubic_roots(c: [f64; 4], ta: f64, tb: f64, tolerance: f64) -> Vec<f64> {
    let f = |t: f64| {
        let v = ((c[3] * t + c[2]) * t + c[1]) * t + c[0];
        // Within rounding of zero counts as zero, so a root on a face shared by two
        // cells is found in at least one of them.
        let scale =
            ((c[3].abs() * t.abs() + c[2].abs()) * t.abs() + c[1].abs()) * t.abs() + c[0].abs();
        if v.abs() <= 1e-13 * scale {
            0.0
        } else {
            v
        }
    };
    let mut cuts = vec![ta];
    // f' = c1 + 2 c2 t + 3 c3 t^2.
    let (qa, qb, qc) = (3.0 * c[3], 2.0 * c[2], c[1]);
    let mut extrema = Vec::with_capacity(2);
    if qa.abs() > 1e-300 {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            let s = disc.sqrt();
            let q = -0.5 * (qb + qb.signum() * s);
            extrema.push(q / qa);
            if q != 0.0 {
                extrema.push(qc / q);
            }
        }
    } else if qb.abs() > 1e-300 {
        extrema.push(-qc / qb);
    }
    extrema.sort_by(f64::total_cmp);
    cuts.extend(extrema.into_iter().filter(|&t| t > ta && t < tb));
    cuts.push(tb);
    let mut roots = Vec::new();
    for w in cuts.windows(2) {
        let (mut lo, mut hi) = (w[0], w[1]);
        let (flo, fhi) = (f(lo), f(hi));
        if flo == 0.0 {
            if roots.last() != Some(&lo) {
                roots.push(lo);
            }
            continue;
        }
        if flo.signum() == fhi.signum() {
            continue;
        }
        let rising = fhi > flo;
        while hi - lo > tolerance {
            let mid = 0.5 * (lo + hi);
            if (f(mid) > 0.0) == rising {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        roots.push(0.5 * (lo + hi));
    }
    if f(tb) == 0.0 && roots.last() != Some(&tb) {
        roots.push(tb);
    }
    roots
}

/// Walks the cells of a grid (`dims` points) crossed by the index-space ray
/// `o + t d` for t in `[t0, t1]`, calling `visit(cell, t_enter, t_exit)` in order
/// until it returns false (Amanatides & Woo).
pub fn walk_cells(
    dims: [usize; 3],
    o: DVec3,
    d: DVec3,
    t0: f64,
    t1: f64,
    mut visit: impl FnMut([usize; 3], f64, f64) -> bool,
) {
    if dims.iter().any(|&n| n < 2) || !(t1 > t0) {
        return;
    }
    let last = [dims[0] - 2, dims[1] - 2, dims[2] - 2];
    let start = o + d * t0;
    let mut cell = [0usize; 3];
    let mut step = [0i64; 3];
    let mut t_next = [f64::INFINITY; 3];
    let mut t_delta = [f64::INFINITY; 3];
    for a in 0..3 {
        let c = (start[a].floor().max(0.0) as usize).min(last[a]);
        cell[a] = c;
        if d[a] > 0.0 {
            step[a] = 1;
            t_delta[a] = 1.0 / d[a];
            t_next[a] = t0 + ((c + 1) as f64 - start[a]) / d[a];
        } else if d[a] < 0.0 {
            step[a] = -1;
            t_delta[a] = -1.0 / d[a];
            t_next[a] = t0 + (c as f64 - start[a]) / d[a];
        }
    }
    let mut t = t0;
    loop {
        let a = (0..3)
            .min_by(|&i, &j| t_next[i].total_cmp(&t_next[j]))
            .expect("three axes");
        let exit = t_next[a].min(t1);
        if exit > t && !visit(cell, t, exit) {
            return;
        }
        if t_next[a] >= t1 {
            return;
        }
        t = t_next[a];
        let next = cell[a] as i64 + step[a];
        if next < 0 || next > last[a] as i64 {
            return;
        }
        cell[a] = next as usize;
        t_next[a] += t_delta[a];
    }
}

/// Where the index-space ray `o + t d`, over the intervals `runs` (in order, disjoint),
/// crosses any of `values` of `field`, in order of t: `visit(t, k, gradient)` with the
/// index k of the value and the field's index-space gradient there, until it returns false.
/// On a grid, the exact roots of the trilinear cubic in every cell crossed ([`walk_cells`],
/// [`cubic_roots`] to `tolerance`), skipping cells whose macrocell range (`ranges`) holds
/// none of the values; without cells, sign changes bracketed every `h` and bisected.
/// Crossings at one t keep the order of `values`; a value's crossings within `tolerance` of
/// each other (a root on the face two cells or two runs share, found in both) are visited
/// once.
#[allow(clippy::too_many_arguments)]
pub fn crossings<F: Field>(
    field: &F,
    ranges: Option<&Macrocells>,
    (o, d): (DVec3, DVec3),
    runs: impl IntoIterator<Item = (f64, f64)>,
    values: &[f64],
    h: f64,
    tolerance: f64,
    mut visit: impl FnMut(f64, usize, Vec3) -> bool,
) {
    let mut found: Vec<(f64, usize, Vec3)> = Vec::new();
    // A root on a face shared by two cells is found in both: visited once.
    let mut last: Option<(f64, usize)> = None;
    let mut visit_found = |found: &mut Vec<(f64, usize, Vec3)>| {
        found.sort_by(|a, b| a.0.total_cmp(&b.0));
        let go_on = found.iter().all(|&(t, k, g)| {
            let again = last.is_some_and(|(s, j)| j == k && (t - s).abs() <= tolerance);
            last = Some((t, k));
            again || visit(t, k, g)
        });
        found.clear();
        go_on
    };
    for (t0, t1) in runs {
        match field.grid_dims() {
            Some(dims) => {
                let mut go_on = true;
                walk_cells(dims, o, d, t0, t1, |cell, ta, tb| {
                    // Macrocells first: most cells cannot hold any of the values.
                    if let Some(cells) = ranges {
                        let corner = Vec3::new(cell[0] as f32, cell[1] as f32, cell[2] as f32);
                        let (lo, hi) = cells.range_at(corner);
                        if !values.iter().any(|&v| v >= lo as f64 && v <= hi as f64) {
                            return true;
                        }
                    }
                    let v = field.cell(cell);
                    let (lo, hi) = v
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                            (a.min(x), b.max(x))
                        });
                    let base = DVec3::new(cell[0] as f64, cell[1] as f64, cell[2] as f64);
                    for (k, &value) in values.iter().enumerate() {
                        if !(value >= lo && value <= hi) {
                            continue;
                        }
                        let mut c = cell_cubic(&v, o - base, d);
                        c[0] -= value;
                        for t in cubic_roots(c, ta, tb, tolerance) {
                            let u = o + d * t - base;
                            found.push((t, k, cell_gradient(&v, u).as_vec3()));
                        }
                    }
                    go_on = visit_found(&mut found);
                    go_on
                });
                if !go_on {
                    return;
                }
            }
            None => {
                let at = |t: f64| (o + d * t).as_vec3();
                let n = ((t1 - t0) / h).ceil().max(1.0) as u64;
                let mut ta = t0;
                let mut va = field.sample(at(t0)) as f64;
                for step in 1..=n {
                    let tb = (t0 + step as f64 * h).min(t1);
                    let vb = field.sample(at(tb)) as f64;
                    for (k, &value) in values.iter().enumerate() {
                        let (fa, fb) = (va - value, vb - value);
                        if fa.signum() != fb.signum() && fa.is_finite() && fb.is_finite() {
                            let f = |t: f64| field.sample(at(t)) as f64 - value;
                            let (mut lo, mut hi) = (ta, tb);
                            while hi - lo > tolerance {
                                let mid = 0.5 * (lo + hi);
                                if (f(mid) > 0.0) == (fb > 0.0) {
                                    hi = mid
                                } else {
                                    lo = mid
                                }
                            }
                            let t = 0.5 * (lo + hi);
                            found.push((t, k, field.gradient(at(t))));
                        }
                    }
                    if !visit_found(&mut found) {
                        return;
                    }
                    (ta, va) = (tb, vb);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_clip_weights() {
        let c = ScalarClip {
            ranges: vec![(0.2, 0.4), (0.8, 0.9)],
            soft: 0.0,
            slices: false,
        };
        assert_eq!(
            [
                c.weight(0.1),
                c.weight(0.2),
                c.weight(0.3),
                c.weight(0.5),
                c.weight(0.85)
            ],
            [0.0, 1.0, 1.0, 0.0, 1.0]
        );
        let soft = ScalarClip { soft: 0.1, ..c };
        assert!((soft.weight(0.45) - 0.5).abs() < 1e-6);
        assert_eq!(soft.weight(0.6), 0.0);
    }

    #[test]
    fn cubic_of_a_cell_matches_trilinear_along_the_ray() {
        let v = [0.3, -1.0, 2.0, 0.5, 1.5, -0.25, 0.75, 3.0];
        let (u0, du) = (DVec3::new(0.1, 0.2, 0.3), DVec3::new(0.3, 0.25, -0.2));
        let c = cell_cubic(&v, u0, du);
        let tri = |u: DVec3| {
            let l = |a: f64, b: f64, t: f64| a + (b - a) * t;
            l(
                l(l(v[0], v[1], u.x), l(v[2], v[3], u.x), u.y),
                l(l(v[4], v[5], u.x), l(v[6], v[7], u.x), u.y),
                u.z,
            )
        };
        for t in [0.0, 0.4, 1.0, 1.3] {
            let want = tri(u0 + du * t);
            let got = ((c[3] * t + c[2]) * t + c[1]) * t + c[0];
            assert!((got - want).abs() < 1e-12, "t = {t}: {got} vs {want}");
        }
        // The analytic gradient against central differences.
        let u = DVec3::new(0.4, 0.6, 0.2);
        let g = cell_gradient(&v, u);
        let h = 1e-6;
        for a in 0..3 {
            let mut e = DVec3::ZERO;
            e[a] = h;
            assert!((g[a] - (tri(u + e) - tri(u - e)) / (2.0 * h)).abs() < 1e-6);
        }
    }

    #[test]
    fn cubic_roots_find_every_crossing_including_thin_ones() {
        // (t - 0.2)(t - 0.21)(t - 0.9): two roots 0.01 apart.
        let c = [
            -0.2 * 0.21 * 0.9,
            0.2 * 0.21 + 0.2 * 0.9 + 0.21 * 0.9,
            -(0.2 + 0.21 + 0.9),
            1.0,
        ];
        let r = cubic_roots(c, 0.0, 1.0, 1e-12);
        assert_eq!(r.len(), 3, "{r:?}");
        for (got, want) in r.iter().zip([0.2, 0.21, 0.9]) {
            assert!((got - want).abs() < 1e-10);
        }
        assert!(cubic_roots([1.0, 0.0, 0.0, 0.0], 0.0, 1.0, 1e-12).is_empty());
    }

    #[test]
    fn cell_walk_visits_cells_in_order() {
        let mut seen = Vec::new();
        walk_cells(
            [4, 3, 3],
            DVec3::new(-0.5, 0.5, 0.5),
            DVec3::new(1.0, 0.0, 0.0),
            0.5,
            3.5,
            |c, a, b| {
                seen.push((c, a, b));
                true
            },
        );
        assert_eq!(
            seen,
            vec![
                ([0, 0, 0], 0.5, 1.5),
                ([1, 0, 0], 1.5, 2.5),
                ([2, 0, 0], 2.5, 3.5)
            ]
        );
    }

    #[test]
    fn colormaps_end_points_and_slice_contours() {
        let gray = Colormap::named("gray").unwrap();
        assert_eq!(gray.eval(0.0), Vec3::ZERO);
        assert_eq!(gray.eval(1.0), Vec3::ONE);
        for n in COLORMAP_NAMES {
            assert!(Colormap::named(n).is_some());
        }
        let slice = Slice {
            origin: DVec3::ZERO,
            normal: DVec3::Z,
            colormap: gray,
            range: (0.0, 2.0),
            opacity: 1.0,
            contours: Some(Contours {
                interval: 0.5,
                width: 0.1,
                color: Vec3::new(1.0, 0.0, 0.0),
            }),
        };
        // |grad| 1 in the plane: 0.52 is 0.02 world units from the 0.5 contour.
        assert_eq!(slice.shade(0.52, Vec3::X).0, Vec3::new(1.0, 0.0, 0.0));
        let (c, a) = slice.shade(0.7, Vec3::X);
        assert_eq!(a, 1.0);
        // Control points are converted from sRGB; between them the map is linear in
        // linear RGB (gray's two points are 0 and 1 in both).
        assert!((c.x - 0.35).abs() < 1e-6);
        assert!(
            (Colormap::named("viridis").unwrap().eval(0.5).y as f64 - srgb_to_linear(0.471133))
                .abs()
                < 1e-6
        );
    }
}
