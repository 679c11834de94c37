//! Where the renderer gets scalar values from: a dense grid, a grid read by bricks from its
//! file, a sparse brick volume, or a procedural field evaluated in closed form.

use super::macrocells::Macrocells;
use super::paged::PagedVolume;
use super::procedural::Procedural;
use super::sparse::SparseVolume;
use super::{Geometry, Volume};

/// Where the renderer gets scalar values from.
#[derive(Clone, Debug)]
pub enum VolumeSource {
    /// A sampled grid (from a file, or a procedural field sampled on its grid).
    Grid(Volume),
    /// A procedural field evaluated in closed form at every sample; the geometry gives
    /// its bounds and voxel size.
    Analytic {
        field: Procedural,
        geometry: Geometry,
    },
    /// A sparse brick volume (a `.vdb` grid), sampled without a dense copy.
    Sparse(SparseVolume),
    /// A grid larger than the memory limit, read by bricks from its file.
    Paged(std::sync::Arc<PagedVolume>),
}

impl VolumeSource {
    /// The finite value range (an analytic field's over its grid points).
    pub fn value_range(&self) -> (f64, f64) {
        match self {
            VolumeSource::Grid(v) => v.value_range(),
            VolumeSource::Sparse(v) => v.stats.range.unwrap_or((0.0, 0.0)),
            VolumeSource::Paged(v) => v.value_range(),
            VolumeSource::Analytic { field, geometry } => field
                .to_volume(geometry.clone())
                .map(|v| v.value_range())
                .unwrap_or((0.0, 0.0)),
        }
    }

    /// Min/max macrocells for empty-space skipping (none for analytic fields).
    pub fn macrocells(&self) -> Option<&Macrocells> {
        match self {
            VolumeSource::Grid(v) => Some(v.macrocells()),
            VolumeSource::Sparse(v) => Some(v.macrocells()),
            VolumeSource::Paged(v) => Some(v.macrocells()),
            VolumeSource::Analytic { .. } => None,
        }
    }

    pub fn geometry(&self) -> &Geometry {
        match self {
            VolumeSource::Grid(v) => &v.geometry,
            VolumeSource::Analytic { geometry, .. } => geometry,
            VolumeSource::Sparse(v) => &v.geometry,
            VolumeSource::Paged(v) => &v.geometry,
        }
    }
}
