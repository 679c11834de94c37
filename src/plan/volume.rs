//! `[volume]` -> the volume: a file (VTK or OpenVDB, the array and component chosen) or a
//! procedural field sampled on a grid or evaluated in closed form.

use crate::error::{Error, Result};
use crate::scene::{self, Evaluate, Scene};
use crate::volume::paged::PagedVolume;
use crate::volume::procedural::Procedural;
use crate::volume::vtk::{ArraySelect, Component};
use crate::volume::{Geometry, Volume, VolumeSource};
use glam::DVec3;

/// Reads one volume file: the single place a file source is loaded (also used by the job
/// for the files of a time-varying source).
pub fn load_file(path: &std::path::Path, select: &ArraySelect) -> Result<Volume> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => {}
        Ok(m) if m.is_dir() => return Err(Error::input(path, "is a directory, not a volume file")),
        Ok(_) => {
            return Err(Error::input(
                path,
                "is not a regular file (a device, FIFO or socket)",
            ))
        }
        Err(_) => return Err(Error::input(path, "the volume file does not exist")),
    }
    if crate::volume::vdb::is_vdb_path(path) {
        // A dense copy of the grid's box (sequences); single files stay sparse (load_source).
        return crate::volume::vdb::load_dense(path, select.array.as_deref());
    }
    crate::volume::vtk::load(path, select)
}

/// As [`load_file`], keeping a `.vdb` grid sparse ([`VolumeSource::Sparse`]); `select.array`
/// is the grid name there. A VTK file too large for the memory left is read by bricks
/// ([`PagedVolume`]), in what remains after `reserve` bytes (the frames' buffers).
pub fn load_source(
    path: &std::path::Path,
    select: &ArraySelect,
    reserve: u64,
) -> Result<VolumeSource> {
    if crate::volume::vdb::is_vdb_path(path) && path.is_file() {
        if !matches!(select.component, Component::Index(0)) {
            return Err(Error::usage(format!(
                "{}: `component` selects a component of a VTK array; a .vdb grid is scalar (remove the key)",
                path.display()
            )));
        }
        return crate::volume::vdb::load(path, select.array.as_deref())
            .map(|g| VolumeSource::Sparse(g.volume));
    }
    if let Some(v) = paged(path, select, reserve)? {
        return Ok(VolumeSource::Paged(std::sync::Arc::new(v)));
    }
    load_file(path, select)
        .map(VolumeSource::Grid)
        .map_err(|mut e| {
            // Too large for memory and not read by bricks: say why, and how to convert it.
            if e.message.contains(" of memory") {
                if let Ok(Err(why)) = crate::volume::vtk::locate(path, select) {
                    e.message += &format!(
                        "; it is not read by bricks within the limit because {why}: store it as appended \
                         binary data (`volbatch convert {} OUT.vti`, read fastest with `--compression none`) \
                         to render it in less memory",
                        path.display()
                    );
                }
            }
            e
        })
}

/// The file's volume read by bricks ([`PagedVolume`]) when it would take more than half of
/// the memory the process may take and its values can be read in place (None: it is
/// loaded into memory). The bricks get half of what is left after the process's
/// resident memory and `reserve`.
fn paged(
    path: &std::path::Path,
    select: &ArraySelect,
    reserve: u64,
) -> Result<Option<PagedVolume>> {
    let Some((cap, _)) = crate::memory::available() else {
        return Ok(None);
    };
    // Anything but a regular file is left to `load_file`, which says what it is; values
    // that lie in the file as they are take at most its bytes, so a file within the bound
    // fits, and compressed `.vti` values at most `vtk::MAX_COMPRESSION_RATIO` times them.
    // A `.pvti` lists its pieces: they are located whatever its own size.
    let ext = |x: &str| path.extension().is_some_and(|e| e.eq_ignore_ascii_case(x));
    let most = |len: u64| match (ext("vti"), ext("pvti")) {
        (true, _) => len.saturating_mul(crate::volume::vtk::MAX_COMPRESSION_RATIO as u64),
        (_, true) => u64::MAX,
        _ => len,
    };
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() && most(m.len()) > cap / 2 => {}
        _ => return Ok(None),
    }
    let Ok(located) = crate::volume::vtk::locate(path, select)? else {
        return Ok(None);
    };
    let bytes = located.geometry.voxel_count() as u64 * located.ty.size_bytes() as u64;
    if bytes <= cap / 2 {
        return Ok(None);
    }
    let used = crate::memory::rss().unwrap_or(0).saturating_add(reserve);
    let budget = cap.saturating_sub(used) / 2;
    PagedVolume::open(path, located.geometry, located.ty, located.pieces, budget)
        .map(Some)
        .map_err(|m| Error::input(path, m))
}

/// The file of a time-varying source that the job's first frame shows, with errors that
/// point at the scene ([`at_scene`]).
pub(super) fn load_sequence_file(
    scene: &Scene,
    path: &std::path::Path,
    select: &ArraySelect,
) -> Result<Volume> {
    load_file(path, select).map_err(|e| sequence_error(scene, e))
}

/// An error about a time-varying source's files, at its `source` or `sources` key.
pub(super) fn sequence_error(scene: &Scene, e: Error) -> Error {
    let v = &scene.file.volume;
    let span = v
        .source
        .as_ref()
        .map(|s| s.span())
        .or_else(|| v.sources.as_ref().map(|s| s.span()))
        .unwrap_or(0..0);
    at_scene(scene, span, e)
}

/// A volume file's error as a scene error: a missing or unusable file at `source` (still
/// an input error, exit 3), a wrong `array` (or `grid`) or `component` at that key (a
/// usage error, exit 2: the scene asks for what the file does not have).
fn at_scene(scene: &Scene, source: std::ops::Range<usize>, e: Error) -> Error {
    let v = &scene.file.volume;
    let key = |k: Option<std::ops::Range<usize>>| k.unwrap_or_else(|| source.clone());
    let m = &e.message;
    let component = m.contains(": component ") || m.contains(": `component`");
    let array = m.contains(": no array named") || m.contains(": no grid named");
    if component || array {
        let span = if component {
            key(v.component.as_ref().map(|c| c.span()))
        } else {
            key(v
                .array
                .as_ref()
                .map(|a| a.span())
                .or_else(|| v.grid.as_ref().map(|g| g.span())))
        };
        return scene.error_at(span, e.message);
    }
    let mut located = scene.error_at(source, e.message);
    located.kind = e.kind;
    located
}

/// `array` and `component` of `[volume]` as the reader's selection.
pub(super) fn array_select(scene: &Scene) -> Result<ArraySelect> {
    let v = &scene.file.volume;
    let component = match v.component.as_ref() {
        None => Component::default(),
        Some(c) => match c.get_ref() {
            scene::ComponentKey::Index(i) => Component::Index(*i),
            scene::ComponentKey::Name(n) if n == "magnitude" => Component::Magnitude,
            scene::ComponentKey::Name(n) => {
                return Err(scene.error_at(
                    c.span(),
                    format!("component `{n}`: write an index (0, 1, ...) or \"magnitude\""),
                ))
            }
        },
    };
    // For a .vdb source the grid name (`grid = "name"`, or `array`) travels as `array`.
    let grid_name = v
        .grid
        .as_ref()
        .and_then(|g| g.get_ref().name().map(|n| (g.span(), n.to_owned())));
    let array = match (v.array.as_ref(), grid_name) {
        (Some(_), Some((span, _))) => {
            return Err(scene.error_at(
                span,
                "give the .vdb grid name once: `grid` or `array`, not both",
            ))
        }
        (Some(a), None) => Some(a.get_ref().clone()),
        (None, Some((_, n))) => Some(n),
        (None, None) => None,
    };
    Ok(ArraySelect { array, component })
}

pub(super) fn load_volume(scene: &Scene) -> Result<VolumeSource> {
    let v = &scene.file.volume;
    let procedural = procedural_field(v);
    let chosen = usize::from(v.source.is_some()) + procedural.len();
    if chosen != 1 {
        return Err(scene.error_at(
            0..0,
            format!(
                "[volume] needs exactly one of `source` or a procedural table ([volume.gaussian], \
                 [volume.sphere], [volume.ramp], [volume.box], [volume.marschner-lobb]); found {chosen}"
            ),
        ));
    }
    if let Some(source) = &v.source {
        if let Some(grid) = &v.grid {
            let vdb = crate::volume::vdb::is_vdb_path(std::path::Path::new(source.get_ref()));
            match grid.get_ref() {
                scene::GridKey::Params(_) => {
                    return Err(scene.error_at(
                        grid.span(),
                        "[volume.grid] is for procedural fields; a file brings its own grid \
                         (for a .vdb file, `grid = \"name\"` picks one of its grids)",
                    ))
                }
                scene::GridKey::Name(_) if !vdb => {
                    return Err(scene.error_at(
                        grid.span(),
                        "`grid = \"name\"` picks a grid of a .vdb file; a VTK file's data is chosen with `array`",
                    ))
                }
                scene::GridKey::Name(_) => {}
            }
        }
        if v.evaluate == Evaluate::Analytic {
            return Err(scene.error_at(
                source.span(),
                "evaluate = \"analytic\" needs a procedural field, not a file",
            ));
        }
        let path = super::normalised(&scene.base_dir().join(source.get_ref()));
        let select = array_select(scene)?;
        // The film and the encoded frame (the planner checks the film's own size).
        let o = &scene.file.output;
        let pixels = *o.width.get_ref() as u64 * *o.height.get_ref() as u64;
        let reserve = pixels.saturating_mul(2 * super::render::FRAME_BYTES_PER_PIXEL as u64);
        return load_source(&path, &select, reserve).map_err(|e| at_scene(scene, source.span(), e));
    }
    let file_key = v
        .array
        .as_ref()
        .map(|a| a.span())
        .or_else(|| v.component.as_ref().map(|c| c.span()));
    if let Some(key) = file_key {
        return Err(scene.error_at(key, "`array` and `component` apply to a file `source` only"));
    }
    let (span, field) = procedural.into_iter().next().expect("one procedural table");
    check_procedural(&field).map_err(|m| scene.error_at(span.clone(), m))?;
    if let Some(g) = v.grid.as_ref().filter(|g| g.get_ref().name().is_some()) {
        return Err(scene.error_at(g.span(), "`grid = \"name\"` picks a grid of a .vdb `source`; a procedural grid is a [volume.grid] table"));
    }
    let grid = v
        .grid
        .as_ref()
        .and_then(|g| g.get_ref().params().cloned())
        .unwrap_or_default();
    let grid_span = v.grid.as_ref().map_or(span.clone(), |g| g.span());
    let geometry = procedural_geometry(&grid).map_err(|m| scene.error_at(grid_span.clone(), m))?;
    match v.evaluate {
        Evaluate::Grid => {
            let bytes = geometry.voxel_count() as u128 * 4;
            let what = format!("the {:?} float32 grid", geometry.dims);
            crate::memory::check(bytes, &what).map_err(|m| scene.error_at(grid_span.clone(), m))?;
            field
                .to_volume(geometry)
                .map(VolumeSource::Grid)
                .map_err(|e| scene.error_at(span, e.message))
        }
        Evaluate::Analytic => Ok(VolumeSource::Analytic { field, geometry }),
    }
}

/// The procedural tables present in `[volume]`, with their spans.
fn procedural_field(v: &scene::VolumeSection) -> Vec<(std::ops::Range<usize>, Procedural)> {
    let d = DVec3::from_array;
    let mut out = Vec::new();
    if let Some(g) = &v.gaussian {
        let p = g.get_ref();
        out.push((
            g.span(),
            Procedural::Gaussian {
                center: d(p.center),
                sigma: p.sigma,
                amplitude: p.amplitude,
            },
        ));
    }
    if let Some(s) = &v.sphere {
        let p = s.get_ref();
        out.push((
            s.span(),
            Procedural::Sphere {
                center: d(p.center),
                radius: p.radius,
            },
        ));
    }
    if let Some(r) = &v.ramp {
        let p = r.get_ref();
        out.push((
            r.span(),
            Procedural::Ramp {
                gradient: d(p.gradient),
                offset: p.offset,
            },
        ));
    }
    if let Some(b) = &v.constant_box {
        out.push((
            b.span(),
            Procedural::Constant {
                value: b.get_ref().value,
            },
        ));
    }
    if let Some(m) = &v.marschner_lobb {
        let p = m.get_ref();
        out.push((
            m.span(),
            Procedural::MarschnerLobb {
                fm: p.fm,
                alpha: p.alpha,
            },
        ));
    }
    out
}

/// `[volume.grid]` -> geometry; by default the grid spans [-1, 1]^3.
fn procedural_geometry(g: &scene::GridParams) -> Result<Geometry, String> {
    let dims = g.dimensions;
    if dims.iter().any(|&n| n < 2) || dims.iter().map(|&n| n as u128).product::<u128>() > 1 << 31 {
        return Err(format!(
            "grid dimensions {dims:?}: each must be >= 2 and the product <= 2^31"
        ));
    }
    let extent = DVec3::new(
        (dims[0] - 1) as f64,
        (dims[1] - 1) as f64,
        (dims[2] - 1) as f64,
    );
    let spacing = g
        .spacing
        .map(DVec3::from_array)
        .unwrap_or(DVec3::splat(2.0) / extent);
    let origin = g
        .origin
        .map(DVec3::from_array)
        .unwrap_or(-0.5 * spacing * extent);
    let geometry = Geometry::new(dims, origin, spacing);
    geometry.validate().map_err(|e| e.message)?;
    Ok(geometry)
}

/// Parameters for which a procedural field is finite everywhere.
fn check_procedural(field: &Procedural) -> Result<(), String> {
    let ok = match *field {
        Procedural::Gaussian {
            center,
            sigma,
            amplitude,
        } => center.is_finite() && sigma > 0.0 && sigma.is_finite() && amplitude.is_finite(),
        Procedural::Sphere { center, radius } => center.is_finite() && radius.is_finite(),
        Procedural::Ramp { gradient, offset } => gradient.is_finite() && offset.is_finite(),
        Procedural::Constant { value } => value.is_finite(),
        Procedural::MarschnerLobb { fm, alpha } => {
            fm.is_finite() && alpha.is_finite() && alpha > -1.0
        }
    };
    if ok {
        Ok(())
    } else {
        Err(format!("procedural parameters {field:?} must be finite (gaussian sigma > 0, marschner-lobb alpha > -1)"))
    }
}
