//! Writer for `.vti`: one point-data array in the volume's own type, appended raw binary,
//! zlib-compressed in 32 KiB blocks (or not compressed: values a renderer can read in place
//! by bricks, `volume::paged`), UInt64 headers, little-endian, with the `Direction` matrix. Written to a temporary name beside the target and renamed, so a crash never
//! leaves a half-written file under the real name.

use crate::volume::{Volume, VoxelData};
use crate::{Error, Result};
use std::io::Write;
use std::path::Path;

const BLOCK: usize = 32 * 1024;

/// `data` as one zlib stream, at `z`'s level (into libdeflate's worst-case bound, so an
/// error is not expected).
pub(crate) fn zlib(
    z: &mut libdeflater::Compressor,
    data: &[u8],
) -> std::result::Result<Vec<u8>, libdeflater::CompressionError> {
    let mut out = vec![0; z.zlib_compress_bound(data.len())];
    let n = z.zlib_compress(data, &mut out)?;
    out.truncate(n);
    // Not the bound's worth of memory per block kept until the file is written.
    out.shrink_to_fit();
    Ok(out)
}

fn le_bytes(data: &VoxelData) -> Vec<u8> {
    macro_rules! le {
        ($v:expr) => {
            $v.iter().flat_map(|x| x.to_le_bytes()).collect()
        };
    }
    match data {
        VoxelData::U8(v) => v.clone(),
        VoxelData::I8(v) => le!(v),
        VoxelData::U16(v) => le!(v),
        VoxelData::I16(v) => le!(v),
        VoxelData::U32(v) => le!(v),
        VoxelData::I32(v) => le!(v),
        VoxelData::U64(v) => le!(v),
        VoxelData::I64(v) => le!(v),
        VoxelData::F32(v) => le!(v),
        VoxelData::F64(v) => le!(v),
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Writes `volume` to `path` as a `.vti` with one point array named `array_name`.
///
/// The `Origin` is the volume's first grid point and the `WholeExtent` starts at 0, so the
/// geometry round-trips exactly (f64 values are written with Rust's shortest exact form).
pub fn write_vti(path: &Path, volume: &Volume, array_name: &str) -> Result<()> {
    write_vti_as(path, volume, array_name, Compression::Zlib)
}

/// How [`write_vti_as`] stores the values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Compression {
    /// As they are: read in place, by bricks, when the volume exceeds the memory limit.
    None,
    /// zlib in 32 KiB blocks (level 6), as VTK's `vtkZLibDataCompressor`.
    Zlib,
}

/// [`write_vti`] with the values stored as `compression` says.
pub fn write_vti_as(
    path: &Path,
    volume: &Volume,
    array_name: &str,
    compression: Compression,
) -> Result<()> {
    let raw = le_bytes(&volume.data);
    if compression == Compression::None {
        let header = (raw.len() as u64).to_le_bytes().to_vec();
        return write_file(path, &vti_head(volume, array_name, ""), &header, &[raw]);
    }
    // Level 6, zlib's default.
    let mut z = libdeflater::Compressor::new(libdeflater::CompressionLvl::default());
    let blocks = raw
        .chunks(BLOCK)
        .map(|c| zlib(&mut z, c))
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| Error::output(path, format!("cannot compress the values: {e}")))?;
    let last = if raw.is_empty() {
        0
    } else {
        raw.len() - (blocks.len() - 1) * BLOCK
    };
    let mut header: Vec<u8> = Vec::new();
    for v in [blocks.len() as u64, BLOCK as u64, last as u64] {
        header.extend_from_slice(&v.to_le_bytes());
    }
    for b in &blocks {
        header.extend_from_slice(&(b.len() as u64).to_le_bytes());
    }
    let compressor = " compressor=\"vtkZLibDataCompressor\"";
    write_file(
        path,
        &vti_head(volume, array_name, compressor),
        &header,
        &blocks,
    )
}

/// The XML before the appended data's first byte (`compressor`: the attribute, or "").
fn vti_head(volume: &Volume, array_name: &str, compressor: &str) -> String {
    let g = &volume.geometry;
    let [nx, ny, nz] = g.dims;
    let d = g.direction;
    // Row-major: rows are world axes, columns the i, j, k directions.
    let dir = [
        d.x_axis.x, d.y_axis.x, d.z_axis.x, d.x_axis.y, d.y_axis.y, d.z_axis.y, d.x_axis.z,
        d.y_axis.z, d.z_axis.z,
    ];
    let dir: Vec<String> = dir.iter().map(|v| format!("{v:?}")).collect();
    let range = match volume.stats.range {
        Some((lo, hi)) => format!(" RangeMin=\"{lo:?}\" RangeMax=\"{hi:?}\""),
        None => String::new(),
    };
    let name = escape(array_name);
    format!(
        "<?xml version=\"1.0\"?>\n\
         <VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\"{compressor}>\n\
         \x20 <ImageData WholeExtent=\"0 {} 0 {} 0 {}\" Origin=\"{:?} {:?} {:?}\" Spacing=\"{:?} {:?} {:?}\" Direction=\"{}\">\n\
         \x20   <Piece Extent=\"0 {} 0 {} 0 {}\">\n\
         \x20     <PointData Scalars=\"{name}\">\n\
         \x20       <DataArray type=\"{}\" Name=\"{name}\" format=\"appended\"{range} offset=\"0\"/>\n\
         \x20     </PointData>\n\
         \x20     <CellData>\n\
         \x20     </CellData>\n\
         \x20   </Piece>\n\
         \x20 </ImageData>\n\
         \x20 <AppendedData encoding=\"raw\">\n   _",
        nx - 1,
        ny - 1,
        nz - 1,
        g.origin.x,
        g.origin.y,
        g.origin.z,
        g.spacing.x,
        g.spacing.y,
        g.spacing.z,
        dir.join(" "),
        nx - 1,
        ny - 1,
        nz - 1,
        volume.data.scalar_type().vtk_name(),
    )
}

/// Writes the head, the data header and the data blocks to `path` (through a temporary
/// name) and syncs it.
fn write_file(path: &Path, xml: &str, header: &[u8], blocks: &[Vec<u8>]) -> Result<()> {
    crate::atomic::write_file(path, |tmp| {
        let write = || -> std::io::Result<()> {
            let f = std::fs::File::create(tmp)?;
            let mut w = std::io::BufWriter::new(f);
            w.write_all(xml.as_bytes())?;
            w.write_all(header)?;
            for b in blocks {
                w.write_all(b)?;
            }
            w.write_all(b"\n  </AppendedData>\n</VTKFile>\n")?;
            let f = w.into_inner().map_err(|e| e.into_error())?;
            // A device or a FIFO (written in place) has nothing to sync.
            if f.metadata()?.is_file() {
                f.sync_all()?;
            }
            Ok(())
        };
        write().map_err(|e| e.to_string())
    })
    .map_err(|m| Error::output(path, format!("cannot write the file: {m}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::vtk::{load, ArraySelect};
    use crate::volume::Geometry;
    use glam::{DMat3, DVec3};

    #[test]
    fn round_trip_keeps_type_geometry_and_bits() {
        let mut g = Geometry::new(
            [3, 2, 2],
            DVec3::new(0.1, -2.5, 1e-7),
            DVec3::new(0.3, 1.0 / 3.0, 2.0),
        );
        g.direction = DMat3::from_cols(DVec3::Y, -DVec3::X, DVec3::Z);
        let vals: Vec<f64> = (0..12).map(|i| (i as f64).sqrt() / 7.0).collect();
        let mut vals2 = vals.clone();
        vals2[3] = f64::NAN;
        let v = Volume::new(g, VoxelData::F64(vals2)).unwrap();
        let dir = std::env::temp_dir().join(format!("volbatch-vti-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a \"b\".vti");
        write_vti(&p, &v, "x<y").unwrap();
        let back = load(&p, &ArraySelect::default()).unwrap();
        assert_eq!(back.geometry, v.geometry);
        let (VoxelData::F64(a), VoxelData::F64(b)) = (&back.data, &v.data) else {
            panic!()
        };
        assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
