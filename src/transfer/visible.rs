//! The value ranges a transfer function can make visible: what empty-space skipping tests
//! each macrocell's value range against.

use super::{Opacity, TransferFunction};

/// Value intervals whose classification may be non-zero.
#[derive(Clone, Debug, PartialEq)]
pub struct VisibleRanges(Vec<(f32, f32)>);

impl VisibleRanges {
    /// The given value intervals.
    pub fn new(ranges: Vec<(f32, f32)>) -> VisibleRanges {
        VisibleRanges(ranges)
    }

    /// The intervals the opacity of `transfer` may make non-zero, intersected with
    /// `clip_support` (the value ranges scalar clipping keeps, when it clips).
    /// None when every value may be visible (e.g. Levoy contours, whose opacity depends
    /// on the gradient only).
    pub fn of(
        transfer: &TransferFunction,
        clip_support: Option<&[(f32, f32)]>,
    ) -> Option<VisibleRanges> {
        let nodes: Vec<(f32, f32)> = match &transfer.opacity {
            Opacity::PerUnitDistance { opacity, .. } => {
                opacity.nodes().map(|(x, y)| (x, y[0])).collect()
            }
            Opacity::Extinction(e) => e.nodes().map(|(x, y)| (x, y[0])).collect(),
            Opacity::Levoy { .. } => return None,
        };
        let mut ranges = Vec::new();
        let (first, last) = (nodes[0], nodes[nodes.len() - 1]);
        if first.1 > 0.0 {
            ranges.push((f32::NEG_INFINITY, first.0));
        }
        for w in nodes.windows(2) {
            if w[0].1 > 0.0 || w[1].1 > 0.0 {
                ranges.push((w[0].0, w[1].0));
            }
        }
        if last.1 > 0.0 {
            ranges.push((last.0, f32::INFINITY));
        }
        if let Some(support) = clip_support {
            ranges = ranges
                .iter()
                .flat_map(|&(a, b)| support.iter().map(move |&(c, d)| (a.max(c), b.min(d))))
                .filter(|(a, b)| a <= b)
                .collect();
        }
        Some(VisibleRanges(ranges))
    }

    /// The smallest interval holding every visible value; None when no value is visible.
    pub fn span(&self) -> Option<(f32, f32)> {
        let lo = self.0.iter().map(|r| r.0).reduce(f32::min)?;
        let hi = self.0.iter().map(|r| r.1).reduce(f32::max)?;
        Some((lo, hi))
    }

    /// Whether any value in `[lo, hi]` may be visible.
    #[inline]
    pub fn intersects(&self, (lo, hi): (f32, f32)) -> bool {
        self.0.iter().any(|&(a, b)| lo <= b && hi >= a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::Piecewise;

    #[test]
    fn visible_ranges_from_opacity_nodes_and_clipping() {
        let tf = TransferFunction::new(
            Piecewise::new(&[(0.0, [1.0, 1.0, 1.0])]).unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(&[
                    (0.0, [0.0]),
                    (1.0, [0.0]),
                    (2.0, [0.5]),
                    (3.0, [0.0]),
                    (5.0, [0.0]),
                ])
                .unwrap(),
                unit_distance: 1.0,
            },
        );
        let r = VisibleRanges::of(&tf, None).unwrap();
        assert_eq!(r, VisibleRanges(vec![(1.0, 2.0), (2.0, 3.0)]));
        assert!(!r.intersects((3.5, 4.5)) && r.intersects((2.9, 9.0)));
        let c = VisibleRanges::of(&tf, Some(&[(2.5, 10.0)])).unwrap();
        assert_eq!(c, VisibleRanges(vec![(2.5, 3.0)]));
    }
}
