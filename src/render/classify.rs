//! Transfer-function classification of a field at a sample: colour, extinction, the world
//! gradient where shading or gradient opacity needs it, the tabulated opacity of a step,
//! with scalar clipping applied; and the extinction lookups shadow rays and path tracing
//! make through it.

use crate::render::overlay::ScalarClip;
use crate::render::scatter::{Cells, Extinction};
use crate::transfer::{ClassTable, TransferFunction};
use crate::volume::grid::Field;
use glam::{Mat3, Vec3};

/// Transfer-function classification of a field, with the gradient when it is needed.
pub(super) struct Classifier<'a, F> {
    pub(super) field: &'a F,
    pub(super) transfer: &'a TransferFunction,
    /// The value-only classification, tabulated (None when it needs the gradient).
    pub(super) table: Option<ClassTable<'a>>,
    /// Whether anything (gradient opacity, Levoy contours, shading) needs the gradient.
    pub(super) needs_gradient: bool,
    /// Index-space gradient -> world-space gradient.
    pub(super) grad_world: Mat3,
    /// Values outside these ranges contribute nothing.
    pub(super) scalar_clip: Option<&'a ScalarClip>,
    /// The cells on which shadow rays have a closed form ([`Extinction::cells`]).
    pub(super) cells: Option<Cells>,
}

/// A classified sample: colour, extinction, world gradient (zero when not needed), the
/// opacity of a segment of the frame's step (NaN when the table does not know it) and the
/// value.
pub(super) struct Classified {
    pub(super) color: Vec3,
    pub(super) sigma_t: f32,
    pub(super) gradient: Vec3,
    pub(super) step_opacity: f32,
    pub(super) value: f32,
}

impl<F: Field> Classifier<'_, F> {
    /// The classified sample at index position `p`.
    #[inline(always)]
    pub(super) fn classify(&self, p: Vec3) -> Classified {
        // Where the grid stores gradients with the values, one interpolation gives both;
        // elsewhere the gradient is taken only for visible samples.
        let (v, stored) = if F::GRADIENT_WITH_SAMPLE && self.needs_gradient {
            self.field.sample_with_gradient(p)
        } else {
            (self.field.sample(p), Vec3::ZERO)
        };
        let gradient = |visible: bool| match self.needs_gradient && visible {
            true if F::GRADIENT_WITH_SAMPLE => self.grad_world * stored,
            true => self.grad_world * self.field.gradient(p),
            false => Vec3::ZERO,
        };
        let weight = self.scalar_clip.map_or(1.0, |c| c.weight(v));
        if weight == 0.0 {
            return Classified {
                color: Vec3::ZERO,
                sigma_t: 0.0,
                gradient: Vec3::ZERO,
                step_opacity: f32::NAN,
                value: v,
            };
        }
        if let Some(table) = &self.table {
            // Only shading needs the gradient here: taken where the sample is visible.
            let (color, s, alpha) = table.classify(v);
            return Classified {
                color,
                sigma_t: s * weight,
                gradient: gradient(s > 0.0),
                // A soft clip's weight scales the extinction, not the opacity.
                step_opacity: if weight == 1.0 { alpha } else { f32::NAN },
                value: v,
            };
        }
        if !self.needs_gradient {
            let (color, s) = self.transfer.classify(v);
            return Classified {
                color,
                sigma_t: s * weight,
                gradient: Vec3::ZERO,
                step_opacity: f32::NAN,
                value: v,
            };
        }
        let g = gradient(true);
        let (color, s) = self.transfer.classify_with_gradient(v, g.length());
        Classified {
            color,
            sigma_t: s * weight,
            gradient: g,
            step_opacity: f32::NAN,
            value: v,
        }
    }
}

impl<F: Field> Extinction for Classifier<'_, F> {
    fn sigma_t(&self, p: Vec3) -> f32 {
        self.classify(p).sigma_t
    }

    fn index_max(&self) -> Vec3 {
        self.field.index_max()
    }

    fn sigma_and_value(&self, p: Vec3) -> (f32, f32) {
        if self.transfer.needs_gradient() {
            let c = self.classify(p);
            return (c.sigma_t, c.value);
        }
        let v = self.field.sample(p);
        (self.sigma_of_value(v), v)
    }

    fn cells(&self) -> Option<Cells> {
        self.cells
    }

    fn cell_values(&self, c: [usize; 3]) -> [f64; 8] {
        self.field.cell(c)
    }

    fn sigma_of_value(&self, v: f32) -> f32 {
        let weight = self.scalar_clip.map_or(1.0, |c| c.weight(v));
        if weight == 0.0 {
            return 0.0;
        }
        let sigma = match &self.table {
            Some(table) => table.classify(v).1,
            None => self.transfer.classify(v).1,
        };
        sigma * weight
    }
}
