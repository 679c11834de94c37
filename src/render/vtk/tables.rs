//! VTK's colour and opacity tables of a frame (`UpdateColorTable`): 32768 entries over the
//! data range for float data, one per integer value for integer data, opacity-corrected in
//! composite mode before 15-bit quantisation, and the grid of table indices the caster
//! interpolates.

use super::*;

/// VTK's colour and opacity tables of one frame (`UpdateColorTable`).
#[derive(Clone, Debug, PartialEq)]
pub struct Tables {
    /// Entries: 32768 for float data or wide integer ranges, else one per integer value.
    pub size: usize,
    /// index(v) = unsigned((v + shift) * scale), in f32 (f64 for double data).
    pub shift: f32,
    pub scale: f32,
    /// 15-bit colour per entry (not premultiplied).
    pub color: Vec<[u16; 3]>,
    /// 15-bit opacity per entry (opacity-corrected for the composite blend).
    pub opacity: Vec<u16>,
}

/// A piecewise-linear function as VTK's `GetTable` evaluates it: clamped at the ends, a
/// node at equal value replaces the earlier one (`AddPoint`).
fn vtk_eval<const N: usize>(nodes: &[(f64, [f64; N])], x: f64) -> [f64; N] {
    let idx = nodes.partition_point(|n| x > n.0);
    if idx == 0 {
        return nodes[0].1;
    }
    if idx == nodes.len() {
        return nodes[idx - 1].1;
    }
    let ((x1, y1), (x2, y2)) = (nodes[idx - 1], nodes[idx]);
    let s = (x - x1) / (x2 - x1);
    std::array::from_fn(|k| (1.0 - s) * y1[k] + s * y2[k])
}

fn dedup<const N: usize>(nodes: impl Iterator<Item = (f32, [f32; N])>) -> Vec<(f64, [f64; N])> {
    let mut out: Vec<(f64, [f64; N])> = Vec::new();
    for (x, y) in nodes {
        let n = (x as f64, y.map(|v| v as f64));
        match out.last_mut() {
            Some(last) if last.0 == n.0 => *last = n,
            _ => out.push(n),
        }
    }
    out
}

/// `uint16(x * 32767 + 0.5)` (saturating).
#[inline]
pub(super) fn quantise(x: f64) -> u16 {
    (x * FP_SCALE + 0.5).clamp(0.0, 65535.0) as u16
}

impl Tables {
    /// The tables for data with value range `range` (`integer`: an integer scalar type),
    /// a frame's transfer function, blend mode and sample distance (world units).
    pub fn new(
        range: (f64, f64),
        integer: bool,
        transfer: &TransferFunction,
        blend: Blend,
        sample_distance: f64,
    ) -> Tables {
        let (lo, hi) = range;
        let (size, shift, scale) = if integer && hi - lo < 32767.0 {
            ((hi - lo) as usize + 1, (-lo) as f32, 1.0f32)
        } else {
            let scale = if hi - lo != 0.0 {
                32767.0 / (hi - lo)
            } else {
                1.0
            };
            (32768, (-lo) as f32, scale as f32)
        };
        let color_nodes = dedup(transfer.color.nodes());
        let (opacity_nodes, unit) = match &transfer.opacity {
            Opacity::PerUnitDistance {
                opacity,
                unit_distance,
            } => (dedup(opacity.nodes()), *unit_distance as f64),
            _ => (vec![(0.0, [0.0])], 1.0),
        };
        let factor = sample_distance / unit;
        let at = |i: usize| {
            if size > 1 {
                lo + (i as f64 / (size - 1) as f64) * (hi - lo)
            } else {
                0.5 * (lo + hi)
            }
        };
        let mut color = Vec::with_capacity(size);
        let mut opacity = Vec::with_capacity(size);
        for i in 0..size {
            let x = at(i);
            let c = vtk_eval(&color_nodes, x);
            color.push(c.map(|v| quantise(v as f32 as f64)));
            let mut a = vtk_eval(&opacity_nodes, x)[0] as f32;
            if blend == Blend::Composite && a > 0.0001 {
                a = (1.0 - (1.0 - a as f64).powf(factor)) as f32;
            }
            opacity.push(quantise(a as f64));
        }
        Tables {
            size,
            shift,
            scale,
            color,
            opacity,
        }
    }

    /// The table index of a value (f32 arithmetic, as VTK does for all but double data).
    #[inline]
    pub fn index_f32(&self, v: f32) -> u16 {
        let i = ((v + self.shift) * self.scale) as u32;
        i.min(self.size as u32 - 1) as u16
    }

    /// The table index of a double value.
    #[inline]
    pub fn index_f64(&self, v: f64) -> u16 {
        let i = ((v + self.shift as f64) * self.scale as f64) as u32;
        i.min(self.size as u32 - 1) as u16
    }

    /// Premultiplied 15-bit colour and opacity of entry `i` (`LookupColorUS`).
    #[inline]
    pub(super) fn lookup(&self, i: u16) -> [u32; 4] {
        let a = self.opacity[i as usize] as u32;
        let c = self.color[i as usize];
        let m = |k: usize| (c[k] as u32 * a + 0x7fff) >> FP_SHIFT;
        [m(0), m(1), m(2), a]
    }
}

/// Table indices of every voxel.
pub(super) fn index_grid<T: Voxel>(data: &[T], tables: &Tables) -> Vec<u16> {
    if T::TYPE == ScalarType::F64 {
        data.par_iter()
            .map(|v| tables.index_f64(v.to_f64()))
            .collect()
    } else {
        data.par_iter()
            .map(|v| tables.index_f32(v.to_f32()))
            .collect()
    }
}

pub(super) fn is_integer(t: ScalarType) -> bool {
    !matches!(t, ScalarType::F32 | ScalarType::F64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::vtk::tests::tf;

    #[test]
    fn tables_for_u8_data_have_one_entry_per_value() {
        let t = tf(
            &[(0.0, [0.0, 0.0, 0.0]), (255.0, [1.0, 1.0, 1.0])],
            &[(0.0, [0.0]), (255.0, [1.0])],
            1.0,
        );
        let tables = Tables::new((10.0, 200.0), true, &t, Blend::Maximum, 0.5);
        assert_eq!(tables.size, 191);
        assert_eq!(tables.index_f32(10.0), 0);
        assert_eq!(tables.index_f32(11.0), 1);
        assert_eq!(tables.index_f32(200.0), 190);
        // Entry i is the function at value 10 + i, quantised to 15 bits.
        assert_eq!(
            tables.opacity[90],
            quantise((100.0f64 / 255.0) as f32 as f64)
        );
        assert_eq!(
            tables.color[190][0],
            quantise((200.0f64 / 255.0) as f32 as f64)
        );
    }

    #[test]
    fn tables_for_float_data_span_the_data_range_in_32768_entries() {
        let t = tf(
            &[(0.0, [1.0, 0.5, 0.0])],
            &[(-1.0, [0.0]), (3.0, [1.0])],
            1.0,
        );
        let tables = Tables::new((-1.0, 3.0), false, &t, Blend::Additive, 0.5);
        assert_eq!(tables.size, 32768);
        assert_eq!(tables.index_f32(-1.0), 0);
        assert_eq!(tables.index_f32(1.0), 16383);
        assert!(tables.index_f32(3.0) >= 32766);
        assert_eq!(
            tables.index_f32(-5.0),
            0,
            "below the range clamps to entry 0"
        );
        // Uncorrected (additive): a linear ramp 0..1 over the entries, uint16(a * 32767 + 0.5).
        assert_eq!(tables.opacity[0], 0);
        assert_eq!(tables.opacity[32767], 32767);
        assert_eq!(
            tables.opacity[16384],
            quantise((16384.0 / 32767.0) as f32 as f64)
        );
        assert_eq!(tables.color[5], [32767, quantise(0.5), 0]);
        // A wide integer range also uses 32768 scaled entries.
        assert_eq!(
            Tables::new((0.0, 70000.0), true, &t, Blend::Additive, 0.5).size,
            32768
        );
    }

    #[test]
    fn opacity_correction_only_in_composite_and_before_quantisation() {
        let t = tf(
            &[(0.0, [1.0, 1.0, 1.0])],
            &[(0.0, [0.00005]), (1.0, [0.3])],
            0.25,
        );
        let comp = Tables::new((0.0, 1.0), false, &t, Blend::Composite, 0.5);
        let add = Tables::new((0.0, 1.0), false, &t, Blend::Additive, 0.5);
        let max = Tables::new((0.0, 1.0), false, &t, Blend::Maximum, 0.5);
        // factor 2: 1 - 0.7^2 = 0.51.
        assert_eq!(
            comp.opacity[32767],
            quantise((1.0 - 0.7f64.powf(2.0)) as f32 as f64)
        );
        assert_eq!(add.opacity[32767], quantise(0.3f32 as f64));
        assert_eq!(add.opacity, max.opacity);
        // Entries <= 0.0001 are not corrected: 0.00005 stays, quantised to 2.
        assert_eq!(comp.opacity[0], 2);
        assert_eq!(add.opacity[0], 2);
    }
}
