//! Split frames: the volume's index box cut into `N` bricks, which samples of a ray brick
//! `I` owns, what a split frame refuses, and the depth-ordered compositing of the parts
//! back into one frame (`render --bricks N --brick I`, `volbatch composite`; docs/farm.md).
//!
//! A sample belongs to the brick that holds its index-space position (each brick half-open,
//! `lo <= p < hi`, the outer faces unbounded), evaluated on the very `f32` point the sampler
//! reads. Every process computes the ray's lattice over the whole volume, so the bricks'
//! samples partition the single-process ray's samples exactly, and a part composites only
//! its own, in the same order.

use crate::render::film::{Film, Pixel};
use crate::render::settings::{Blend, Compat, Integrator, OpticalModel};
use crate::render::RenderSpec;
use glam::{DVec3, Vec3};

/// Brick `index` of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Brick {
    pub index: u32,
    pub count: u32,
}

impl Brick {
    /// `I/N` (0 <= I < N).
    pub fn parse(text: &str) -> Result<Brick, String> {
        let (i, n) = text
            .split_once('/')
            .ok_or_else(|| format!("`{text}` is not I/N"))?;
        let parse = |s: &str, what: &str| {
            s.trim()
                .parse::<u32>()
                .map_err(|_| format!("`{text}`: {what} `{s}` is not a whole number"))
        };
        Brick::new(parse(i, "index")?, parse(n, "count")?)
    }

    pub fn new(index: u32, count: u32) -> Result<Brick, String> {
        if count == 0 {
            return Err("the brick count must be at least 1".into());
        }
        if index >= count {
            return Err(format!(
                "brick {index} of {count} does not exist: bricks are numbered 0 to {}",
                count - 1
            ));
        }
        Ok(Brick { index, count })
    }

    /// The part's file tag (`.brick-3-of-8`).
    pub fn tag(&self) -> String {
        format!(".brick-{}-of-{}", self.index, self.count)
    }

    /// How many bricks along x, y and z: `count`'s prime factors, largest first, each
    /// given to the axis whose bricks are longest (in voxels of `index_max`, ties to the
    /// lower axis), so that bricks stay near cubes, as MPI_Dims_create does.
    pub fn grid(count: u32, index_max: DVec3) -> [u32; 3] {
        let mut factors = Vec::new();
        let (mut n, mut p) = (count, 2);
        while n > 1 {
            if n % p == 0 {
                factors.push(p);
                n /= p;
            } else {
                p += 1;
            }
        }
        let mut grid = [1u32; 3];
        for f in factors.into_iter().rev() {
            let extent = |a: usize| index_max[a] / grid[a] as f64;
            let a = (0..3).fold(0, |best, a| if extent(a) > extent(best) { a } else { best });
            grid[a] *= f;
        }
        grid
    }

    /// The brick's bounds in the index space of a volume whose box is `[0, index_max]`.
    /// Cuts lie on whole voxel indices (`round(k * index_max / n)`), so every process
    /// computes the same planes.
    pub fn bounds(&self, index_max: DVec3) -> Result<BrickBounds, String> {
        let grid = Brick::grid(self.count, index_max);
        let cells = index_max.floor();
        if (0..3).any(|a| grid[a] > 1 && grid[a] as f64 > cells[a]) {
            return Err(format!(
                "{} bricks need {}x{}x{} bricks, more than the volume's {}x{}x{} cells",
                self.count, grid[0], grid[1], grid[2], cells.x, cells.y, cells.z
            ));
        }
        let at = [
            self.index % grid[0],
            (self.index / grid[0]) % grid[1],
            self.index / (grid[0] * grid[1]),
        ];
        let cut = |a: usize, k: u32| (k as f64 * index_max[a] / grid[a] as f64).round() as f32;
        let mut lo = Vec3::splat(f32::NEG_INFINITY);
        let mut hi = Vec3::splat(f32::INFINITY);
        for a in 0..3 {
            if at[a] > 0 {
                lo[a] = cut(a, at[a]);
            }
            if at[a] + 1 < grid[a] {
                hi[a] = cut(a, at[a] + 1);
            }
        }
        Ok(BrickBounds { lo, hi })
    }
}

/// A brick in index space: the points `lo <= p < hi` (per axis; infinite outer faces).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrickBounds {
    pub lo: Vec3,
    pub hi: Vec3,
}

impl BrickBounds {
    /// A brick that owns no point.
    pub const EMPTY: BrickBounds = BrickBounds {
        lo: Vec3::INFINITY,
        hi: Vec3::NEG_INFINITY,
    };

    #[inline]
    pub fn owns(&self, p: Vec3) -> bool {
        p.cmpge(self.lo).all() && p.cmplt(self.hi).all()
    }

    /// The samples `k` in `0..n` whose point `at(k)` the brick owns: one run, since each
    /// coordinate of the points is monotone in `k` along a ray. Found per cut axis by
    /// bisection on the exact points, so neighbouring bricks' runs meet without a gap or
    /// an overlap.
    pub fn owned_run(&self, n: u64, at: impl Fn(u64) -> Vec3) -> std::ops::Range<u64> {
        if n == 0 {
            return 0..0;
        }
        let (first, last) = (at(0), at(n - 1));
        let (mut a, mut b) = (0, n);
        for axis in 0..3 {
            let (lo, hi) = (self.lo[axis], self.hi[axis]);
            if lo == f32::NEG_INFINITY && hi == f32::INFINITY {
                continue;
            }
            let c = |k: u64| at(k)[axis];
            // The first k for which `pred` holds, `pred` false then true over 0..n.
            let first_true = |pred: &dyn Fn(u64) -> bool| {
                let (mut l, mut r) = (0u64, n);
                while l < r {
                    let m = l + (r - l) / 2;
                    if pred(m) {
                        r = m;
                    } else {
                        l = m + 1;
                    }
                }
                l
            };
            let (start, end) = if first[axis] <= last[axis] {
                (first_true(&|k| c(k) >= lo), first_true(&|k| c(k) >= hi))
            } else {
                (first_true(&|k| c(k) < hi), first_true(&|k| c(k) < lo))
            };
            a = a.max(start);
            b = b.min(end);
        }
        a..b.max(a)
    }

    /// Where the ray `origin + t dir` (index space) enters the brick within `[t0, t1]`
    /// (infinite if it does not).
    pub fn entry(&self, origin: DVec3, dir: DVec3, t0: f64, t1: f64) -> f64 {
        let (mut ta, mut tb) = (t0, t1);
        for a in 0..3 {
            let (lo, hi) = (self.lo[a] as f64, self.hi[a] as f64);
            if dir[a] == 0.0 {
                if origin[a] < lo || origin[a] >= hi {
                    return f64::INFINITY;
                }
                continue;
            }
            let (u, v) = ((lo - origin[a]) / dir[a], (hi - origin[a]) / dir[a]);
            let (near, far) = if u <= v { (u, v) } else { (v, u) };
            ta = ta.max(near);
            tb = tb.min(far);
        }
        if ta <= tb {
            ta
        } else {
            f64::INFINITY
        }
    }
}

/// Why `spec` cannot render a split frame (None: it can). Each part sees only the light
/// and samples of its own brick.
pub fn refusal(spec: &RenderSpec) -> Option<String> {
    let s = &spec.settings;
    if s.compat == Compat::Vtk {
        return Some(
            "compat = \"vtk\" follows VTK's whole-ray caster; split frames use the native one"
                .into(),
        );
    }
    match s.model {
        OpticalModel::MultipleScattering => {
            return Some(
                "multiple scattering's paths cross bricks; render the frame in one process".into(),
            )
        }
        OpticalModel::SingleScattering if spec.scattering.as_ref().is_some_and(|p| p.shadows) => {
            return Some(
                "shadows need the transmittance to the light through other bricks; set \
                 [scattering] shadows = false or render the frame in one process"
                    .into(),
            )
        }
        _ => {}
    }
    match s.integrator {
        Integrator::Adaptive | Integrator::Preintegrated => {
            return Some(format!(
                "integrator = \"{}\" places its samples over the whole ray; use \"exact\", \
                 \"riemann\" or \"reference\"",
                s.integrator.name()
            ))
        }
        _ => {}
    }
    if s.blend == Blend::Average {
        return Some(
            "blend = \"average\" classifies the mean of the whole ray; use \"maximum\", \
             \"minimum\", \"composite\" or \"additive\""
                .into(),
        );
    }
    None
}

/// How a split frame's parts combine: front to back (`Over`: composite and additive), or
/// the part with the largest (smallest) value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PartMode {
    Over,
    Maximum,
    Minimum,
}

impl PartMode {
    pub fn of(blend: Blend) -> PartMode {
        match blend {
            Blend::Maximum => PartMode::Maximum,
            Blend::Minimum => PartMode::Minimum,
            _ => PartMode::Over,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            PartMode::Over => "over",
            PartMode::Maximum => "maximum",
            PartMode::Minimum => "minimum",
        }
    }

    pub fn parse(name: &str) -> Option<PartMode> {
        [PartMode::Over, PartMode::Maximum, PartMode::Minimum]
            .into_iter()
            .find(|m| m.name() == name)
    }
}

/// One part's pixels as a split frame's renderer leaves them: radiance over no background
/// and the brick's opacity (`Over`), or the classified projection of the brick's extreme
/// value (`Maximum`, `Minimum`; that value in [`Pixel::error`], NaN where the brick saw
/// none); the depth of its first visible sample; and where each ray enters the brick.
pub struct PartPixels<'a> {
    pub pixels: &'a [Pixel],
    pub entry: &'a [f32],
}

/// The frame the parts make together, in front of `background`: per pixel, the parts in
/// the order their bricks' entries lie along the ray (ties by the order given), composited
/// front to back in f64 (`Over`) or the front-most part holding the extreme value.
pub fn composite(parts: &[PartPixels], mode: PartMode, background: Vec3, width: u32) -> Film {
    let n = parts.first().map_or(0, |p| p.pixels.len());
    let mut order: Vec<usize> = Vec::with_capacity(parts.len());
    let pixels = (0..n)
        .map(|i| {
            order.clear();
            order.extend(0..parts.len());
            order.sort_by(|&a, &b| parts[a].entry[i].total_cmp(&parts[b].entry[i]));
            let depth = parts
                .iter()
                .map(|p| p.pixels[i].depth)
                .fold(f32::INFINITY, f32::min);
            match mode {
                PartMode::Over => {
                    let (mut c, mut t) = (DVec3::ZERO, 1.0f64);
                    for &k in &order {
                        let p = &parts[k].pixels[i];
                        let rgb = DVec3::new(p.rgba[0] as f64, p.rgba[1] as f64, p.rgba[2] as f64);
                        c += rgb * t;
                        t *= 1.0 - p.rgba[3] as f64;
                    }
                    let c = (c + background.as_dvec3() * t).min(DVec3::splat(f32::MAX as f64));
                    Pixel {
                        rgba: [c.x as f32, c.y as f32, c.z as f32, (1.0 - t) as f32],
                        depth,
                        error: 0.0,
                    }
                }
                PartMode::Maximum | PartMode::Minimum => {
                    let better = |v: f32, best: f32| match mode {
                        PartMode::Maximum => v > best,
                        _ => v < best,
                    };
                    let mut best: Option<&Pixel> = None;
                    for &k in &order {
                        let p = &parts[k].pixels[i];
                        if p.error.is_finite() && best.is_none_or(|b| better(p.error, b.error)) {
                            best = Some(p);
                        }
                    }
                    match best {
                        Some(p) => {
                            let a = p.rgba[3];
                            let c =
                                Vec3::new(p.rgba[0], p.rgba[1], p.rgba[2]) + background * (1.0 - a);
                            Pixel {
                                rgba: [c.x, c.y, c.z, a],
                                depth: p.depth,
                                error: 0.0,
                            }
                        }
                        None => Pixel {
                            rgba: [background.x, background.y, background.z, 0.0],
                            depth: f32::INFINITY,
                            error: 0.0,
                        },
                    }
                }
            }
        })
        .collect();
    Film {
        width,
        height: (n as u32).checked_div(width).unwrap_or(0),
        pixels,
        error_aov: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_splits_the_longest_axis_first() {
        assert_eq!(Brick::grid(1, DVec3::splat(63.0)), [1, 1, 1]);
        assert_eq!(Brick::grid(2, DVec3::new(10.0, 40.0, 20.0)), [1, 2, 1]);
        assert_eq!(Brick::grid(8, DVec3::splat(63.0)), [2, 2, 2]);
        assert_eq!(Brick::grid(12, DVec3::splat(63.0)), [3, 2, 2]);
        assert_eq!(Brick::grid(7, DVec3::splat(63.0)), [7, 1, 1]);
    }

    #[test]
    fn bricks_partition_space_on_whole_voxels() {
        let hi = DVec3::new(63.0, 31.0, 20.0);
        let bricks: Vec<BrickBounds> = (0..6)
            .map(|i| Brick::new(i, 6).unwrap().bounds(hi).unwrap())
            .collect();
        // Every point belongs to exactly one brick, also on the cuts and outside the box.
        for &x in &[-5.0f32, 0.0, 20.999, 21.0, 31.5, 42.0, 63.0, 70.0] {
            for &y in &[-1.0f32, 15.0, 16.0, 31.0] {
                for &z in &[0.0f32, 10.0, 20.0] {
                    let p = Vec3::new(x, y, z);
                    assert_eq!(bricks.iter().filter(|b| b.owns(p)).count(), 1, "{p}");
                }
            }
        }
        for b in &bricks {
            for a in 0..3 {
                assert!(b.lo[a].is_infinite() || b.lo[a].fract() == 0.0);
            }
        }
        assert!(Brick::new(0, 40)
            .unwrap()
            .bounds(DVec3::splat(3.0))
            .is_err());
    }

    #[test]
    fn owned_runs_tile_a_ray_exactly() {
        let hi = DVec3::splat(31.0);
        let origin = DVec3::new(-3.0, 1.3, 30.2);
        let dir = DVec3::new(0.71, 0.37, -0.6).normalize();
        let at = |k: u64| (origin + dir * (0.25 + 0.5 * k as f64)).as_vec3();
        let n = 90;
        let mut owners = vec![0u32; n as usize];
        for i in 0..8 {
            let b = Brick::new(i, 8).unwrap().bounds(hi).unwrap();
            let run = b.owned_run(n, at);
            for k in 0..n {
                assert_eq!(run.contains(&k), b.owns(at(k)), "brick {i} sample {k}");
                if run.contains(&k) {
                    owners[k as usize] += 1;
                }
            }
        }
        assert!(owners.iter().all(|&c| c == 1));
    }

    #[test]
    fn entry_orders_bricks_along_the_ray() {
        let hi = DVec3::splat(31.0);
        let b0 = Brick::new(0, 2).unwrap().bounds(hi).unwrap();
        let b1 = Brick::new(1, 2).unwrap().bounds(hi).unwrap();
        let (o, d) = (DVec3::new(-10.0, 5.0, 5.0), DVec3::X);
        assert_eq!(b0.entry(o, d, 10.0, 41.0), 10.0);
        assert_eq!(b1.entry(o, d, 10.0, 41.0), 26.0);
        // Back the other way: the far brick first.
        let back = DVec3::new(40.0, 5.0, 5.0);
        assert_eq!(b1.entry(back, -d, 0.0, 100.0), 0.0);
        assert_eq!(b0.entry(back, -d, 0.0, 100.0), 24.0);
        assert_eq!(b1.entry(o, DVec3::Y, 0.0, 100.0), f64::INFINITY);
    }

    #[test]
    fn over_composites_in_entry_order() {
        let px = |r: f32, a: f32, depth: f32| Pixel {
            rgba: [r, 0.0, 0.0, a],
            depth,
            error: 0.0,
        };
        let (front, back) = ([px(0.2, 0.5, 3.0)], [px(0.6, 0.8, 9.0)]);
        let parts = [
            PartPixels {
                pixels: &back,
                entry: &[8.0],
            },
            PartPixels {
                pixels: &front,
                entry: &[1.0],
            },
        ];
        let film = composite(&parts, PartMode::Over, Vec3::new(1.0, 0.0, 0.0), 1);
        let p = film.pixels[0];
        // 0.2 + 0.5 * 0.6, then the background through 0.5 * 0.2.
        assert!((p.rgba[0] - (0.2 + 0.5 * 0.6 + 0.1)).abs() < 1e-6);
        assert!((p.rgba[3] - 0.9).abs() < 1e-6);
        assert_eq!(p.depth, 3.0);
    }
}
