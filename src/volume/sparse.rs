//! Sparse brick volumes: the voxels of an OpenVDB grid (or of any mostly-empty field) kept as
//! 8^3 bricks ("leaves") and constant bricks ("tiles"), so memory grows with the bricks that
//! hold data, not with the bounding box.
//!
//! In: bricks from [`SparseBuilder`] (the VDB reader, or a procedural fill). Out:
//! [`SparseVolume`], a [`Field`] whose nearest / trilinear / tricubic samples are exactly
//! those of the dense copy ([`SparseVolume::to_volume`]) -- the same arithmetic on the same
//! values -- and whose macrocells are its bricks ([`SparseVolume::macrocells`]), so a ray
//! marcher skips bricks that the transfer function shows as empty.
//!
//! Index space is the renderer's: voxel centres on integer coordinates `[0, dims-1]`, local
//! index (0, 0, 0) being the file's index `index_offset`. Bricks are aligned to the file's
//! index grid (multiples of 8), so a brick of the file is one brick here. Storage: one `u32`
//! slot per brick of the bounding box (a leaf number or a tile number; 1/512 of the
//! voxels, 1/1024 of the dense f32 bytes), 512 f32 per leaf, one f32 per tile.

use super::grid::Field;
use super::{Geometry, ScalarType, ValueStats, Volume, VolumeError, VoxelData};
use glam::Vec3;

/// Brick edge in voxels (OpenVDB's leaf size).
pub const BRICK: usize = 8;
const BRICK_VOXELS: usize = BRICK * BRICK * BRICK;
/// Slots with this bit set hold a tile number, the others a leaf number.
const TILE_BIT: u32 = 1 << 31;
/// The largest brick table built (2^28 slots = 1 GiB of slots): a bound against a file whose
/// tiles span a huge box.
const MAX_BRICKS: usize = 1 << 28;

/// A scalar field stored as bricks; see the module docs.
#[derive(Clone, Debug)]
pub struct SparseVolume {
    pub geometry: Geometry,
    /// The file's index coordinates of local index (0, 0, 0).
    pub index_offset: [i64; 3],
    /// The value of every voxel in no leaf and no tile.
    pub background: f32,
    /// Value range over every voxel of the box (leaves, tiles and background).
    pub stats: ValueStats,
    /// Local index i is at brick-aligned position i + shift.
    shift: [usize; 3],
    bricks: [usize; 3],
    slots: Vec<u32>,
    leaves: Vec<f32>,
    /// Tile values; tile 0 is the background.
    tiles: Vec<f32>,
    /// One macrocell per brick: (min, max) of every value a sample in it can read.
    macrocells: crate::volume::macrocells::Macrocells,
    max: Vec3,
    /// Offset to the +1 neighbour along each axis (0 on an axis of one point).
    step: [usize; 3],
}

/// Collects leaves and tiles, then builds a [`SparseVolume`].
pub struct SparseBuilder {
    geometry: Geometry,
    index_offset: [i64; 3],
    background: f32,
    shift: [usize; 3],
    bricks: [usize; 3],
    slots: Vec<u32>,
    leaves: Vec<f32>,
    tiles: Vec<f32>,
}

/// Bytes a sparse volume takes per brick of its box, whatever the brick holds: its slot,
/// its and its neighbourhood's value ranges (the macrocells), and the renderer's distance
/// to the nearest visible brick.
const BRICK_TABLE_BYTES: u128 = 4 + 8 + 8 + 1;

impl SparseBuilder {
    /// A builder for the box of `geometry.dims` voxels whose first voxel is the file's index
    /// `index_offset`; every voxel starts as `background`.
    pub fn new(
        geometry: Geometry,
        index_offset: [i64; 3],
        background: f32,
    ) -> Result<Self, VolumeError> {
        geometry.validate()?;
        let shift = [0, 1, 2].map(|a| index_offset[a].rem_euclid(BRICK as i64) as usize);
        let bricks = [0, 1, 2].map(|a| (geometry.dims[a] + shift[a]).div_ceil(BRICK));
        let count = bricks
            .iter()
            .try_fold(1usize, |acc, &b| acc.checked_mul(b))
            .unwrap_or(usize::MAX);
        if count > MAX_BRICKS {
            return Err(VolumeError::new(format!(
                "a box of {:?} voxels needs {count} bricks, more than the {MAX_BRICKS} allowed",
                geometry.dims
            )));
        }
        let what = format!("the brick table of a box of {:?} voxels", geometry.dims);
        crate::memory::check(count as u128 * BRICK_TABLE_BYTES, &what).map_err(VolumeError::new)?;
        Ok(SparseBuilder {
            geometry,
            index_offset,
            background,
            shift,
            bricks,
            slots: vec![TILE_BIT; count],
            leaves: Vec::new(),
            tiles: vec![background],
        })
    }

    /// The brick containing the file's index `origin`, if it is in the box.
    fn brick_of(&self, origin: [i64; 3]) -> Option<usize> {
        let mut b = [0usize; 3];
        for a in 0..3 {
            let g = origin[a] - self.index_offset[a] + self.shift[a] as i64;
            if g < 0 {
                return None;
            }
            b[a] = g as usize / BRICK;
            if b[a] >= self.bricks[a] {
                return None;
            }
        }
        Some(b[0] + self.bricks[0] * (b[1] + self.bricks[1] * b[2]))
    }

    /// Adds the leaf whose first voxel is at the file's index `origin` (a multiple of 8),
    /// with values x fastest, then y, then z. A leaf of one value is kept as a tile.
    pub fn add_leaf(&mut self, origin: [i64; 3], values: &[f32]) -> Result<(), VolumeError> {
        if values.len() != BRICK_VOXELS || origin.iter().any(|o| o.rem_euclid(BRICK as i64) != 0) {
            return Err(VolumeError::new(format!(
                "a leaf at {origin:?} is not an aligned 8^3 brick"
            )));
        }
        let slot = self.brick_of(origin).ok_or_else(|| {
            VolumeError::new(format!("a leaf at {origin:?} is outside the grid's box"))
        })?;
        let first = values[0];
        if values.iter().all(|v| v.to_bits() == first.to_bits()) {
            self.slots[slot] = self.tile_slot(first);
        } else {
            self.slots[slot] = (self.leaves.len() / BRICK_VOXELS) as u32;
            self.leaves.extend_from_slice(values);
        }
        Ok(())
    }

    fn tile_slot(&mut self, value: f32) -> u32 {
        if value.to_bits() == self.background.to_bits() {
            return TILE_BIT;
        }
        self.tiles.push(value);
        TILE_BIT | (self.tiles.len() - 1) as u32
    }

    /// Sets every voxel of the file's inclusive index box `[min, max]` (aligned to bricks, as
    /// VDB tiles are) to `value`; the part outside this volume's box is ignored.
    pub fn add_tile(
        &mut self,
        min: [i64; 3],
        max: [i64; 3],
        value: f32,
    ) -> Result<(), VolumeError> {
        let slot = self.tile_slot(value);
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for a in 0..3 {
            if min[a].rem_euclid(BRICK as i64) != 0 || (max[a] + 1).rem_euclid(BRICK as i64) != 0 {
                return Err(VolumeError::new(format!(
                    "a tile {min:?}..{max:?} is not aligned to 8^3 bricks"
                )));
            }
            let g0 = min[a] - self.index_offset[a] + self.shift[a] as i64;
            let g1 = max[a] - self.index_offset[a] + self.shift[a] as i64;
            let last = (self.bricks[a] * BRICK) as i64 - 1;
            if g1 < 0 || g0 > last {
                return Ok(());
            }
            lo[a] = g0.max(0) as usize / BRICK;
            hi[a] = g1.min(last) as usize / BRICK;
        }
        let [nx, ny, _] = self.bricks;
        for bz in lo[2]..=hi[2] {
            for by in lo[1]..=hi[1] {
                for bx in lo[0]..=hi[0] {
                    self.slots[bx + nx * (by + ny * bz)] = slot;
                }
            }
        }
        Ok(())
    }

    /// Replaces every stored value (leaves, tiles, background) by `f(value)`, e.g. the
    /// level-set-to-density mapping.
    pub fn map_values(&mut self, f: impl Fn(f32) -> f32) {
        self.leaves.iter_mut().for_each(|v| *v = f(*v));
        self.tiles.iter_mut().for_each(|v| *v = f(*v));
        self.background = self.tiles[0];
    }

    pub fn build(self) -> SparseVolume {
        let dims = self.geometry.dims;
        let max = Vec3::new(
            (dims[0] - 1) as f32,
            (dims[1] - 1) as f32,
            (dims[2] - 1) as f32,
        );
        let step = [0, 1, 2].map(|a| usize::from(dims[a] > 1));
        let mut v = SparseVolume {
            geometry: self.geometry,
            index_offset: self.index_offset,
            background: self.background,
            stats: ValueStats {
                range: None,
                nan_count: 0,
                inf_count: 0,
            },
            shift: self.shift,
            bricks: self.bricks,
            slots: self.slots,
            leaves: self.leaves,
            tiles: self.tiles,
            macrocells: crate::volume::macrocells::Macrocells::from_ranges(
                [1; 3],
                3,
                [0; 3],
                vec![(0.0, 0.0)],
            ),
            max,
            step,
        };
        v.compute_ranges();
        v
    }
}

impl SparseVolume {
    /// Builds a sparse volume from a dense one, keeping as leaves the bricks that hold any
    /// value other than `background` (tests, and `convert` of procedural fields).
    pub fn from_volume(volume: &Volume, background: f32) -> Result<SparseVolume, VolumeError> {
        let [nx, ny, _] = volume.geometry.dims;
        SparseVolume::from_fn(volume.geometry.clone(), background, |i, j, k| {
            volume.data.get_f64(i + nx * (j + ny * k)) as f32
        })
    }

    /// Fills a sparse volume from `f(i, j, k)` at local indices, brick by brick, keeping the
    /// bricks that are not all `background` (so a mostly-empty field never exists densely).
    pub fn from_fn(
        geometry: Geometry,
        background: f32,
        f: impl Fn(usize, usize, usize) -> f32,
    ) -> Result<SparseVolume, VolumeError> {
        let mut b = SparseBuilder::new(geometry, [0; 3], background)?;
        let dims = b.geometry.dims;
        let mut brick = vec![background; BRICK_VOXELS];
        for bz in 0..b.bricks[2] {
            for by in 0..b.bricks[1] {
                for bx in 0..b.bricks[0] {
                    let mut any = false;
                    for z in 0..BRICK {
                        for y in 0..BRICK {
                            for x in 0..BRICK {
                                let (i, j, k) = (bx * BRICK + x, by * BRICK + y, bz * BRICK + z);
                                let v = if i < dims[0] && j < dims[1] && k < dims[2] {
                                    f(i, j, k)
                                } else {
                                    background
                                };
                                any |= v.to_bits() != background.to_bits();
                                brick[x + BRICK * (y + BRICK * z)] = v;
                            }
                        }
                    }
                    if any {
                        let o = |n: usize| (n * BRICK) as i64;
                        b.add_leaf([o(bx), o(by), o(bz)], &brick)?;
                    }
                }
            }
        }
        Ok(b.build())
    }

    /// Number of leaves (bricks holding 512 values).
    pub fn leaf_count(&self) -> usize {
        self.leaves.len() / BRICK_VOXELS
    }

    /// Bricks along each axis of the box.
    pub fn brick_dims(&self) -> [usize; 3] {
        self.bricks
    }

    /// Bytes held: slots, leaves, tiles and per-brick ranges.
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        self.slots.len() * size_of::<u32>()
            + self.leaves.len() * size_of::<f32>()
            + self.tiles.len() * size_of::<f32>()
            + self.slots.len() * size_of::<(f32, f32)>()
    }

    /// Bytes of the dense f32 copy of the box.
    pub fn dense_bytes(&self) -> usize {
        self.geometry.voxel_count() * ScalarType::F32.size_bytes()
    }

    /// The value at local index (i, j, k) (each below dims).
    #[inline(always)]
    pub fn at(&self, i: usize, j: usize, k: usize) -> f32 {
        let (gx, gy, gz) = (i + self.shift[0], j + self.shift[1], k + self.shift[2]);
        let b = gx / BRICK + self.bricks[0] * (gy / BRICK + self.bricks[1] * (gz / BRICK));
        let s = self.slots[b];
        if s & TILE_BIT != 0 {
            self.tiles[(s & !TILE_BIT) as usize]
        } else {
            self.leaves[s as usize * BRICK_VOXELS
                + gx % BRICK
                + BRICK * (gy % BRICK + BRICK * (gz % BRICK))]
        }
    }

    /// The dense f32 copy (x fastest), with the same geometry.
    pub fn to_volume(&self) -> Result<Volume, VolumeError> {
        let [nx, ny, nz] = self.geometry.dims;
        let total = nx
            .checked_mul(ny)
            .and_then(|v| v.checked_mul(nz))
            .filter(|&n| n <= 1 << 32)
            .ok_or_else(|| {
                VolumeError::new(format!(
                    "a dense copy of {:?} voxels is too large",
                    self.geometry.dims
                ))
            })?;
        let mut data = Vec::with_capacity(total);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    data.push(self.at(i, j, k));
                }
            }
        }
        Volume::new(self.geometry.clone(), VoxelData::F32(data))
    }

    fn brick_range(&self, b: usize) -> (f32, f32) {
        let s = self.slots[b];
        if s & TILE_BIT != 0 {
            let v = self.tiles[(s & !TILE_BIT) as usize];
            return (v, v);
        }
        let leaf = &self.leaves[s as usize * BRICK_VOXELS..][..BRICK_VOXELS];
        leaf.iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    }

    fn compute_ranges(&mut self) {
        let [nx, ny, nz] = self.bricks;
        let own: Vec<(f32, f32)> = (0..self.slots.len()).map(|b| self.brick_range(b)).collect();
        // A sample in brick b reads points of b and of its neighbours (the tricubic stencil
        // reaches one point below and two above), so each cell is the union of 3^3 bricks.
        let mut union = vec![(f32::INFINITY, f32::NEG_INFINITY); own.len()];
        for bz in 0..nz {
            for by in 0..ny {
                for bx in 0..nx {
                    let mut r = (f32::INFINITY, f32::NEG_INFINITY);
                    for z in bz.saturating_sub(1)..(bz + 2).min(nz) {
                        for y in by.saturating_sub(1)..(by + 2).min(ny) {
                            for x in bx.saturating_sub(1)..(bx + 2).min(nx) {
                                let o = own[x + nx * (y + ny * z)];
                                r = (r.0.min(o.0), r.1.max(o.1));
                            }
                        }
                    }
                    union[bx + nx * (by + ny * bz)] = r;
                }
            }
        }
        self.macrocells = crate::volume::macrocells::Macrocells::from_ranges(
            self.bricks,
            BRICK.trailing_zeros(),
            self.shift,
            union,
        );
        // Value statistics over the voxels of the box (leaves, tiles, background bricks).
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut nan_count, mut inf_count) = (0usize, 0usize);
        let mut see = |v: f32, n: usize| {
            let v = v as f64;
            if v.is_nan() {
                nan_count += n;
            } else if v.is_infinite() {
                inf_count += n;
            } else {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        };
        // Voxel counts are per brick; the stats are of the stored values, so a partly
        // covered border brick counts as a whole brick (the range is what matters).
        for &s in &self.slots {
            if s & TILE_BIT != 0 {
                see(self.tiles[(s & !TILE_BIT) as usize], BRICK_VOXELS);
            }
        }
        for &v in &self.leaves {
            see(v, 1);
        }
        self.stats = ValueStats {
            range: (lo <= hi).then_some((lo, hi)),
            nan_count,
            inf_count,
        };
    }

    /// The bricks as macrocells, for empty-space skipping.
    pub fn macrocells(&self) -> &crate::volume::macrocells::Macrocells {
        &self.macrocells
    }
}

/// Trilinear sampling of a [`SparseVolume`]: bit-identical to [`super::grid::Trilinear`] on
/// its dense copy.
#[derive(Clone, Copy)]
pub struct SparseTrilinear<'a>(pub &'a SparseVolume);

/// Nearest-neighbour sampling of a [`SparseVolume`].
#[derive(Clone, Copy)]
pub struct SparseNearest<'a>(pub &'a SparseVolume);

/// Tricubic (Catmull-Rom) sampling of a [`SparseVolume`].
#[derive(Clone, Copy)]
pub struct SparseTricubic<'a>(pub &'a SparseVolume);

#[inline(always)]
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

impl Field for SparseTrilinear<'_> {
    fn index_max(&self) -> Vec3 {
        self.0.max
    }

    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        let g = self.0;
        let p = p.clamp(Vec3::ZERO, g.max);
        let c = p.floor().min((g.max - 1.0).max(Vec3::ZERO));
        let f = p - c;
        let (i, j, k) = (c.x as usize, c.y as usize, c.z as usize);
        let [sx, sy, sz] = g.step;
        let (gx, gy, gz) = (i + g.shift[0], j + g.shift[1], k + g.shift[2]);
        let v: [f32; 8] =
            if gx % BRICK != BRICK - 1 && gy % BRICK != BRICK - 1 && gz % BRICK != BRICK - 1 {
                // All eight corners in one brick.
                let b = gx / BRICK + g.bricks[0] * (gy / BRICK + g.bricks[1] * (gz / BRICK));
                let s = g.slots[b];
                if s & TILE_BIT != 0 {
                    [g.tiles[(s & !TILE_BIT) as usize]; 8]
                } else {
                    let base = s as usize * BRICK_VOXELS
                        + gx % BRICK
                        + BRICK * (gy % BRICK + BRICK * (gz % BRICK));
                    let (ox, oy, oz) = (sx, sy * BRICK, sz * BRICK * BRICK);
                    let l = &g.leaves;
                    [
                        l[base],
                        l[base + ox],
                        l[base + oy],
                        l[base + oy + ox],
                        l[base + oz],
                        l[base + oz + ox],
                        l[base + oz + oy],
                        l[base + oz + oy + ox],
                    ]
                }
            } else {
                [
                    g.at(i, j, k),
                    g.at(i + sx, j, k),
                    g.at(i, j + sy, k),
                    g.at(i + sx, j + sy, k),
                    g.at(i, j, k + sz),
                    g.at(i + sx, j, k + sz),
                    g.at(i, j + sy, k + sz),
                    g.at(i + sx, j + sy, k + sz),
                ]
            };
        let x00 = lerp(v[0], v[1], f.x);
        let x10 = lerp(v[2], v[3], f.x);
        let x01 = lerp(v[4], v[5], f.x);
        let x11 = lerp(v[6], v[7], f.x);
        lerp(lerp(x00, x10, f.y), lerp(x01, x11, f.y), f.z)
    }
}

impl Field for SparseNearest<'_> {
    fn index_max(&self) -> Vec3 {
        self.0.max
    }

    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        let g = self.0;
        let q = (p.clamp(Vec3::ZERO, g.max) + 0.5).floor().min(g.max);
        g.at(q.x as usize, q.y as usize, q.z as usize)
    }
}

impl Field for SparseTricubic<'_> {
    fn index_max(&self) -> Vec3 {
        self.0.max
    }

    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        let g = self.0;
        crate::volume::grid::tricubic_at(g.max, g.geometry.dims, p, |i, j, k| g.at(i, j, k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::grid::{GridView, Nearest, Tricubic, Trilinear};
    use glam::DVec3;

    /// A small deterministic generator (no dependency).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 40) as f32) / (1u64 << 24) as f32
        }
    }

    /// A mostly-empty field with leaves, a constant region and brick borders everywhere.
    fn test_volume(dims: [usize; 3]) -> Volume {
        let mut data = Vec::new();
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let (x, y, z) = (i as f32, j as f32, k as f32);
                    let r = ((x - 9.0).powi(2) + (y - 7.0).powi(2) + (z - 11.0).powi(2)).sqrt();
                    let v = if r < 6.0 {
                        1.0 + 0.3 * (0.9 * x).sin() * (0.4 * y + z).cos()
                    } else if (16..24).contains(&i) {
                        0.5
                    } else {
                        0.0
                    };
                    data.push(v);
                }
            }
        }
        Volume::new(
            Geometry::new(dims, DVec3::new(-1.0, 0.5, 2.0), DVec3::new(0.5, 0.25, 1.0)),
            VoxelData::F32(data),
        )
        .unwrap()
    }

    #[test]
    fn samples_equal_the_dense_copy_across_brick_borders() {
        let dense = test_volume([27, 19, 23]);
        let sparse = SparseVolume::from_volume(&dense, 0.0).unwrap();
        assert!(sparse.leaf_count() > 0 && sparse.leaf_count() < sparse.slots.len());
        let back = sparse.to_volume().unwrap();
        assert_eq!(back.data, dense.data);
        let VoxelData::F32(v) = &dense.data else {
            unreachable!()
        };
        let view = GridView::new(v, dense.geometry.dims);
        let max = Vec3::new(26.0, 18.0, 22.0);
        let mut rng = Lcg(7);
        for n in 0..20000 {
            let mut p = Vec3::new(rng.next(), rng.next(), rng.next()) * (max + 2.0) - 1.0;
            if n % 4 == 0 {
                // On and next to brick borders.
                p.x = (8 * (n % 3) + 7) as f32 + rng.next();
            }
            let (a, b) = (
                Trilinear(view).sample(p),
                SparseTrilinear(&sparse).sample(p),
            );
            assert!((a - b).abs() <= 1e-6, "trilinear at {p}: {a} vs {b}");
            assert_eq!(a.to_bits(), b.to_bits(), "trilinear at {p}");
            assert_eq!(
                Nearest(view).sample(p),
                SparseNearest(&sparse).sample(p),
                "nearest at {p}"
            );
            assert_eq!(
                Tricubic(view).sample(p),
                SparseTricubic(&sparse).sample(p),
                "tricubic at {p}"
            );
            assert_eq!(
                Trilinear(view).gradient(p),
                SparseTrilinear(&sparse).gradient(p),
                "gradient at {p}"
            );
        }
    }

    #[test]
    fn unaligned_offsets_keep_file_bricks() {
        // The file's box starts at index -5: local 0 is 3 voxels into brick -1.
        let g = Geometry::new([12, 4, 4], DVec3::ZERO, DVec3::ONE);
        let mut b = SparseBuilder::new(g, [-5, 0, 0], 0.0).unwrap();
        let leaf: Vec<f32> = (0..512).map(|n| (n % 8) as f32).collect();
        b.add_leaf([-8, 0, 0], &leaf).unwrap();
        b.add_tile([0, 0, 0], [7, 7, 7], 2.0).unwrap();
        assert!(b.add_leaf([-3, 0, 0], &leaf).is_err());
        let s = b.build();
        assert_eq!(s.brick_dims(), [2, 1, 1]);
        // Local i = file index i - 5: leaf value x = (i - 5) + 8.
        assert_eq!(s.at(0, 0, 0), 3.0);
        assert_eq!(s.at(4, 1, 2), 7.0);
        assert_eq!(s.at(5, 0, 0), 2.0);
        assert_eq!(SparseTrilinear(&s).sample(Vec3::new(4.5, 0.0, 0.0)), 4.5);
        assert_eq!(s.stats.range, Some((0.0, 7.0)));
    }

    #[test]
    fn bricks_are_macrocells_that_bound_their_samples() {
        let dense = test_volume([40, 16, 16]);
        let s = SparseVolume::from_volume(&dense, 0.0).unwrap();
        let m = s.macrocells();
        // x in [32, 40) and its neighbour [24, 32) are zero everywhere.
        assert_eq!(m.range_at(Vec3::new(35.0, 3.0, 3.0)), (0.0, 0.0));
        // [8, 16) holds the sphere.
        assert!(m.range_at(Vec3::new(9.0, 7.0, 11.0)).1 > 0.0);
        // Every sample lies in its brick's range.
        let mut rng = Lcg(3);
        for _ in 0..2000 {
            let p = Vec3::new(rng.next() * 39.0, rng.next() * 15.0, rng.next() * 15.0);
            let (lo, hi) = m.range_at(p);
            for v in [SparseTrilinear(&s).sample(p), SparseNearest(&s).sample(p)] {
                assert!(lo <= v && v <= hi, "{p}: {v} outside {lo}..{hi}");
            }
        }
    }

    #[test]
    fn memory_follows_the_occupied_bricks() {
        let g = Geometry::new([128, 128, 128], DVec3::ZERO, DVec3::ONE);
        let s = SparseVolume::from_fn(g, 0.0, |i, j, k| {
            let r =
                ((i as f32 - 64.0).powi(2) + (j as f32 - 64.0).powi(2) + (k as f32 - 64.0).powi(2))
                    .sqrt();
            if (r - 50.0).abs() < 1.5 {
                1.0
            } else {
                0.0
            }
        })
        .unwrap();
        assert!(
            s.memory_bytes() * 4 < s.dense_bytes(),
            "{} vs {}",
            s.memory_bytes(),
            s.dense_bytes()
        );
    }
}
