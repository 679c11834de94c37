//! `integrator = "preintegrated"` (Engel, Kraus, Ertl 2001): the value linear between lattice
//! points, each segment's colour and opacity from a table over (front value, back value)
//! built once per frame.

use super::*;

/// Pre-integrated segments between the lattice points `t0 + k step`, front to back.
pub(super) fn march_preintegrated(
    s: &MarchSettings,
    t0: f64,
    t1: f64,
    acc: &mut Accumulator,
    source: &impl Source,
) -> bool {
    let table = s.table.expect("checked by march");
    let mut front = source.at(t0).value;
    for (tm, dt) in segments(t0, t1, s.step) {
        let tb = tm + 0.5 * dt;
        let back = source.at(tb).value;
        let seg = if (dt - s.step).abs() <= 1e-9 * s.step {
            table.lookup(front, back)
        } else {
            table.ramp(front, back, dt)
        };
        acc.push_back(seg, tm);
        if acc.transmittance < s.early_termination {
            return false;
        }
        front = back;
    }
    true
}

/// Value nodes of the pre-integration table (the table has this many squared entries).
pub const TABLE_RESOLUTION: usize = 512;

/// Optical depths at or above this are taken as infinite.
const TAU_MAX: f64 = 1e30;

/// A pre-integrated transfer function (Engel, Kraus, Ertl 2001) for one segment length and
/// optical model: entry (i, j) is the segment of length `step` along which the value goes
/// linearly from node `s_i` to node `s_j`, with emission and self-attenuation inside it.
///
/// The value axis spans the transfer function's nodes in `n` equally spaced nodes; between
/// two nodes, extinction and colour are linear (so a vertical step of the transfer
/// function becomes a ramp one node spacing wide). A ramp over `d` value bins crosses each
/// bin in `step / d`, so the entries of one `d` are compositions of a sliding window of
/// `d` bin pieces; each window is two precomputed block folds (van Herk / Gil-Werman),
/// which builds the table incrementally in O(n^2) (Lum, Wilson, Ma 2004 build it
/// incrementally too, with an approximation of the attenuation this does not need).
/// A lookup's optical depth is exact for the table's transfer function, from the integral
/// of the extinction over the value (`step (F(back) - F(front)) / (back - front)`); its
/// radiance is the bilinear interpolation of the entries' radiance, scaled by that exact
/// opacity over the interpolated opacity (for emission-absorption: the interpolated
/// opacity-weighted colour), since opacity is far from linear between entries where the
/// optical depth changes steeply. Segments with a value outside the nodes, shorter than
/// `step`, or with infinite extinction are integrated directly over the same bin pieces.
#[derive(Clone, Debug, PartialEq)]
pub struct PreintegrationTable {
    model: OpticalModel,
    step: f64,
    lo: f64,
    spacing: f64,
    n: usize,
    sigma: Vec<f64>,
    color: Vec<DVec3>,
    /// The integral of the extinction over the value from the first node to each node
    /// (infinite from an infinite extinction on).
    depth: Vec<f64>,
    /// `n * n` entries, front value major: premultiplied radiance and opacity.
    entries: Vec<[f32; 4]>,
}

/// A segment's radiance and optical depth, composed front to back.
#[derive(Clone, Copy, Debug)]
struct Piece {
    radiance: DVec3,
    tau: f64,
}

/// `front` then `back`.
#[inline]
fn over(model: OpticalModel, front: Piece, back: Piece) -> Piece {
    let through = match model {
        OpticalModel::Emission => {
            if front.tau == f64::INFINITY {
                0.0
            } else {
                1.0
            }
        }
        _ => (-front.tau).exp(),
    };
    Piece {
        radiance: front.radiance + back.radiance * through,
        tau: front.tau + back.tau,
    }
}

impl PreintegrationTable {
    /// Builds the table of `transfer` for segments of length `step` (world units).
    pub fn build(
        transfer: &TransferFunction,
        model: OpticalModel,
        step: f64,
        n: usize,
    ) -> PreintegrationTable {
        let n = n.max(2);
        // The transfer function's nodes, each with where it is best put between two table
        // nodes: a kink on a node (offset 0), a vertical step (a repeated node value) in
        // the middle of a bin (offset 1/2), so that its one-bin ramp is centred on it.
        let mut targets: Vec<(f64, f64)> = Vec::new();
        let mut add = |xs: &mut dyn Iterator<Item = f64>| {
            let xs: Vec<f64> = xs.collect();
            for (k, &x) in xs.iter().enumerate() {
                let step = (k > 0 && xs[k - 1] == x) || xs.get(k + 1) == Some(&x);
                targets.push((x, if step { 0.5 } else { 0.0 }));
            }
        };
        add(&mut transfer.color.nodes().map(|(x, _)| x as f64));
        match &transfer.opacity {
            crate::transfer::Opacity::PerUnitDistance { opacity, .. }
            | crate::transfer::Opacity::Extinction(opacity) => {
                add(&mut opacity.nodes().map(|(x, _)| x as f64))
            }
            crate::transfer::Opacity::Levoy { contours, .. } => {
                add(&mut contours.iter().map(|c| c.value as f64))
            }
        }
        let lo = targets.iter().map(|t| t.0).fold(f64::INFINITY, f64::min);
        let hi = targets
            .iter()
            .map(|t| t.0)
            .fold(f64::NEG_INFINITY, f64::max);
        let hi = if hi > lo { hi } else { lo + 1.0 };
        // The node count, from 7/8 n to n, that puts the targets where they are best put,
        // or nearest to it (the largest count on a tie).
        let misalignment = |m: usize| {
            let worst = targets
                .iter()
                .map(|&(x, offset)| {
                    let p = (x - lo) / (hi - lo) * m as f64 - offset;
                    (p - p.round()).abs()
                })
                .fold(0.0, f64::max);
            (worst * 1e6).round() as u64
        };
        let n = 1
            + ((n - 1) - (n - 1) / 8..n)
                .rev()
                .min_by_key(|&m| misalignment(m))
                .unwrap_or(n - 1);
        let spacing = (hi - lo) / (n - 1) as f64;
        let (mut sigma, mut color) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for k in 0..n {
            let (c, s) = transfer.classify((lo + k as f64 * spacing) as f32);
            sigma.push(s as f64);
            color.push(c.as_dvec3());
        }
        let mut depth = vec![0.0; n];
        for k in 1..n {
            depth[k] = depth[k - 1] + 0.5 * (sigma[k - 1] + sigma[k]) * spacing;
        }
        let mut t = PreintegrationTable {
            model,
            step,
            lo,
            spacing,
            n,
            sigma,
            color,
            depth,
            entries: vec![[0.0; 4]; n * n],
        };
        t.fill();
        t
    }

    /// The value range the table spans.
    pub fn range(&self) -> (f64, f64) {
        (self.lo, self.lo + self.spacing * (self.n - 1) as f64)
    }

    /// The number of value nodes (equally spaced over `range()`, both ends included).
    pub fn node_count(&self) -> usize {
        self.n
    }

    /// The segment length the table is for.
    pub fn step(&self) -> f64 {
        self.step
    }

    /// The piece of length `h` whose ends have (sigma, colour) `a` and `b`, linear between.
    /// Emission is the exact integral of the product of the two lines; with absorption,
    /// integrating by parts, `R = c_b alpha - (c_b - c_a) mean(alpha(s))` with `alpha(s)`
    /// the opacity of the first `s` of the piece, its mean by Simpson's rule (exact for
    /// small optical depth, and always between the end colours' `c alpha`, however stiff).
    fn piece(&self, (sa, ca): (f64, DVec3), (sb, cb): (f64, DVec3), h: f64) -> Piece {
        if sa == f64::INFINITY || sb == f64::INFINITY {
            let c = match (sa == f64::INFINITY, sb == f64::INFINITY) {
                (true, true) => 0.5 * (ca + cb),
                (true, false) => ca,
                _ => cb,
            };
            let radiance = match self.model {
                OpticalModel::Absorption => DVec3::ZERO,
                _ => c,
            };
            return Piece {
                radiance,
                tau: f64::INFINITY,
            };
        }
        let tau = 0.5 * (sa + sb) * h;
        let radiance = match self.model {
            OpticalModel::Absorption => DVec3::ZERO,
            OpticalModel::Emission => (ca * (2.0 * sa + sb) + cb * (sa + 2.0 * sb)) * (h / 6.0),
            _ => {
                let alpha = -(-tau).exp_m1();
                let half = -(-(3.0 * sa + sb) * h / 8.0).exp_m1();
                cb * alpha - (cb - ca) * ((4.0 * half + alpha) / 6.0)
            }
        };
        Piece { radiance, tau }
    }

    #[inline]
    fn over(&self, front: Piece, back: Piece) -> Piece {
        over(self.model, front, back)
    }

    fn node(&self, k: usize) -> (f64, DVec3) {
        (self.sigma[k], self.color[k])
    }

    fn store(&mut self, i: usize, j: usize, p: Piece) {
        let r = p.radiance;
        self.entries[i * self.n + j] = [
            r.x as f32,
            r.y as f32,
            r.z as f32,
            -(-p.tau).exp_m1() as f32,
        ];
    }

    fn fill(&mut self) {
        let n = self.n;
        for i in 0..n {
            let p = self.piece(self.node(i), self.node(i), self.step);
            self.store(i, i, p);
        }
        let m = n - 1; // bin pieces
        let (mut pre, mut suf) = (
            vec![
                Piece {
                    radiance: DVec3::ZERO,
                    tau: 0.0
                };
                m
            ],
            vec![
                Piece {
                    radiance: DVec3::ZERO,
                    tau: 0.0
                };
                m
            ],
        );
        for d in 1..n {
            let h = self.step / d as f64;
            // Rising values (front i, back i + d): pieces i, ..., i + d - 1 in that order;
            // falling (front i + d, back i): the bins crossed downward, in the reverse order.
            for rising in [true, false] {
                let pieces: Vec<Piece> = (0..m)
                    .map(|k| {
                        let (lower, upper) = (self.node(k), self.node(k + 1));
                        if rising {
                            self.piece(lower, upper, h)
                        } else {
                            self.piece(upper, lower, h)
                        }
                    })
                    .collect();
                let model = self.model;
                let op = |a: Piece, b: Piece| {
                    if rising {
                        over(model, a, b)
                    } else {
                        over(model, b, a)
                    }
                };
                for k in 0..m {
                    pre[k] = if k % d == 0 {
                        pieces[k]
                    } else {
                        op(pre[k - 1], pieces[k])
                    };
                }
                for k in (0..m).rev() {
                    suf[k] = if (k + 1) % d == 0 || k + 1 == m {
                        pieces[k]
                    } else {
                        op(pieces[k], suf[k + 1])
                    };
                }
                for (i, &front) in suf.iter().enumerate().take(m - d + 1) {
                    let last = i + d - 1;
                    let p = if i % d == 0 {
                        pre[last]
                    } else {
                        op(front, pre[last])
                    };
                    if rising {
                        self.store(i, i + d, p);
                    } else {
                        self.store(i + d, i, p);
                    }
                }
            }
        }
    }

    fn to_segment(&self, radiance: DVec3, tau: f64) -> Segment {
        let infinite = tau >= 0.5 * TAU_MAX;
        let transmittance = match self.model {
            OpticalModel::Emission => {
                if infinite {
                    0.0
                } else {
                    1.0
                }
            }
            _ if infinite => 0.0,
            _ => (-tau).exp(),
        };
        Segment {
            radiance,
            transmittance,
        }
    }

    /// The segment of length `step` from value `front` to value `back`.
    #[inline]
    pub fn lookup(&self, front: f32, back: f32) -> Segment {
        if !(front.is_finite() && back.is_finite()) {
            return Segment::EMPTY;
        }
        let x = (front as f64 - self.lo) / self.spacing;
        let y = (back as f64 - self.lo) / self.spacing;
        let top = (self.n - 1) as f64;
        if !(x >= 0.0 && x <= top && y >= 0.0 && y <= top) {
            return self.ramp(front, back, self.step);
        }
        let Some(tau) = self.optical_depth(x, y) else {
            return self.ramp(front, back, self.step);
        };
        let (i, j) = ((x as usize).min(self.n - 2), (y as usize).min(self.n - 2));
        let (fx, fy) = (x - i as f64, y - j as f64);
        let e = |a: usize, b: usize| self.entries[a * self.n + b];
        let (e00, e01, e10, e11) = (e(i, j), e(i, j + 1), e(i + 1, j), e(i + 1, j + 1));
        let w = [
            (1.0 - fx) * (1.0 - fy),
            (1.0 - fx) * fy,
            fx * (1.0 - fy),
            fx * fy,
        ];
        let mut v = [0.0f64; 4];
        for (k, out) in v.iter_mut().enumerate() {
            *out = w[0] * e00[k] as f64
                + w[1] * e01[k] as f64
                + w[2] * e10[k] as f64
                + w[3] * e11[k] as f64;
        }
        let radiance = DVec3::new(v[0], v[1], v[2]);
        match self.model {
            OpticalModel::EmissionAbsorption
            | OpticalModel::SingleScattering
            | OpticalModel::MultipleScattering => {
                let alpha = -(-tau).exp_m1();
                Segment {
                    radiance: if v[3] > 0.0 {
                        radiance * (alpha / v[3])
                    } else {
                        radiance
                    },
                    transmittance: 1.0 - alpha,
                }
            }
            _ => self.to_segment(radiance, tau),
        }
    }

    /// The optical depth of the segment of length `step` along which the value goes
    /// linearly from node position `x` to `y` (in node spacings, inside the nodes): the
    /// mean of the extinction over the values crossed, from its integral (exact for the
    /// extinction linear between nodes). None when an infinite extinction is crossed.
    fn optical_depth(&self, x: f64, y: f64) -> Option<f64> {
        let integral = |x: f64| {
            let i = (x as usize).min(self.n - 2);
            let f = x - i as f64;
            let (s0, s1) = (self.sigma[i], self.sigma[i + 1]);
            self.depth[i] + self.spacing * f * (s0 + 0.5 * (s1 - s0) * f)
        };
        let tau = if (y - x).abs() > 1e-3 {
            self.step * (integral(y) - integral(x)) / ((y - x) * self.spacing)
        } else {
            self.step * self.at(self.lo + 0.5 * (x + y) * self.spacing).0
        };
        tau.is_finite().then_some(tau.max(0.0))
    }

    /// Extinction and colour at value `v` (linear between nodes, clamped outside).
    fn at(&self, v: f64) -> (f64, DVec3) {
        let x = ((v - self.lo) / self.spacing).clamp(0.0, (self.n - 1) as f64);
        let i = (x as usize).min(self.n - 2);
        let f = x - i as f64;
        let (s0, s1) = (self.sigma[i], self.sigma[i + 1]);
        let sigma = if f == 0.0 {
            s0
        } else if f == 1.0 {
            s1
        } else if s0.is_infinite() || s1.is_infinite() {
            f64::INFINITY
        } else {
            s0 + (s1 - s0) * f
        };
        (
            sigma,
            self.color[i] + (self.color[i + 1] - self.color[i]) * f,
        )
    }

    /// The segment of any length `d` from value `front` to `back`, integrated over the
    /// bins it crosses (exact for the table's piecewise-linear transfer function up to the
    /// per-bin quadrature; values outside the nodes hold the end nodes' classification).
    pub fn ramp(&self, front: f32, back: f32, d: f64) -> Segment {
        if !(front.is_finite() && back.is_finite() && d > 0.0) {
            return Segment::EMPTY;
        }
        let (a, b) = (front as f64, back as f64);
        let span = (b - a).abs();
        if span <= 1e-9 * self.spacing {
            let p = self.piece(self.at(a), self.at(a), d);
            return self.to_segment(p.radiance, p.tau);
        }
        let per_value = d / span;
        let top = (self.n - 1) as f64;
        // Node positions strictly between a and b, in the order the ray meets them.
        let (xa, xb) = ((a - self.lo) / self.spacing, (b - self.lo) / self.spacing);
        let (k0, k1) = (
            xa.min(xb).max(-1.0).floor() + 1.0,
            xb.max(xa).min(top + 1.0).ceil() - 1.0,
        );
        let mut cuts: Vec<f64> = Vec::new();
        let mut k = k0;
        while k <= k1 {
            if k >= 0.0 && k <= top {
                cuts.push(self.lo + k * self.spacing);
            }
            k += 1.0;
        }
        if b < a {
            cuts.reverse();
        }
        let mut acc = Piece {
            radiance: DVec3::ZERO,
            tau: 0.0,
        };
        let mut u = a;
        for &c in cuts.iter().chain(std::iter::once(&b)) {
            if c != u {
                let p = self.piece(self.at(u), self.at(c), per_value * (c - u).abs());
                acc = self.over(acc, p);
            }
            u = c;
        }
        self.to_segment(acc.radiance, acc.tau)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::integrate::tests::{reference, tf, EA};

    #[test]
    fn incremental_table_equals_direct_integration_at_the_nodes() {
        let t = tf(&[(0.0, 0.0), (0.3, 0.6), (0.3, 0.1), (0.7, 0.9), (1.0, 0.2)]);
        for model in [EA, OpticalModel::Emission, OpticalModel::Absorption] {
            let table = PreintegrationTable::build(&t, model, 0.8, 33);
            let (lo, hi) = table.range();
            let m = table.n - 1;
            let node = |k: usize| (lo + (hi - lo) * k as f64 / m as f64) as f32;
            for i in (0..=m).step_by(3) {
                for j in 0..=m {
                    let (a, b) = (
                        table.lookup(node(i), node(j)),
                        table.ramp(node(i), node(j), 0.8),
                    );
                    assert!(
                        (a.radiance - b.radiance).abs().max_element() < 1e-6,
                        "{model:?} {i} {j}: {a:?} {b:?}"
                    );
                    assert!(
                        (a.transmittance - b.transmittance).abs() < 1e-6,
                        "{model:?} {i} {j}: {a:?} {b:?}"
                    );
                }
            }
        }
    }

    /// The table's error against a 16x finer value axis (the integral of the true
    /// piecewise-linear transfer function), over random (front, back) pairs; and its build
    /// time. Stated in docs/accuracy.md.
    #[test]
    fn table_resolution_error_is_small() {
        let t = tf(&[
            (0.0, 0.0),
            (0.2, 0.05),
            (0.5, 0.5),
            (0.5, 0.1),
            (0.8, 0.95),
            (1.0, 0.3),
        ]);
        for n in [128, 256, TABLE_RESOLUTION] {
            let start = std::time::Instant::now();
            let table = PreintegrationTable::build(&t, EA, 1.0, n);
            let build = start.elapsed().as_secs_f64();
            let fine = PreintegrationTable::build(&t, EA, 1.0, 16 * TABLE_RESOLUTION.min(256));
            let mut worst = 0.0f64;
            let mut x = 0.123f64;
            for _ in 0..2000 {
                x = (x * 997.0 + 0.317).fract();
                let y = (x * 131.0 + 0.71).fract();
                let (a, b) = (
                    table.lookup(x as f32, y as f32),
                    fine.ramp(x as f32, y as f32, 1.0),
                );
                worst = worst
                    .max((a.radiance - b.radiance).abs().max_element())
                    .max((a.transmittance - b.transmittance).abs());
            }
            eprintln!("table {n}: build {build:.4} s, largest error {worst:.2e}");
            if n == TABLE_RESOLUTION {
                assert!(worst < 5e-3, "{worst}");
            }
        }
    }

    #[test]
    fn preintegrated_is_exact_for_linear_values_and_adaptive_estimates_its_error() {
        // Value linear along the ray: pre-integration is exact up to the table.
        let t = tf(&[(0.0, 0.1), (1.0, 0.8)]);
        let table = PreintegrationTable::build(&t, EA, 0.25, TABLE_RESOLUTION);
        let src = |x: f64| {
            let v = (x / 4.0) as f32;
            let (c, s) = t.classify(v);
            Sample {
                color: c,
                sigma_t: s,
                value: v,
                step_opacity: f32::NAN,
                source_error: 0.0,
            }
        };
        let truth = reference(0.001, 0.0, 4.0, src);
        let mut pre = Accumulator::default();
        let s = MarchSettings {
            integrator: Integrator::Preintegrated,
            table: Some(&table),
            ..MarchSettings::exact(EA, Order::FrontToBack, 0.25, 0.0)
        };
        march(&s, 0.0, 4.0, &mut pre, src);
        assert!(
            (pre.radiance - truth.radiance).abs().max_element() < 2e-3,
            "{pre:?} {truth:?}"
        );
        assert!((pre.transmittance - truth.transmittance).abs() < 2e-3);
        // Adaptive, on a smooth non-linear extinction: estimate against the true error.
        let src = |x: f64| {
            (
                Vec3::new(1.0, 0.5, 0.2),
                (2.0 + 1.5 * (1.3 * x).sin()) as f32,
            )
        };
        let truth = reference(1e-3, 0.0, 3.0, src);
        let mut ad = Accumulator::default();
        let s = MarchSettings {
            integrator: Integrator::Adaptive,
            tolerance: 1e-4,
            ..MarchSettings::exact(EA, Order::FrontToBack, 1.0, 0.0)
        };
        march(&s, 0.0, 3.0, &mut ad, src);
        let bg = Vec3::splat(0.3);
        let (a, b) = (ad.finish(bg).0, truth.finish(bg).0);
        let err = (0..4).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max);
        let est = ad.error_estimate(bg);
        assert!(
            err < 1e-4 && est > err / 3.0 && est < 3.0 * err,
            "error {err} estimate {est}"
        );
    }

    /// The node count puts kinks on table nodes and vertical steps mid-bin.
    #[test]
    fn table_nodes_follow_the_transfer_function() {
        let t = tf(&[
            (0.0, 0.0),
            (0.3, 0.6),
            (0.5, 0.6),
            (0.75, 0.1),
            (0.75, 0.9),
            (1.0, 0.2),
        ]);
        let table = PreintegrationTable::build(&t, EA, 1.0, TABLE_RESOLUTION);
        let at = |x: f64| (x - table.lo) / table.spacing;
        assert!(table.n <= TABLE_RESOLUTION && table.n > TABLE_RESOLUTION * 7 / 8);
        for kink in [0.3, 0.5] {
            assert!((at(kink) - at(kink).round()).abs() < 1e-6, "{}", at(kink));
        }
        assert!(
            (at(0.75) - at(0.75).floor() - 0.5).abs() < 1e-6,
            "{}",
            at(0.75)
        );
    }

    /// Emission of a piece is the exact integral of colour times extinction, both linear.
    #[test]
    fn emission_pieces_are_exact_for_linear_colour_and_extinction() {
        let t = tf(&[(0.0, 0.1), (1.0, 0.9)]);
        let table = PreintegrationTable::build(&t, OpticalModel::Emission, 1.0, 64);
        let (a, b) = (
            (2.0, DVec3::new(0.1, 0.5, 1.0)),
            (6.0, DVec3::new(0.9, 0.5, 0.0)),
        );
        let p = table.piece(a, b, 0.5);
        // integral over s in [0, 1] of (ca + (cb - ca) s)(sa + (sb - sa) s) * 0.5
        let want = |ca: f64, cb: f64| {
            0.5 * (ca * a.0
                + (ca * (b.0 - a.0) + (cb - ca) * a.0) / 2.0
                + (cb - ca) * (b.0 - a.0) / 3.0)
        };
        for k in 0..3 {
            assert!(
                (p.radiance[k] - want(a.1[k], b.1[k])).abs() < 1e-12,
                "{p:?}"
            );
        }
    }
}
