//! Majorants for delta and ratio tracking: per min/max macrocell (a sparse volume's bricks),
//! an upper bound of the extinction any sample in it can have under the frame's transfer
//! function, and the 3D DDA that walks a ray through the cells as segments of constant
//! majorant (the role of pbrt-v4's `DDAMajorantIterator`).

use crate::render::skip::sampled;
use crate::transfer::TransferFunction;
use crate::volume::macrocells::Macrocells;
use glam::DVec3;

/// Relative widening of every majorant: the classification table's interpolation of
/// `-ln(1 - a)` may exceed the transfer function by its tolerance (1e-6, relative).
const MARGIN: f32 = 1e-4;

/// A grid of majorants over the volume's index space.
#[derive(Clone, Debug)]
pub struct Majorants {
    cells: [usize; 3],
    /// log2 of the cell edge in voxels.
    shift: u32,
    /// Index position i lies in cell `(floor(i) + offset) >> shift`.
    offset: [usize; 3],
    /// Per cell (x fastest): the extinction bound, per world unit.
    sigma: Vec<f32>,
}

/// One piece of a ray: `[t0, t1]` (world distance) and the majorant over it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    pub t0: f64,
    pub t1: f64,
    pub sigma: f64,
}

impl Majorants {
    /// The majorants of `cells` under `transfer` (the value ranges widened by the
    /// Catmull-Rom overshoot when `tricubic`), each at most `cap`.
    pub fn of_cells(
        cells: &Macrocells,
        transfer: &TransferFunction,
        tricubic: bool,
        cap: f32,
    ) -> Majorants {
        Majorants::per_range(cells, |range| {
            let (lo, hi) = sampled(range, tricubic);
            bounded(transfer.max_extinction(lo, hi), cap)
        })
    }

    /// A grid over `cells` with `bound` of each cell's value range: the pieces of a ray
    /// where it is positive are where the ray can meet what `bound` looks for.
    pub fn per_range(cells: &Macrocells, bound: impl Fn((f32, f32)) -> f32) -> Majorants {
        Majorants {
            cells: cells.cells(),
            shift: cells.shift(),
            offset: cells.offset(),
            sigma: cells.ranges().iter().map(|&range| bound(range)).collect(),
        }
    }

    /// One majorant over all of space: `transfer`'s largest extinction (fields without
    /// macrocells), at most `cap`.
    pub fn uniform(transfer: &TransferFunction, cap: f32) -> Majorants {
        Majorants {
            cells: [1; 3],
            shift: 0,
            offset: [0; 3],
            sigma: vec![bounded(
                transfer.max_extinction(f32::NEG_INFINITY, f32::INFINITY),
                cap,
            )],
        }
    }

    /// The pieces of `[t0, t1]` of the index-space ray `o + t d`, in order, one per cell
    /// crossed.
    pub fn pieces(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Pieces<'_> {
        let p = o + d * t0;
        let cell = std::array::from_fn(|a| {
            let i = p[a].max(0.0) as i64 as usize;
            ((i + self.offset[a]) >> self.shift).min(self.cells[a] - 1)
        });
        Pieces {
            grid: self,
            o,
            d,
            t: t0,
            t1,
            cell,
        }
    }

    fn at(&self, c: [usize; 3]) -> f32 {
        self.sigma[c[0] + self.cells[0] * (c[1] + self.cells[1] * c[2])]
    }
}

/// `sigma` widened by [`MARGIN`], at most `cap` (NaN: `cap`).
fn bounded(sigma: f32, cap: f32) -> f32 {
    (sigma * (1.0 + MARGIN)).min(cap)
}

/// The DDA over a [`Majorants`] grid along one ray ([`Majorants::pieces`]).
pub struct Pieces<'a> {
    grid: &'a Majorants,
    o: DVec3,
    d: DVec3,
    t: f64,
    t1: f64,
    cell: [usize; 3],
}

impl Iterator for Pieces<'_> {
    type Item = Piece;

    #[inline]
    fn next(&mut self) -> Option<Piece> {
        if !(self.t < self.t1) {
            return None;
        }
        let g = self.grid;
        let (mut exit, mut axis) = (self.t1, 3);
        for a in 0..3 {
            let c = self.cell[a];
            // The cell's face ahead along axis a (none past the first and last cells, which
            // reach to infinity as the macrocells' clamped lookup does).
            let face = if self.d[a] > 0.0 && c + 1 < g.cells[a] {
                ((c + 1) << g.shift) as f64 - g.offset[a] as f64
            } else if self.d[a] < 0.0 && c > 0 {
                (c << g.shift) as f64 - g.offset[a] as f64
            } else {
                continue;
            };
            let t = (face - self.o[a]) / self.d[a];
            if t < exit {
                (exit, axis) = (t, a);
            }
        }
        let piece = Piece {
            t0: self.t,
            t1: exit.max(self.t),
            sigma: g.at(self.cell) as f64,
        };
        self.t = piece.t1;
        match axis {
            3 => self.t = self.t1,
            a if self.d[a] > 0.0 => self.cell[a] += 1,
            a => self.cell[a] -= 1,
        }
        Some(piece)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::{Opacity, Piecewise};
    use crate::volume::grid::{Field, GridView, Trilinear};

    #[test]
    fn pieces_cover_the_ray_and_bound_every_sample() {
        let dims = [37, 20, 11];
        let v: Vec<f32> = (0..dims.iter().product::<usize>())
            .map(|n| ((n * 7919) % 1013) as f32 / 1013.0)
            .collect();
        let g = GridView::new(&v, dims);
        let cells = Macrocells::build(&g);
        let tf = TransferFunction::new(
            Piecewise::new(&[(0.0, [1.0; 3])]).unwrap(),
            Opacity::Extinction(
                Piecewise::new(&[(0.0, [0.0]), (0.5, [0.0]), (0.7, [3.0]), (1.0, [1.0])]).unwrap(),
            ),
        );
        let m = Majorants::of_cells(&cells, &tf, false, f32::INFINITY);
        let field = Trilinear(g);
        let hi = field.index_max().as_dvec3();
        for (o, d) in [
            (DVec3::new(-3.0, 1.5, 2.0), DVec3::new(1.0, 0.3, 0.2)),
            (DVec3::new(40.0, 19.0, 10.5), DVec3::new(-0.9, -0.4, -0.1)),
            (DVec3::new(4.0, 4.0, 4.0), DVec3::new(0.0, 0.0, 1.0)),
            (DVec3::new(8.0, 8.0, 0.0), DVec3::new(0.0, 1.0, 1.0)),
        ] {
            let d = d.normalize();
            let (t0, t1) = crate::render::clip_to_box(o, d, hi).unwrap();
            let pieces: Vec<Piece> = m.pieces(o, d, t0, t1).collect();
            assert_eq!(pieces[0].t0, t0);
            assert_eq!(pieces.last().unwrap().t1, t1);
            for w in pieces.windows(2) {
                assert_eq!(w[0].t1, w[1].t0);
            }
            for p in &pieces {
                assert!(p.t1 >= p.t0);
                for k in 0..=50 {
                    let t = p.t0 + (p.t1 - p.t0) * k as f64 / 50.0;
                    let s = tf.classify(field.sample((o + d * t).as_vec3())).1 as f64;
                    assert!(s <= p.sigma, "{o} {d} t {t}: {s} > {}", p.sigma);
                }
            }
            // A few cells per ray, not one.
            assert!(pieces.len() >= 2, "{pieces:?}");
        }
        // A cap bounds every majorant; the uniform majorant is the largest extinction.
        let capped = Majorants::of_cells(&cells, &tf, false, 2.0);
        assert!(capped.sigma.iter().all(|&s| s <= 2.0));
        let u = Majorants::uniform(&tf, f32::INFINITY);
        let all: Vec<Piece> = u.pieces(DVec3::ZERO, DVec3::X, 0.0, 5.0).collect();
        assert_eq!(all.len(), 1);
        assert!((all[0].sigma - 3.0).abs() < 1e-3);
    }
}
