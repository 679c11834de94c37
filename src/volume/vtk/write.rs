//! Writer for `.vti`: one point-data array in the volume's own type, appended raw binary,
//! zlib-compressed in 32 KiB blocks (or not compressed: values a renderer can read in place
//! by bricks, `volume::paged`), UInt64 headers, little-endian, with the `Direction` matrix. Written to a temporary name beside the target and renamed, so a crash never
//! leaves a half-written file under the real name.

use crate::volume::{Geometry, ScalarType, Volume, VoxelData};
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
        return write_file(path, &head(volume, array_name, ""), |w| {
            w.write_all(&(raw.len() as u64).to_le_bytes())?;
            w.write_all(&raw)
        });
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
    write_file(path, &head(volume, array_name, compressor), |w| {
        w.write_all(&header)?;
        blocks.iter().try_for_each(|b| w.write_all(b))
    })
}

/// Writes a raw (uncompressed) `.vti` of `geometry` with one point array of `ty` named
/// `array_name`, whose little-endian values `values` writes in order (x fastest): a volume
/// too large to hold in memory, streamed. It fails, writing nothing under `path`, unless
/// `values` writes exactly the grid's bytes.
pub fn write_raw_vti_streamed(
    path: &Path,
    geometry: &Geometry,
    ty: ScalarType,
    array_name: &str,
    values: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let bytes = geometry.voxel_count() as u64 * ty.size_bytes() as u64;
    let xml = vti_head(geometry, ty, None, array_name, "");
    write_file(path, &xml, |w| {
        w.write_all(&bytes.to_le_bytes())?;
        let mut counted = Counted { inner: w, bytes: 0 };
        values(&mut counted)?;
        if counted.bytes != bytes {
            return Err(std::io::Error::other(format!(
                "{} bytes of values written for a grid of {bytes}",
                counted.bytes
            )));
        }
        Ok(())
    })
}

/// A writer that counts the bytes written through it.
struct Counted<'a> {
    inner: &'a mut dyn Write,
    bytes: u64,
}

impl Write for Counted<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// [`vti_head`] for `volume`.
fn head(volume: &Volume, array_name: &str, compressor: &str) -> String {
    let ty = volume.data.scalar_type();
    vti_head(
        &volume.geometry,
        ty,
        volume.stats.range,
        array_name,
        compressor,
    )
}

/// The XML before the appended data's first byte (`range`: the values' range when known;
/// `compressor`: the attribute, or "").
fn vti_head(
    g: &Geometry,
    ty: ScalarType,
    range: Option<(f64, f64)>,
    array_name: &str,
    compressor: &str,
) -> String {
    let [nx, ny, nz] = g.dims;
    let d = g.direction;
    // Row-major: rows are world axes, columns the i, j, k directions.
    let dir = [
        d.x_axis.x, d.y_axis.x, d.z_axis.x, d.x_axis.y, d.y_axis.y, d.z_axis.y, d.x_axis.z,
        d.y_axis.z, d.z_axis.z,
    ];
    let dir: Vec<String> = dir.iter().map(|v| format!("{v:?}")).collect();
    let range = match range {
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
        ty.vtk_name(),
    )
}

/// Writes the head, the appended data (`data` writes its header and blocks) and the tail to
/// `path` (through a temporary name) and syncs it.
fn write_file(
    path: &Path,
    xml: &str,
    data: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    crate::atomic::write_file(path, |tmp| {
        let write = || -> std::io::Result<()> {
            let f = std::fs::File::create(tmp)?;
            let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
            w.write_all(xml.as_bytes())?;
            data(&mut w)?;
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

    #[test]
    fn a_streamed_grid_reads_back_as_the_one_in_memory_and_a_short_one_is_not_written() {
        use crate::volume::procedural::Procedural;
        let dir = tempfile::tempdir().unwrap();
        let g = Geometry::new([5, 4, 3], DVec3::splat(-1.0), DVec3::new(0.5, 0.6, 1.0));
        let field = Procedural::MarschnerLobb {
            fm: 6.0,
            alpha: 0.25,
        };
        let p = dir.path().join("s.vti");
        write_raw_vti_streamed(&p, &g, ScalarType::F32, "ml", |w| {
            for k in 0..3 {
                let mut plane = Vec::new();
                field.plane(&g, k, &mut plane);
                w.write_all(
                    &plane
                        .iter()
                        .flat_map(|x| x.to_le_bytes())
                        .collect::<Vec<_>>(),
                )?;
            }
            Ok(())
        })
        .unwrap();
        let back = load(&p, &ArraySelect::default()).unwrap();
        let whole = field.to_volume(g.clone()).unwrap();
        assert_eq!(back.geometry, g);
        let (VoxelData::F32(a), VoxelData::F32(b)) = (&back.data, &whole.data) else {
            panic!("not float32")
        };
        assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert_eq!(back.stats, whole.stats);
        // One value short: an error saying so, and nothing under the name.
        let short = dir.path().join("short.vti");
        let e = write_raw_vti_streamed(&short, &g, ScalarType::F32, "ml", |w| {
            w.write_all(&[0; 59 * 4])
        })
        .unwrap_err();
        assert!(
            e.message
                .contains("236 bytes of values written for a grid of 240"),
            "{}",
            e.message
        );
        assert!(!short.exists());
    }
}
