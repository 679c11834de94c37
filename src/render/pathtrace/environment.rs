//! The environment that lights the medium of multiple scattering: a constant radiance, or an
//! equirectangular (latitude-longitude) map with the importance sampling of its directions.
//!
//! The map's direction of texel column x (of W) and row y (of H, row 0 the first scan line)
//! spans u in [x / W, (x + 1) / W) and v in [y / H, (y + 1) / H), with world +z up: the
//! polar angle from +z is theta = pi v (row 0 the zenith) and the azimuth from +x toward +y is
//! phi = 2 pi u + rotation. So the direction (sin theta cos phi, sin theta sin phi, cos theta)
//! sees the texel that contains (u, v), taken as constant over it (nearest, no filtering).
//!
//! Sampling: a texel is drawn with probability proportional to its luminance (Rec. 709:
//! 0.2126 R + 0.7152 G + 0.0722 B) times sin theta at its centre (the solid angle of its
//! row), by a marginal CDF over rows and a conditional CDF over the columns of the row, then
//! (u, v) uniformly inside it. The density over (u, v) is piecewise constant, p(u, v) =
//! w / mean(w), and over solid angle p(u, v) / (2 pi^2 sin theta), since
//! d omega = sin theta d theta d phi = 2 pi^2 sin theta du dv.

use glam::{DVec3, Vec3};
use std::f64::consts::PI;
use std::sync::Arc;

/// Radiance arriving from every direction.
#[derive(Clone, Debug, PartialEq)]
pub enum Environment {
    /// The same radiance from every direction.
    Constant(Vec3),
    /// A latitude-longitude map.
    Map(Arc<EnvironmentMap>),
}

/// A latitude-longitude map of radiance and its sampling distribution.
#[derive(Clone, PartialEq)]
pub struct EnvironmentMap {
    width: usize,
    height: usize,
    /// R, G, B per texel, row by row from the zenith, each finite and >= 0.
    texels: Vec<[f32; 3]>,
    /// Multiplies every texel.
    scale: DVec3,
    /// The azimuth of u = 0, radians from +x toward +y.
    rotation: f64,
    /// The marginal CDF over rows: `height + 1` values from 0 to 1.
    rows: Vec<f64>,
    /// Per row, the conditional CDF over its columns: `width + 1` values from 0 to 1 (all 0
    /// for a row of weight 0, which the marginal never draws).
    columns: Vec<f64>,
    /// The mean texel weight (0: a black map, which is never sampled).
    mean_weight: f64,
}

impl std::fmt::Debug for EnvironmentMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EnvironmentMap")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("scale", &self.scale)
            .field("rotation", &self.rotation)
            .finish_non_exhaustive()
    }
}

/// Rec. 709 luminance.
fn luminance(c: DVec3) -> f64 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

impl EnvironmentMap {
    /// The map of `width` x `height` texels (row by row from the zenith, each component
    /// finite and >= 0: the planner checks them), times `scale`, turned by `rotation`
    /// radians about +z.
    pub fn new(
        width: usize,
        height: usize,
        texels: Vec<[f32; 3]>,
        scale: Vec3,
        rotation: f64,
    ) -> EnvironmentMap {
        assert!(width > 0 && height > 0 && texels.len() == width * height);
        let mut map = EnvironmentMap {
            width,
            height,
            texels,
            scale: scale.as_dvec3(),
            rotation,
            rows: vec![0.0; height + 1],
            columns: vec![0.0; height * (width + 1)],
            mean_weight: 0.0,
        };
        let mut total = 0.0;
        for y in 0..height {
            let cdf = &mut map.columns[y * (width + 1)..(y + 1) * (width + 1)];
            let sin = (PI * (y as f64 + 0.5) / height as f64).sin();
            let mut sum = 0.0;
            for x in 0..width {
                let t = map.texels[y * width + x];
                sum +=
                    luminance(map.scale * DVec3::new(t[0] as f64, t[1] as f64, t[2] as f64)) * sin;
                cdf[x + 1] = sum;
            }
            if sum > 0.0 {
                cdf.iter_mut().for_each(|c| *c /= sum);
                cdf[width] = 1.0;
            }
            total += sum;
            map.rows[y + 1] = total;
        }
        if total > 0.0 && total.is_finite() {
            map.rows.iter_mut().for_each(|c| *c /= total);
            map.rows[height] = 1.0;
            map.mean_weight = total / (width * height) as f64;
        }
        map
    }

    /// The texel (column, row) that direction `d` (unit) sees, and sin theta.
    fn texel_of(&self, d: DVec3) -> (usize, usize, f64) {
        let z = d.z.clamp(-1.0, 1.0);
        let v = z.acos() / PI;
        let u = ((d.y.atan2(d.x) - self.rotation) / (2.0 * PI)).rem_euclid(1.0);
        let x = ((u * self.width as f64) as usize).min(self.width - 1);
        let y = ((v * self.height as f64) as usize).min(self.height - 1);
        (x, y, (1.0 - z * z).max(0.0).sqrt())
    }

    /// The radiance of texel (x, y).
    fn texel(&self, x: usize, y: usize) -> DVec3 {
        let t = self.texels[y * self.width + x];
        self.scale * DVec3::new(t[0] as f64, t[1] as f64, t[2] as f64)
    }

    /// The density over solid angle of texel (x, y) at sin theta `sin`.
    fn density(&self, x: usize, y: usize, sin: f64) -> f64 {
        if !(self.mean_weight > 0.0 && sin > 0.0) {
            return 0.0;
        }
        let row_sin = (PI * (y as f64 + 0.5) / self.height as f64).sin();
        let p_uv = luminance(self.texel(x, y)) * row_sin / self.mean_weight;
        p_uv / (2.0 * PI * PI * sin)
    }

    /// The radiance arriving from direction `d` (unit, pointing away from the medium).
    pub fn radiance(&self, d: DVec3) -> DVec3 {
        let (x, y, _) = self.texel_of(d);
        self.texel(x, y)
    }

    /// The density over solid angle with which [`Self::sample`] draws direction `d`.
    pub fn pdf(&self, d: DVec3) -> f64 {
        let (x, y, sin) = self.texel_of(d);
        self.density(x, y, sin)
    }

    /// A direction drawn from two uniform numbers in [0, 1), its radiance and its density
    /// over solid angle (None: a black map, or a pole, of probability 0).
    pub fn sample(&self, u: [f64; 2]) -> Option<(DVec3, DVec3, f64)> {
        if !(self.mean_weight > 0.0) {
            return None;
        }
        let pick = |cdf: &[f64], u: f64| {
            let i = (cdf.partition_point(|&c| c <= u) - 1).min(cdf.len() - 2);
            let (lo, hi) = (cdf[i], cdf[i + 1]);
            (i, ((u - lo) / (hi - lo)).clamp(0.0, 1.0))
        };
        let (y, fy) = pick(&self.rows, u[0]);
        let w1 = self.width + 1;
        let (x, fx) = pick(&self.columns[y * w1..(y + 1) * w1], u[1]);
        let theta = PI * (y as f64 + fy) / self.height as f64;
        let phi = 2.0 * PI * (x as f64 + fx) / self.width as f64 + self.rotation;
        let (sin, cos) = theta.sin_cos();
        let d = DVec3::new(sin * phi.cos(), sin * phi.sin(), cos);
        // The texel and density of the direction as [`Self::pdf`] finds them (the drawn
        // texel but for rounding at its edges), so that the MIS weights agree.
        let (x, y, sin) = self.texel_of(d);
        let pdf = self.density(x, y, sin);
        (pdf > 0.0).then(|| (d, self.texel(x, y), pdf))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 16 x 8 map, dim everywhere but for one bright texel.
    fn patchy() -> EnvironmentMap {
        let (w, h) = (16, 8);
        let mut texels = vec![[0.1f32, 0.2, 0.3]; w * h];
        texels[2 * w + 5] = [50.0, 40.0, 30.0];
        EnvironmentMap::new(w, h, texels, Vec3::new(1.0, 0.5, 2.0), 0.7)
    }

    #[test]
    fn directions_map_to_texels_as_documented() {
        let (w, h) = (8, 4);
        let texels = (0..w * h).map(|i| [i as f32, 0.0, 0.0]).collect();
        let map = EnvironmentMap::new(w, h, texels, Vec3::ONE, 0.0);
        let at = |d: DVec3| map.radiance(d.normalize()).x as usize;
        // The zenith is row 0, the nadir the last row.
        assert_eq!(at(DVec3::new(0.01, 0.001, 1.0)) / w, 0);
        assert_eq!(at(DVec3::new(0.01, 0.001, -1.0)) / w, h - 1);
        // +x is column 0 and +y a quarter of the way, just above the horizon in row 1.
        assert_eq!(at(DVec3::new(1.0, 0.01, 0.01)), w);
        assert_eq!(at(DVec3::new(0.01, 1.0, 0.01)), w + w / 4 - 1);
        assert_eq!(at(DVec3::new(-0.01, 1.0, 0.01)), w + w / 4);
        assert_eq!(at(DVec3::new(1.0, -0.01, 0.01)), 2 * w - 1);
        // A rotation turns the map about +z, counter-clockwise seen from above.
        let turned = EnvironmentMap::new(w, h, map.texels.clone(), Vec3::ONE, PI / 2.0);
        assert_eq!(
            turned.radiance(DVec3::new(-0.01, 1.0, 0.01).normalize()).x as usize,
            w
        );
    }

    /// The integral of `f` over the sphere by the midpoint rule, 400 x 800 in theta, phi.
    fn over_sphere(f: impl Fn(DVec3) -> f64) -> f64 {
        let (nt, np) = (400, 800);
        let mut sum = 0.0;
        for i in 0..nt {
            let theta = PI * (i as f64 + 0.5) / nt as f64;
            for j in 0..np {
                let phi = 2.0 * PI * (j as f64 + 0.5) / np as f64;
                let (sin, cos) = theta.sin_cos();
                let d = DVec3::new(sin * phi.cos(), sin * phi.sin(), cos);
                sum += f(d) * sin * (PI / nt as f64) * (2.0 * PI / np as f64);
            }
        }
        sum
    }

    #[test]
    fn samples_follow_their_density_and_it_integrates_to_one() {
        let map = patchy();
        let integral = over_sphere(|d| map.pdf(d));
        assert!((integral - 1.0).abs() < 2e-3, "{integral}");
        // Sampled directions: their reported density and radiance are those of where they
        // land, and E[f / pdf] is the integral of f (here the luminance).
        let mut rng = crate::render::pathtrace::rng::PathRng::new(1, 0, 0, 0);
        let n = 200_000;
        let mut estimate = 0.0;
        for _ in 0..n {
            let (d, l, pdf) = map.sample([rng.uniform(), rng.uniform()]).unwrap();
            assert!((d.length() - 1.0).abs() < 1e-12);
            assert_eq!(map.pdf(d), pdf);
            assert_eq!(map.radiance(d), l);
            estimate += luminance(l) / pdf;
        }
        estimate /= n as f64;
        let want = over_sphere(|d| luminance(map.radiance(d)));
        assert!((estimate / want - 1.0).abs() < 5e-3, "{estimate} vs {want}");
    }

    #[test]
    fn a_black_map_is_never_sampled() {
        let map = EnvironmentMap::new(4, 2, vec![[0.0; 3]; 8], Vec3::ONE, 0.0);
        assert_eq!(map.sample([0.3, 0.6]), None);
        assert_eq!(map.pdf(DVec3::X), 0.0);
        assert_eq!(map.radiance(DVec3::X), DVec3::ZERO);
    }
}
