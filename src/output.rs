//! EXR files: frames written with float R, G, B, A and Z channels plus volbatch's header
//! attributes, always to a temporary name in the target directory and then renamed, so a
//! reader never sees a half-written frame. Also the reader used by `diff`, `--resume`
//! and the tests.

use crate::error::{Error, Result};
use crate::film::Film;
use exr::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
    pub compression: crate::scene::Compression,
}

impl FrameMeta {
    /// The header of `plan`'s frame `frame`, rendered at segment length `step` in
    /// `render_seconds`.
    pub fn of(plan: &crate::plan::Plan, frame: i64, step: f64, render_seconds: f64) -> FrameMeta {
        FrameMeta {
            frame,
            scene_hash: plan.scene_hash.clone(),
            render_seconds,
            step,
            integrator: plan.settings.integrator.name().to_string(),
            compression: plan.compression,
        }
    }
}

/// Header attribute names (prefixed so they do not collide with other tools').
pub const ATTR_SOFTWARE: &str = "software";
pub const ATTR_SCENE_HASH: &str = "volbatch/sceneHash";
pub const ATTR_FRAME: &str = "volbatch/frame";
pub const ATTR_SECONDS: &str = "volbatch/renderSeconds";
pub const ATTR_STEP: &str = "volbatch/step";
pub const ATTR_INTEGRATOR: &str = "volbatch/integrator";
/// The channel of the per-pixel error estimate (`integrator = "adaptive"`).
pub const ERROR_CHANNEL: &str = "E";

/// Writes `film` to `path` (creating its directory) via a temporary file and a rename.
pub fn write_frame(path: &Path, film: &Film, meta: &FrameMeta) -> Result<()> {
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
        // The integrator's per-pixel error estimate (docs/accuracy.md).
        list.push(AnyChannel::new(ERROR_CHANNEL, FlatSamples::F32(error)));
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
    use crate::scene::Compression as C;
    let encoding = Encoding {
        compression: match meta.compression {
            C::None => Compression::Uncompressed,
            C::Rle => Compression::RLE,
            C::Zips => Compression::ZIP1,
            C::Zip => Compression::ZIP16,
            C::Piz => Compression::PIZ,
        },
        ..Encoding::SMALL_LOSSLESS
    };
    let layer = Layer::new((w, h), attributes, encoding, channels);
    write_atomically(path, |tmp| {
        Image::from_layer(layer)
            .write()
            .to_file(tmp)
            .map_err(|e| e.to_string())
    })
}

/// Runs `write` on a temporary sibling of `path`, then renames it into place; on failure
/// the temporary file is removed and `path` is untouched.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| Error::output(dir, format!("cannot create the output directory: {e}")))?;
    }
    let tmp = temp_sibling(path);
    let result = write(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string()));
    result.map_err(|m| {
        let _ = std::fs::remove_file(&tmp);
        Error::output(path, format!("cannot write: {m}"))
    })
}

fn temp_sibling(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp-{}", std::process::id()));
    path.with_file_name(name)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::Pixel;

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
        };
        write_frame(&path, &film, &meta).unwrap();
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
