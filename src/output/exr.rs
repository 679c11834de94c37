//! EXR files: frames written with float R, G, B, A and Z channels plus volbatch's header
//! attributes, always to a temporary name in the target directory and then renamed, so a
//! reader never sees a half-written frame. Also the reader used by `diff`, `--resume`
//! and the tests.

use crate::error::{Error, Result};
use crate::render::brick::{Brick, PartMode};
use crate::render::film::Film;
use exr::prelude::Compression as ExrCompression;
use exr::prelude::*;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// What a frame's header records about how it was made.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameMeta {
    pub frame: i64,
    pub scene_hash: String,
    pub render_seconds: f64,
    /// Segment length in world units.
    pub step: f64,
    pub integrator: String,
    /// How the file is compressed (not a header attribute of its own: EXR records it).
    pub compression: Compression,
    /// `[render] transparent`: a PNG frame gets an alpha channel (EXR always has one).
    pub transparent: bool,
    /// A preview's pass before the last: the header says so ([`ATTR_PARTIAL`]), and
    /// `--resume` renders the frame again.
    pub partial: bool,
    /// A split frame's part (`render --bricks`): written with its brick's channels and
    /// attributes for `volbatch composite`.
    pub part: Option<PartMeta>,
}

/// What a split frame's part records beside its pixels ([`crate::render::brick`]).
#[derive(Clone, Debug, PartialEq)]
pub struct PartMeta {
    pub brick: Brick,
    pub mode: PartMode,
    /// The scene's background, which the composite puts behind the parts.
    pub background: [f32; 3],
    /// Where each pixel's ray enters the brick ([`PART_ENTRY_CHANNEL`]).
    pub entry: Vec<f32>,
}

/// Header attribute names (prefixed so they do not collide with other tools').
pub const ATTR_SOFTWARE: &str = "software";
pub const ATTR_SCENE_HASH: &str = "volbatch/sceneHash";
pub const ATTR_FRAME: &str = "volbatch/frame";
pub const ATTR_SECONDS: &str = "volbatch/renderSeconds";
pub const ATTR_STEP: &str = "volbatch/step";
pub const ATTR_INTEGRATOR: &str = "volbatch/integrator";
/// Present (as [`PARTIAL`]) only in a preview's image before its last pass.
pub const ATTR_PARTIAL: &str = "volbatch/partial";
pub const PARTIAL: &str = "preview pass";
/// The channel of the per-pixel error estimate (`integrator = "adaptive"`; the standard
/// error of multiple scattering's Monte Carlo mean).
pub const ERROR_CHANNEL: &str = "E";
/// A split frame's part: `I/N`, the brick and the count.
pub const ATTR_BRICK: &str = "volbatch/brick";
/// A split frame's part: how the parts combine ([`PartMode::name`]).
pub const ATTR_PART_MODE: &str = "volbatch/partMode";
/// A split frame's part: the background behind the parts, `r g b`.
pub const ATTR_BACKGROUND: &str = "volbatch/background";
/// A split frame's part: the ray distance at which each pixel's ray enters the brick.
pub const PART_ENTRY_CHANNEL: &str = "brick.Z";
/// A split frame's part of a maximum or minimum projection: the brick's extreme value
/// (NaN where its rays saw none).
pub const PART_VALUE_CHANNEL: &str = "brick.V";

/// Writes `film` as EXR to `path` (creating its directory) via a temporary file and a
/// rename.
pub fn write_exr(path: &Path, film: &Film, meta: &FrameMeta) -> Result<()> {
    encode_frame(film, meta)
        .map_err(|m| Error::output(path, format!("cannot encode: {m}")))?
        .write(path)
}

/// A frame's EXR header and compressed blocks, ready to be written.
pub struct EncodedFrame {
    headers: exr::meta::Headers,
    chunks: Vec<(usize, exr::block::chunk::Chunk)>,
}

impl EncodedFrame {
    /// Writes the file to `path` (creating its directory) via a temporary file and a
    /// rename.
    pub fn write(self, path: &Path) -> Result<()> {
        // The writer reads its header back to sort it: it needs a regular file.
        write_seekable(path, |tmp| {
            let mut file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(true)
                .open(tmp)
                .map_err(|e| e.to_string())?;
            self.write_to(&mut file)
        })
    }

    /// The file's bytes.
    pub fn to_bytes(self) -> std::result::Result<Vec<u8>, String> {
        let mut out = std::io::Cursor::new(Vec::new());
        self.write_to(&mut out)?;
        Ok(out.into_inner())
    }

    /// Writes the file to `out` (at its start), then sorts the header's attributes there.
    fn write_to(
        self,
        out: &mut (impl std::io::Read + std::io::Write + std::io::Seek),
    ) -> std::result::Result<(), String> {
        use exr::block::writer::ChunksWriter;
        use std::io::{SeekFrom, Write};
        let io = |e: std::io::Error| e.to_string();
        let mut buffered = std::io::BufWriter::new(&mut *out);
        exr::block::write(&mut buffered, self.headers, true, |_, writer| {
            for (index, chunk) in self.chunks {
                writer.write_chunk(index, chunk)?;
            }
            Ok(())
        })
        .map_err(|e| e.to_string())?;
        buffered.flush().map_err(io)?;
        drop(buffered);
        // The header is far shorter than this (its attributes are volbatch's own).
        let len = out.seek(SeekFrom::End(0)).map_err(io)?;
        let mut head = vec![0u8; len.min(1 << 16) as usize];
        out.seek(SeekFrom::Start(0)).map_err(io)?;
        out.read_exact(&mut head).map_err(io)?;
        let end = sort_attributes(&mut head)?;
        out.seek(SeekFrom::Start(HEADER_START as u64)).map_err(io)?;
        out.write_all(&head[HEADER_START..end]).map_err(io)
    }
}

/// `film` as an EXR image: float R, G, B, A, Z (and E) channels and `meta`'s header
/// attributes. The blocks are compressed in parallel on the current rayon pool (a job's
/// `--threads`); for the same film and `meta` the file's bytes depend neither on the thread
/// count nor on the run (the header's attributes are sorted by name when written, as
/// OpenEXR writes them).
pub fn encode_frame(film: &Film, meta: &FrameMeta) -> std::result::Result<EncodedFrame, String> {
    use exr::image::write::channels::{ChannelsWriter, WritableChannels};
    use exr::image::write::layers::WritableLayers;
    use rayon::prelude::*;
    let image = Image::from_layer(frame_layer(film, meta));
    let headers = image.layer_data.infer_headers(&image.attributes);
    let header = &headers[0];
    let channels = image.layer_data.channel_data.create_writer(header);
    let blocks: Vec<(usize, exr::block::BlockIndex)> =
        exr::block::enumerate_ordered_header_block_indices(&headers).collect();
    let chunks = blocks
        .into_par_iter()
        .map(|(index, block)| {
            let data = channels.extract_uncompressed_block(header, block);
            let chunk = match header.compression {
                ExrCompression::ZIP1 | ExrCompression::ZIP16 => exr::block::chunk::Chunk {
                    layer_index: 0,
                    compressed_block: exr::block::chunk::CompressedBlock::ScanLine(
                        exr::block::chunk::CompressedScanLineBlock {
                            y_coordinate: header.own_attributes.layer_position.y()
                                + block.pixel_position.y() as i32,
                            compressed_pixels_le: ZIP_SCRATCH
                                .with_borrow_mut(|scratch| zip_block(scratch, data)),
                        },
                    ),
                },
                _ => exr::block::UncompressedBlock { index: block, data }
                    .compress_to_chunk(&headers)
                    .map_err(|e| e.to_string())?,
            };
            Ok((index, chunk))
        })
        .collect::<std::result::Result<Vec<_>, String>>()?;
    Ok(EncodedFrame { headers, chunks })
}

/// Sorts the attributes of a single-part EXR file's header by name, in place. The exr crate
/// writes a layer's own attributes in the order of a `HashMap`, which differs from run to
/// run, so the same film and header values would make files with different bytes. The
/// header keeps its length, so the offsets after it stay valid.
/// Returns where the attributes end.
fn sort_attributes(bytes: &mut [u8]) -> std::result::Result<usize, String> {
    let mut records = attribute_records(bytes)?;
    let (start, end) = (HEADER_START, records.last().map_or(HEADER_START, |r| r.end));
    let name = |r: &std::ops::Range<usize>| {
        let n = &bytes[r.clone()];
        &n[..n.iter().position(|&b| b == 0).unwrap_or(n.len())]
    };
    records.sort_by(|a, b| name(a).cmp(name(b)));
    let sorted: Vec<u8> = records
        .iter()
        .flat_map(|r| bytes[r.clone()].iter().copied())
        .collect();
    bytes[start..end].copy_from_slice(&sorted);
    Ok(end)
}

/// Where a single-part EXR file's header attributes start: after the magic number and the
/// version field.
const HEADER_START: usize = 8;

/// The byte ranges of a single-part EXR file's header attributes (each a name, a type name,
/// a size and a value), in file order.
fn attribute_records(bytes: &[u8]) -> std::result::Result<Vec<std::ops::Range<usize>>, String> {
    let bad = || "malformed EXR header".to_string();
    let nul_after = |at: usize| {
        let rest = bytes.get(at..).ok_or_else(bad)?;
        rest.iter()
            .position(|&b| b == 0)
            .map(|i| at + i)
            .ok_or_else(bad)
    };
    let mut records = Vec::new();
    let mut at = HEADER_START;
    loop {
        let name_end = nul_after(at)?;
        if name_end == at {
            return Ok(records);
        }
        let type_end = nul_after(name_end + 1)?;
        let size = bytes
            .get(type_end + 1..type_end + 5)
            .and_then(|b| <[u8; 4]>::try_from(b).ok())
            .and_then(|b| usize::try_from(i32::from_le_bytes(b)).ok())
            .ok_or_else(bad)?;
        let end = type_end + 5 + size;
        if end > bytes.len() {
            return Err(bad());
        }
        records.push(at..end);
        at = end;
    }
}

/// `film` encoded by the exr crate's own writer (deflate level 4 on a thread pool of its
/// own, whatever `--threads` says; attributes sorted as [`encode_frame`] sorts them): the
/// baseline of `volbatch bench`'s frame-writing table
/// and the tests' reference for [`encode_frame`].
pub fn encode_with_exr_crate(
    film: &Film,
    meta: &FrameMeta,
) -> std::result::Result<Vec<u8>, String> {
    let mut out = std::io::Cursor::new(Vec::new());
    Image::from_layer(frame_layer(film, meta))
        .write()
        .to_buffered(&mut out)
        .map_err(|e| e.to_string())?;
    let mut bytes = out.into_inner();
    sort_attributes(&mut bytes)?;
    Ok(bytes)
}

/// The deflate level of `zip` and `zips` blocks: libdeflate's fastest that compresses (0
/// stores), a third of the exr crate's time for files under 1% larger
/// (docs/performance.md).
fn zip_level() -> libdeflater::CompressionLvl {
    libdeflater::CompressionLvl::new(1).unwrap_or_default()
}

// EXR stores samples little-endian; the ZIP predictor below works on the bytes as they are
// in memory.
const _: () = assert!(
    cfg!(target_endian = "little"),
    "volbatch's EXR writer assumes a little-endian target"
);

/// One block of `zip`/`zips` data as OpenEXR defines it: the block's bytes split into the
/// even- and odd-indexed halves, each byte replaced by its difference from the one before
/// (plus 128), then zlib. Where that is not smaller the block is stored as it is, which
/// readers recognise by its length.
/// `scratch` is the thread's reusable memory (blocks are too large for the allocator to keep:
/// fresh ones cost page faults).
fn zip_block(scratch: &mut ZipScratch, raw: Vec<u8>) -> Vec<u8> {
    let ZipScratch {
        deflate,
        split,
        out,
    } = scratch;
    let half = raw.len().div_ceil(2);
    split.resize(raw.len(), 0);
    for (i, &b) in raw.iter().enumerate() {
        split[if i % 2 == 0 { i / 2 } else { half + i / 2 }] = b;
    }
    let mut previous = split.first().copied().unwrap_or(0);
    for b in split.iter_mut().skip(1) {
        let here = *b;
        *b = here.wrapping_sub(previous).wrapping_add(128);
        previous = here;
    }
    out.resize(deflate.zlib_compress_bound(split.len()), 0);
    match deflate.zlib_compress(split, out) {
        Ok(n) if n < raw.len() => out[..n].to_vec(),
        _ => raw,
    }
}

/// A compressing thread's deflate state and buffers.
struct ZipScratch {
    deflate: libdeflater::Compressor,
    split: Vec<u8>,
    out: Vec<u8>,
}

thread_local! {
    /// Each thread's, kept from frame to frame: a compressor is a large allocation, whose
    /// fresh pages cost faults.
    static ZIP_SCRATCH: std::cell::RefCell<ZipScratch> = std::cell::RefCell::new(ZipScratch {
        deflate: libdeflater::Compressor::new(zip_level()),
        split: Vec::new(),
        out: Vec::new(),
    });
}

/// The frame as an exrs layer: its channels (sorted by name, as EXR requires) and header
/// attributes.
fn frame_layer(film: &Film, meta: &FrameMeta) -> Layer<AnyChannels<FlatSamples>> {
    let (w, h) = (film.width as usize, film.height as usize);
    let plane =
        |c: usize| AnyChannel::new(["R", "G", "B", "A"][c], FlatSamples::F32(film.channel(c)));
    let mut list: smallvec::SmallVec<[AnyChannel<FlatSamples>; 4]> = smallvec::smallvec![
        plane(0),
        plane(1),
        plane(2),
        plane(3),
        AnyChannel::new("Z", FlatSamples::F32(film.depth())),
    ];
    if let Some(error) = film.error() {
        // The integrator's per-pixel error estimate, or multiple scattering's standard
        // error (docs/accuracy.md).
        list.push(AnyChannel::new(ERROR_CHANNEL, FlatSamples::F32(error)));
    }
    if let Some(part) = &meta.part {
        list.push(AnyChannel::new(
            PART_ENTRY_CHANNEL,
            FlatSamples::F32(part.entry.clone()),
        ));
        if part.mode != PartMode::Over {
            let values = film.pixels.iter().map(|p| p.error).collect();
            list.push(AnyChannel::new(
                PART_VALUE_CHANNEL,
                FlatSamples::F32(values),
            ));
        }
    }
    let channels = AnyChannels::sort(list);
    let mut attributes = LayerAttributes::default();
    let text = |s: &str| AttributeValue::Text(Text::from(s));
    attributes.software_name = Some(Text::from(concat!("volbatch ", env!("CARGO_PKG_VERSION"))));
    let other = &mut attributes.other;
    other.insert(Text::from(ATTR_SCENE_HASH), text(&meta.scene_hash));
    other.insert(
        Text::from(ATTR_FRAME),
        AttributeValue::F64(meta.frame as f64),
    );
    other.insert(
        Text::from(ATTR_SECONDS),
        AttributeValue::F64(meta.render_seconds),
    );
    other.insert(Text::from(ATTR_STEP), AttributeValue::F64(meta.step));
    other.insert(Text::from(ATTR_INTEGRATOR), text(&meta.integrator));
    if meta.partial {
        other.insert(Text::from(ATTR_PARTIAL), text(PARTIAL));
    }
    if let Some(part) = &meta.part {
        let b = part.brick;
        other.insert(
            Text::from(ATTR_BRICK),
            text(&format!("{}/{}", b.index, b.count)),
        );
        other.insert(Text::from(ATTR_PART_MODE), text(part.mode.name()));
        let [r, g, bl] = part.background;
        // Shortest round-trip decimals: the composite reads the same f32 values back.
        other.insert(
            Text::from(ATTR_BACKGROUND),
            text(&format!("{r:?} {g:?} {bl:?}")),
        );
    }
    use crate::output::Compression as C;
    let encoding = Encoding {
        compression: match meta.compression {
            C::None => ExrCompression::Uncompressed,
            C::Rle => ExrCompression::RLE,
            C::Zips => ExrCompression::ZIP1,
            C::Zip => ExrCompression::ZIP16,
            C::Piz => ExrCompression::PIZ,
        },
        ..Encoding::SMALL_LOSSLESS
    };
    Layer::new((w, h), attributes, encoding, channels)
}

/// Writes `path` whole or not at all ([`crate::atomic::write_file`]): `write` fills the file
/// at the path it is given.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<()> {
    crate::atomic::write_file(path, write)
        .map_err(|m| Error::output(path, format!("cannot write: {m}")))
}

/// As [`write_atomically`], for writers that seek ([`crate::atomic::write_file_seekable`]).
pub fn write_seekable(path: &Path, write: impl FnOnce(&Path) -> Result<(), String>) -> Result<()> {
    crate::atomic::write_file_seekable(path, write)
        .map_err(|m| Error::output(path, format!("cannot write: {m}")))
}

/// A flat EXR image read back: channels by name and header attributes as text.
#[derive(Clone, Debug, PartialEq)]
pub struct ExrImage {
    pub width: usize,
    pub height: usize,
    pub channels: BTreeMap<String, Vec<f32>>,
    pub attributes: BTreeMap<String, String>,
}

impl ExrImage {
    pub fn channel(&self, name: &str) -> Option<&[f32]> {
        self.channels.get(name).map(Vec::as_slice)
    }
}

/// Reads the first layer of an EXR file, all channels as f32.
pub fn read_exr(path: &Path) -> Result<ExrImage> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| Error::input(path, format!("not a readable EXR image: {e}")))?;
    let layer = &image.layer_data;
    let size = layer.size;
    let channels = layer
        .channel_data
        .list
        .iter()
        .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
        .collect();
    let mut attributes = BTreeMap::new();
    if let Some(s) = &layer.attributes.software_name {
        attributes.insert(ATTR_SOFTWARE.to_string(), s.to_string());
    }
    for (name, value) in &layer.attributes.other {
        let v = match value {
            AttributeValue::Text(t) => t.to_string(),
            AttributeValue::F64(x) => x.to_string(),
            AttributeValue::F32(x) => x.to_string(),
            AttributeValue::I32(x) => x.to_string(),
            _ => continue,
        };
        attributes.insert(name.to_string(), v);
    }
    Ok(ExrImage {
        width: size.0,
        height: size.1,
        channels,
        attributes,
    })
}

/// `[output] compression`: lossless OpenEXR compressions (every one gives the same pixels).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Compression {
    /// No compression.
    None,
    /// Run-length encoding.
    Rle,
    /// Deflate, one scan line per block.
    Zips,
    /// Deflate, 16 scan lines per block.
    #[default]
    Zip,
    /// Wavelet and Huffman coding, 32 scan lines per block.
    Piz,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::film::Pixel;

    #[test]
    fn frames_round_trip_with_attributes_and_no_temp_left() {
        let dir = std::env::temp_dir().join(format!("volbatch-output-{}", std::process::id()));
        let path = dir.join("sub/f.0003.exr");
        let film = Film {
            width: 3,
            height: 2,
            pixels: (0..6)
                .map(|i| Pixel {
                    rgba: [i as f32, 0.5, 0.25, 1.0],
                    depth: if i == 2 { f32::INFINITY } else { i as f32 },
                    error: 0.25 * i as f32,
                })
                .collect(),
            error_aov: true,
        };
        let meta = FrameMeta {
            frame: 3,
            scene_hash: "abc".into(),
            render_seconds: 0.5,
            step: 0.125,
            integrator: "exact".into(),
            compression: Default::default(),
            transparent: false,
            partial: false,
            part: None,
        };
        write_exr(&path, &film, &meta).unwrap();
        let img = read_exr(&path).unwrap();
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(img.channel("R").unwrap(), &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(img.channel("Z").unwrap()[2], f32::INFINITY);
        assert_eq!(img.channel(ERROR_CHANNEL).unwrap()[4], 1.0);
        assert_eq!(img.attributes[ATTR_SCENE_HASH], "abc");
        assert_eq!(img.attributes[ATTR_FRAME], "3");
        assert_eq!(img.attributes[ATTR_STEP], "0.125");
        assert!(img.attributes[ATTR_SOFTWARE].starts_with("volbatch "));
        let names: Vec<_> = std::fs::read_dir(dir.join("sub"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("f.0003.exr")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A `w` x `h` film: smooth colour ramps, background (infinite depth) on the left, and
    /// incompressible noise (random finite floats) in the rows from `noise_from` on.
    fn test_film(w: u32, h: u32, noise_from: u32) -> Film {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut noise = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            // Exponent below 0xff: finite.
            f32::from_bits((state as u32) & 0xbf7f_ffff)
        };
        let pixels = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                if i / w >= noise_from {
                    return Pixel {
                        rgba: [noise(), noise(), noise(), noise()],
                        depth: noise(),
                        error: noise(),
                    };
                }
                Pixel {
                    rgba: [x / w as f32, y / h as f32, (x * y).sin(), 0.5],
                    depth: if x < 5.0 {
                        f32::INFINITY
                    } else {
                        2.0 + y / 7.0
                    },
                    error: 1e-3 * x,
                }
            })
            .collect();
        Film {
            width: w,
            height: h,
            pixels,
            error_aov: true,
        }
    }

    fn test_meta(compression: Compression) -> FrameMeta {
        FrameMeta {
            frame: 7,
            scene_hash: "0123abcd".into(),
            render_seconds: 0.25,
            step: 0.01,
            integrator: "exact".into(),
            compression,
            transparent: false,
            partial: false,
            part: None,
        }
    }

    fn encoded_bytes(film: &Film, meta: &FrameMeta) -> Vec<u8> {
        encode_frame(film, meta).unwrap().to_bytes().unwrap()
    }

    /// Channels by name, as bits (so that equality is exact), and the header's bytes, of
    /// a file (read back by [`read_exr`]).
    fn decoded(bytes: &[u8]) -> (Vec<(String, Vec<u32>)>, Vec<u8>) {
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("volbatch-decoded-{}-{n}.exr", std::process::id()));
        std::fs::write(&path, bytes).unwrap();
        let image = read_exr(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let channels = image
            .channels
            .into_iter()
            .map(|(name, v)| (name, v.into_iter().map(f32::to_bits).collect()))
            .collect();
        let end = attribute_records(bytes).unwrap().last().unwrap().end;
        (channels, bytes[..end].to_vec())
    }

    /// The writer against the exr crate's own: the same bytes where volbatch uses the
    /// crate's compressor (none, rle, piz); for zip and zips the same header and pixels, in
    /// files within 2% of the crate's size (level 0 would store them: 2.3x larger here).
    /// The film has a partial last block for every block height (1, 16, 32 lines).
    #[test]
    fn frames_encode_as_the_exr_crate_writes_them() {
        use Compression as C;
        let film = test_film(300, 81, 81);
        for c in [C::None, C::Rle, C::Piz, C::Zips, C::Zip] {
            let meta = test_meta(c);
            let ours = encoded_bytes(&film, &meta);
            let theirs = encode_with_exr_crate(&film, &meta).unwrap();
            if matches!(c, C::Zip | C::Zips) {
                assert!(
                    decoded(&ours) == decoded(&theirs),
                    "{c:?}: header or pixels differ"
                );
                let ratio = ours.len() as f64 / theirs.len() as f64;
                assert!((0.98..1.02).contains(&ratio), "{c:?}: {ratio}");
            } else {
                let first = ours.iter().zip(&theirs).position(|(a, b)| a != b);
                assert!(
                    ours == theirs,
                    "{c:?}: the bytes differ from byte {first:?} ({} vs {})",
                    ours.len(),
                    theirs.len()
                );
            }
        }
    }

    /// Blocks that deflate cannot shrink are stored as they are (OpenEXR's rule), and read
    /// back bit for bit.
    #[test]
    fn incompressible_blocks_are_stored_raw() {
        use Compression as C;
        // `zips` has one line per block, as `none` has: the same offset table.
        let sizes = |film: &Film| {
            let zip = encoded_bytes(film, &test_meta(C::Zips));
            let none = encoded_bytes(film, &test_meta(C::None));
            assert!(decoded(&zip).0 == decoded(&none).0, "pixels differ");
            (zip.len(), none.len())
        };
        // All noise: every block stored, so the file is the uncompressed one's size.
        let (zip, none) = sizes(&test_film(64, 48, 0));
        assert_eq!(zip, none);
        // Rows 0-15 compress, rows 16-47 are noise: only the first block shrinks.
        let (zip, none) = sizes(&test_film(64, 48, 16));
        let first = 6 * 4 * 64 * 16;
        assert!(
            zip < none - first / 2 && zip > none - first,
            "{zip} vs {none}"
        );
    }

    /// The same bytes for any number of threads.
    #[test]
    fn encoding_does_not_depend_on_the_thread_count() {
        let film = test_film(256, 100, 60);
        let meta = test_meta(Compression::Zips);
        let on = |n: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
                .install(|| encoded_bytes(&film, &meta))
        };
        let one = on(1);
        for n in [2, 5] {
            let other = on(n);
            let first = one.iter().zip(&other).position(|(a, b)| a != b);
            assert!(one == other, "{n} threads: from byte {first:?}");
        }
    }

    #[test]
    fn a_failed_write_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("volbatch-fail-{}", std::process::id()));
        let path = dir.join("x.exr");
        let err = write_atomically(&path, |tmp| {
            std::fs::write(tmp, b"partial").unwrap();
            Err("disk full".into())
        })
        .unwrap_err();
        assert!(err.message.contains("disk full"));
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
