//! `volbatch info FILE`: a volume file (a VTK file's geometry and arrays with their
//! histograms, percentiles and sums; a `.vdb` file's grids and the values of the grid a
//! scene reads by default) or a frame (an EXR's or a PNG's size, channels and volbatch's
//! header attributes), by the file's extension.

use crate::error::{Error, Result};
use crate::output::read_exr;
use std::fmt::Write as _;
use std::path::Path;

/// The text `volbatch info` prints for `path`.
pub fn describe(path: &Path) -> Result<String> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("exr") => describe_exr(path),
        Some("png") => describe_png(path),
        _ if crate::volume::vdb::is_vdb_path(path) => describe_vdb(path),
        _ => crate::volume::vtk::describe(path),
    }
}

fn describe_exr(path: &Path) -> Result<String> {
    let meta = exr::meta::MetaData::read_from_file(path, false)
        .map_err(|e| Error::input(path, format!("not a readable EXR image: {e}")))?;
    let mut s = String::new();
    let _ = writeln!(s, "file:        {}", path.display());
    let _ = writeln!(s, "format:      OpenEXR, {} part(s)", meta.headers.len());
    for (i, h) in meta.headers.iter().enumerate() {
        let size = h.layer_size;
        let _ = writeln!(
            s,
            "part {i}:      {} x {} pixels, {:?} compression",
            size.0, size.1, h.compression
        );
        let channels: Vec<String> = h
            .channels
            .list
            .iter()
            .map(|c| {
                format!(
                    "{} ({})",
                    c.name,
                    format!("{:?}", c.sample_type).to_lowercase()
                )
            })
            .collect();
        let _ = writeln!(s, "channels:    {}", channels.join(", "));
    }
    let img = read_exr(path)?;
    attributes(&mut s, &img.attributes);
    Ok(s)
}

fn describe_png(path: &Path) -> Result<String> {
    let (w, h, text) = crate::output::png::read_info(path)?;
    let mut s = String::new();
    let _ = writeln!(s, "file:        {}", path.display());
    let _ = writeln!(s, "format:      PNG, 8-bit sRGB");
    let _ = writeln!(s, "size:        {w} x {h} pixels");
    attributes(&mut s, &text);
    Ok(s)
}

/// The header attributes, volbatch's (`software`, `volbatch/...`) first.
fn attributes(s: &mut String, attrs: &std::collections::BTreeMap<String, String>) {
    let ours = |k: &str| k == crate::output::ATTR_SOFTWARE || k.starts_with("volbatch/");
    let _ = writeln!(s, "attributes:");
    let (mine, other): (Vec<_>, Vec<_>) = attrs.iter().partition(|(k, _)| ours(k));
    for (k, v) in mine.into_iter().chain(other) {
        let _ = writeln!(s, "  {k:<24} {v}");
    }
}

fn describe_vdb(path: &Path) -> Result<String> {
    let mut s = crate::volume::vdb::describe(path)?;
    // The values of the grid a scene reads without `grid = "..."`, over its box.
    let Ok(grid) = crate::volume::vdb::load(path, None) else {
        return Ok(s);
    };
    let v = &grid.volume;
    let [nx, ny, nz] = v.geometry.dims;
    const MOST: usize = 1 << 28;
    if nx * ny * nz > MOST {
        let _ = writeln!(
            s,
            "values: the grid's box has more than 2^28 voxels; no histogram"
        );
        return Ok(s);
    }
    let summary = crate::volume::histogram::summarize(v.stats.range, false, |f| {
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    f(v.at(i, j, k) as f64);
                }
            }
        }
    });
    let _ = writeln!(
        s,
        "values of grid `{}` over its box (inactive voxels count as the background):",
        grid.info.name
    );
    s += &summary.to_text("  ");
    Ok(s)
}
