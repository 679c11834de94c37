//! One ray in VTK's fixed-point voxel coordinates: clipped to the shrunken box and the clip
//! planes, its samples anchored at the near plane, and cast with integer compositing and
//! early termination.

use super::*;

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
        pull_inside(start, dir, b, true);
    }
    if outside(*start) {
        return false;
    }
    if outside(*end) {
        pull_inside(end, dir, b, false);
    }
    let off = (*end - *start) * 0.001;
    *start += off;
    *end -= off;
    if outside(*end) {
        return false;
    }
    !(0..3).any(|a| (end[a] - start[a]) * dir[a] < 0.0)
}

/// VTK's per-axis correction of a ray end outside `bounds`: on each axis where `p` is not
/// 0.01 voxel inside, move it along the ray to that distance, forward for the start
/// (`forward`) and backward for the end; a move the other way is not taken.
fn pull_inside(p: &mut Vec3, dir: Vec3, b: [f32; 6], forward: bool) {
    for a in 0..3 {
        let diff = if p[a] < b[2 * a] + 0.01 {
            (b[2 * a] + 0.01) - p[a]
        } else if p[a] > b[2 * a + 1] - 0.01 {
            (b[2 * a + 1] - 0.01) - p[a]
        } else {
            0.0
        };
        if diff != 0.0 {
            let t = match (dir[a] != 0.0, forward) {
                (true, _) => diff / dir[a],
                (false, true) => -1.0,
                (false, false) => 1.0,
            };
            if (forward && t > 0.0) || (!forward && t < 0.0) {
                *p += dir * t;
            }
        }
    }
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

/// Everything a ray needs.
pub(super) struct Caster<'a> {
    pub(super) dims: [usize; 3],
    pub(super) index: &'a [u16],
    pub(super) normals: Option<&'a [u16]>,
    pub(super) shade: Option<&'a ShadeTables>,
    pub(super) tables: &'a Tables,
    pub(super) blend: Blend,
    pub(super) nearest: bool,
}

impl Caster<'_> {
    #[inline]
    fn lin(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    /// The ray's 15-bit premultiplied RGBA and the sample number of the first visible sample.
    pub(super) fn cast(&self, ray: &FixedRay) -> ([u32; 4], Option<u32>) {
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
        // VTK's nearest-neighbour composite loops (additive included) advance only while
        // `k < numSteps - 1` (`VTKKWRCHelper_MoveToNextSampleNN`, `...ShadeNN`): their last
        // sample repeats the one before. Its MIP loops and the trilinear ones advance always.
        let last_repeats = self.nearest && !mip;
        for k in 0..ray.steps {
            if k > 0 && !(last_repeats && k + 1 == ray.steps) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::vtk::tests::tf;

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

    /// VTK's nearest-neighbour composite and additive loops do not advance to their last
    /// sample (it repeats the one before); its MIP loop and trilinear interpolation do.
    #[test]
    fn nearest_neighbour_repeats_the_sample_before_the_last() {
        // Visible only at x >= 6: samples at 0.5 + 0.9 k (k = 0..7) are in the cells
        // 0, 1, 2, 3, 4, 5, 5, 6, so only the last one would see it.
        let t = tf(
            &[(0.0, [1.0, 1.0, 1.0])],
            &[(0.0, [0.0]), (0.5, [0.0]), (0.5, [0.8]), (1.0, [0.8])],
            1.0,
        );
        let dims = [8, 2, 2];
        let index: Vec<u16> = (0..32)
            .map(|n| if n % 8 >= 6 { 32767 } else { 0 })
            .collect();
        let ray = FixedRay {
            pos: [
                (0.5 * FP_SCALE) as u32,
                (0.5 * FP_SCALE) as u32,
                (0.5 * FP_SCALE) as u32,
            ],
            dir: [(0.9 * FP_SCALE) as u32, 0, 0],
            negative: [false; 3],
            steps: 8,
            first: 0,
        };
        let alpha = |blend: Blend, nearest: bool| {
            let tables = Tables::new((0.0, 1.0), false, &t, blend, 1.0);
            let caster = Caster {
                dims,
                index: &index,
                normals: None,
                shade: None,
                tables: &tables,
                blend,
                nearest,
            };
            caster.cast(&ray).0[3]
        };
        assert_eq!(alpha(Blend::Composite, true), 0);
        assert_eq!(alpha(Blend::Additive, true), 0);
        assert!(alpha(Blend::Maximum, true) > 0);
        assert!(alpha(Blend::Composite, false) > 0);
        // With one sample more, the last but one reaches x = 6.8 and the last repeats it:
        // composited twice.
        let longer = FixedRay { steps: 9, ..ray };
        let tables = Tables::new((0.0, 1.0), false, &t, Blend::Composite, 1.0);
        let caster = Caster {
            dims,
            index: &index,
            normals: None,
            shade: None,
            tables: &tables,
            blend: Blend::Composite,
            nearest: true,
        };
        let a = tables.opacity[32767] as u32;
        let mut remaining = 0x7fffu32;
        for _ in 0..2 {
            remaining = (remaining * (!a & FP_MASK) + 0x7fff) >> FP_SHIFT;
        }
        assert_eq!(caster.cast(&longer).0[3], !remaining & FP_MASK);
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
