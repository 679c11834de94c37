//! The .vdb stream validator: walks a file exactly as OpenVDB 10 (`io::File` with grid
//! offsets, format versions 222-224) will read it, and checks every length, count and offset
//! that OpenVDB trusts against the file's size and against what the declared structure
//! allows, before OpenVDB sees the file. Pure Rust, no allocation larger than a fixed window
//! plus a few bytes per leaf (bounded by the file's size).
//!
//! What OpenVDB reads, and therefore what is checked (docs/vdb.md lists it):
//!
//! - Header: magic, file format version (222-224), library version, the grid-offsets flag
//!   (files without offsets are refused), the 36-character UUID.
//! - File metadata and every grid's metadata: counts against the bytes left, each name and
//!   type string's length, each value's size (a fixed-size type must declare its own size:
//!   OpenVDB reads `sizeof(T)` whatever the file says; a string's length must fit; the
//!   delayed-load table's leaf count, mask and compressed-size buffers are walked as
//!   OpenVDB's `DelayedLoadMetadata::readValue` reads them).
//! - Grid descriptors: names, type (with the `_HalfFloat` suffix), instance parent, and the
//!   grid, block and end offsets, which must be ordered and inside the file; an instance's
//!   parent must exist and not itself be an instance (OpenVDB follows the chain).
//! - Per grid: the compression flags, the metadata, the transform (a known map type and its
//!   exact size) and, for float and double grids (the ones volbatch reads), the whole tree:
//!   root (background, tile and child counts against the bytes left, keys aligned, in
//!   OpenVDB's map order and distinct), internal nodes (child and value masks disjoint, the
//!   compressed value arrays), leaves (value masks), then every leaf's buffer (its mask equal
//!   to the topology's, the per-buffer compression metadata byte, inactive values, selection
//!   mask, and for zip/blosc the int64 size prefix: negative means stored uncompressed and
//!   must equal the values' size; positive must fit inside the grid, and a blosc chunk's
//!   header, block table and split sizes must lie inside the chunk and agree with it).
//!
//! Grids of other value types are listed by OpenVDB (metadata and transform) but never read
//! by volbatch, so only their metadata and transform are walked.

use crate::volume::bytes::Bytes;
use std::fmt;

/// File format versions the validator understands (OpenVDB 3.0's 222 to OpenVDB 10's 224).
pub const FILE_VERSIONS: std::ops::RangeInclusive<u32> = 222..=224;

const MAGIC: i64 = 0x5644_4220;
const COMPRESS_ZIP: u32 = 0x1;
const COMPRESS_ACTIVE_MASK: u32 = 0x2;
const COMPRESS_BLOSC: u32 = 0x4;
const HALF_SUFFIX: &str = "_HalfFloat";
/// Bytes read from the file at a time.
const WINDOW: usize = 1 << 16;
/// Leaf nodes take at least their two 64-byte value masks in the file.
const MIN_LEAF_BYTES: u64 = 128;
/// OpenVDB's stream compression pads smaller buffers to this many bytes.
const BLOSC_PAD_BYTES: u64 = 128;

/// What is wrong, and where.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Corrupt {
    /// Byte offset in the file of the field that is wrong.
    pub at: u64,
    pub what: String,
}

impl fmt::Display for Corrupt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "byte {}: {}", self.at, self.what)
    }
}

type R<T> = std::result::Result<T, Corrupt>;

/// The value type of a walked tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ValueKind {
    Float,
    Double,
}

impl ValueKind {
    fn of(grid_type: &str) -> Option<ValueKind> {
        match grid_type {
            "Tree_float_5_4_3" => Some(ValueKind::Float),
            "Tree_double_5_4_3" => Some(ValueKind::Double),
            _ => None,
        }
    }

    fn size(self) -> u64 {
        match self {
            ValueKind::Float => 4,
            ValueKind::Double => 8,
        }
    }
}

/// What the walk of one grid's tree found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TreeFacts {
    pub value: ValueKind,
    pub leaves: u64,
    /// Tile slots at every level (root tiles plus the internal nodes' non-child entries): an
    /// upper bound of the tiles OpenVDB can list for the grid.
    pub tile_slots: u64,
    /// Active voxels of the leaves (from the masks).
    pub leaf_voxels: u64,
}

/// One grid of a checked file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GridFacts {
    /// The descriptor's unique name.
    pub unique_name: String,
    /// The grid's `name` metadata (what OpenVDB reports as the grid's name), if present.
    pub meta_name: Option<String>,
    /// The tree type without the half-float suffix, e.g. `Tree_float_5_4_3`.
    pub grid_type: String,
    pub half: bool,
    /// The instance parent's unique name (empty when not an instance).
    pub instance_parent: String,
    pub grid_pos: u64,
    pub block_pos: u64,
    pub end_pos: u64,
    /// The walked tree (float and double grids that are not instances); `None` otherwise.
    pub tree: Option<TreeFacts>,
}

/// A checked file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Facts {
    pub version: u32,
    pub size: u64,
    pub grids: Vec<GridFacts>,
}

impl Facts {
    /// The walked tree OpenVDB gives the grid whose name (metadata `name`, or the descriptor's
    /// name) is `name`, when exactly one grid has it (an instance's is its parent's).
    pub fn tree_named(&self, name: &str) -> Option<&TreeFacts> {
        let mut hits = self.grids.iter().filter(|g| {
            g.meta_name.as_deref() == Some(name) || strip_suffix(&g.unique_name) == name
        });
        let g = hits.next()?;
        if hits.next().is_some() {
            return None;
        }
        if g.instance_parent.is_empty() {
            g.tree.as_ref()
        } else {
            self.parent_of(g).and_then(|p| p.tree.as_ref())
        }
    }

    fn parent_of(&self, g: &GridFacts) -> Option<&GridFacts> {
        self.grids.iter().find(|p| {
            p.instance_parent.is_empty()
                && (p.unique_name == g.instance_parent
                    || strip_suffix(&p.unique_name) == g.instance_parent)
        })
    }

    /// The most leaves of any walked tree.
    pub fn max_leaves(&self) -> u64 {
        self.trees().map(|t| t.leaves).max().unwrap_or(0)
    }

    /// The most tile slots of any walked tree.
    pub fn max_tile_slots(&self) -> u64 {
        self.trees().map(|t| t.tile_slots).max().unwrap_or(0)
    }

    fn trees(&self) -> impl Iterator<Item = &TreeFacts> {
        self.grids.iter().filter_map(|g| g.tree.as_ref())
    }
}

/// OpenVDB's grid name of a unique name (the part before the `\x1e` separator).
fn strip_suffix(unique: &str) -> &str {
    unique.split('\u{1e}').next().unwrap_or(unique)
}

/// Checks the stream `src` as OpenVDB will read it (see the module docs).
pub(crate) fn check(src: &dyn Bytes) -> R<Facts> {
    let mut r = Reader::new(src);
    r.header()?;
    r.end = r.len;
    r.region = "the file".into();
    r.metamap("the file metadata", None)?;
    let count_at = r.at;
    let count = r.i32("the grid count")?;
    // A descriptor is at least three string lengths and three offsets.
    if count < 0 || (count as u64) * 36 > r.left() {
        return Err(Corrupt {
            at: count_at,
            what: format!(
                "grid count {count} cannot fit in the {} bytes left in the file",
                r.left()
            ),
        });
    }
    let mut grids = Vec::with_capacity(count as usize);
    for g in 0..count {
        let facts = r.grid(g as u32)?;
        r.end = r.len;
        r.region = "the file".into();
        r.at = facts.end_pos;
        grids.push(facts);
    }
    let facts = Facts {
        version: r.version,
        size: r.len,
        grids,
    };
    for g in &facts.grids {
        if g.instance_parent.is_empty() {
            continue;
        }
        let parent = facts.grids.iter().find(|p| {
            p.unique_name == g.instance_parent || strip_suffix(&p.unique_name) == g.instance_parent
        });
        let bad = match parent {
            None => Some("is not in the file"),
            Some(p) if !p.instance_parent.is_empty() => Some("is itself an instance"),
            Some(p) if p.grid_type != g.grid_type => Some("has another value type"),
            Some(_) => None,
        };
        if let Some(bad) = bad {
            return Err(Corrupt {
                at: g.grid_pos,
                what: format!(
                    "grid `{}` is an instance of `{}`, which {bad}",
                    printable(&g.unique_name),
                    printable(&g.instance_parent)
                ),
            });
        }
    }
    Ok(facts)
}

/// `s` with control characters replaced, at most 80 characters (for messages).
fn printable(s: &str) -> String {
    let mut out: String = s
        .chars()
        .take(80)
        .map(|c| if c.is_control() { '?' } else { c })
        .collect();
    if s.chars().count() > 80 {
        out.push_str("...");
    }
    out
}

/// A leaf seen in the topology, checked again when its buffer is read.
struct Leaf {
    origin: [i32; 3],
    active: u16,
    mask_hash: u64,
}

fn mask_hash(words: &[u64]) -> u64 {
    words.iter().fold(0x9e37_79b9_7f4a_7c15u64, |h, &w| {
        (h ^ w).wrapping_mul(0x0100_0000_01b3).rotate_left(29)
    })
}

struct Reader<'a> {
    src: &'a dyn Bytes,
    len: u64,
    at: u64,
    /// The end of the region being read (a grid's end offset, or the file's end).
    end: u64,
    /// The region's name for messages.
    region: String,
    version: u32,
    win_start: u64,
    win: Vec<u8>,
    /// The current grid's compression flags and half-float flag.
    compression: u32,
    half: bool,
}

impl<'a> Reader<'a> {
    fn new(src: &'a dyn Bytes) -> Reader<'a> {
        let len = src.size();
        Reader {
            src,
            len,
            at: 0,
            end: len,
            region: "the file".into(),
            version: 0,
            win_start: 0,
            win: Vec::new(),
            compression: 0,
            half: false,
        }
    }

    fn left(&self) -> u64 {
        self.end.saturating_sub(self.at)
    }

    fn fail<T>(&self, at: u64, what: impl Into<String>) -> R<T> {
        Err(Corrupt {
            at,
            what: what.into(),
        })
    }

    /// `n` bytes at `pos` (inside the file), through the window.
    fn bytes_at(&mut self, pos: u64, n: usize) -> R<&[u8]> {
        let inside =
            pos >= self.win_start && pos + n as u64 <= self.win_start + self.win.len() as u64;
        if !inside {
            let want = (n.max(WINDOW) as u64).min(self.len - pos) as usize;
            self.win.resize(want, 0);
            if let Err(e) = self.src.read_at(pos, &mut self.win) {
                self.win.clear();
                return self.fail(pos, format!("cannot read the file: {e}"));
            }
            self.win_start = pos;
        }
        let o = (pos - self.win_start) as usize;
        Ok(&self.win[o..o + n])
    }

    /// Checks that `n` more bytes are in the region, for `what`.
    fn need(&self, n: u64, what: &dyn Fn() -> String) -> R<()> {
        if n > self.left() {
            let end = if self.end == self.len {
                format!("the file ends at byte {}", self.len)
            } else {
                format!("{} ends at byte {}", self.region, self.end)
            };
            return self.fail(
                self.at,
                format!(
                    "{} needs {n} bytes, but only {} are left ({end}): the file is truncated or corrupt",
                    what(),
                    self.left()
                ),
            );
        }
        Ok(())
    }

    fn take<const N: usize>(&mut self, what: &str) -> R<[u8; N]> {
        self.need(N as u64, &|| what.to_string())?;
        let mut b = [0u8; N];
        b.copy_from_slice(self.bytes_at(self.at, N)?);
        self.at += N as u64;
        Ok(b)
    }

    fn u8(&mut self, what: &str) -> R<u8> {
        Ok(self.take::<1>(what)?[0])
    }

    fn u32(&mut self, what: &str) -> R<u32> {
        Ok(u32::from_le_bytes(self.take(what)?))
    }

    fn i32(&mut self, what: &str) -> R<i32> {
        Ok(i32::from_le_bytes(self.take(what)?))
    }

    fn i64(&mut self, what: &str) -> R<i64> {
        Ok(i64::from_le_bytes(self.take(what)?))
    }

    fn skip(&mut self, n: u64, what: &dyn Fn() -> String) -> R<()> {
        self.need(n, what)?;
        self.at += n;
        Ok(())
    }

    /// A mask of `words` 64-bit words: (active count, hash, words when `keep`).
    fn mask(&mut self, words: usize, what: &dyn Fn() -> String) -> R<Vec<u64>> {
        self.need(words as u64 * 8, what)?;
        let raw = self.bytes_at(self.at, words * 8)?;
        let out = raw
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        self.at += words as u64 * 8;
        Ok(out)
    }

    /// OpenVDB's `readString`: a u32 length and the bytes. Returns at most `keep` bytes.
    fn string(&mut self, what: &str, keep: usize) -> R<String> {
        let at = self.at;
        let n = self.u32(&format!("the length of {what}"))?;
        if n as u64 > self.left() {
            return self.fail(
                at,
                format!(
                    "{what} has a length of {n} bytes, but only {} bytes are left in {}: the file is corrupt",
                    self.left(),
                    self.region
                ),
            );
        }
        let k = (n as usize).min(keep);
        let s = String::from_utf8_lossy(self.bytes_at(self.at, k)?).into_owned();
        self.at += n as u64;
        Ok(s)
    }

    fn header(&mut self) -> R<()> {
        if self.len < 8 {
            return self.fail(0, "the file is too short to be a VDB file");
        }
        let magic = self.i64("the magic number")?;
        if magic != MAGIC {
            return self.fail(0, "not a VDB file (wrong magic number)");
        }
        let at = self.at;
        self.version = self.u32("the file format version")?;
        if !FILE_VERSIONS.contains(&self.version) {
            return self.fail(
                at,
                format!(
                    "file format version {} is not one volbatch can check (it reads versions {}-{}, \
                     written by OpenVDB 3.0 to 10); rewrite the file with a current OpenVDB",
                    self.version,
                    FILE_VERSIONS.start(),
                    FILE_VERSIONS.end()
                ),
            );
        }
        self.u32("the library major version")?;
        self.u32("the library minor version")?;
        let at = self.at;
        match self.u8("the grid-offsets flag")? {
            1 => {}
            0 => {
                return self.fail(
                    at,
                    "the file has no grid offsets (it was written as a stream, io::Stream); volbatch reads \
                     files written by openvdb::io::File: rewrite it with File::write",
                )
            }
            v => return self.fail(at, format!("the grid-offsets flag is {v}, not 0 or 1")),
        }
        let at = self.at;
        let uuid = self.take::<36>("the file's UUID")?;
        let ok = uuid.iter().enumerate().all(|(i, &c)| {
            if [8, 13, 18, 23].contains(&i) {
                c == b'-'
            } else {
                c.is_ascii_hexdigit()
            }
        });
        if !ok {
            return self.fail(
                at,
                "the file's UUID is not 36 characters of the form xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx",
            );
        }
        Ok(())
    }

    /// A `MetaMap`. `grid` collects the grid's `name` and the delayed-load leaf count.
    fn metamap(&mut self, label: &str, mut grid: Option<&mut GridMeta>) -> R<()> {
        let at = self.at;
        let count = self.u32(&format!("{label}'s entry count"))?;
        // An entry is at least its name, type and size fields.
        if count as u64 * 12 > self.left() {
            return self.fail(
                at,
                format!(
                    "{label} declares {count} entries, which cannot fit in the {} bytes left in {}",
                    self.left(),
                    self.region
                ),
            );
        }
        for i in 0..count {
            let name = self.string(&format!("the name of {label} entry {i}"), 256)?;
            let entry = || format!("{label} entry `{}`", printable(&name));
            let ty = self.string(&format!("the type name of {}", entry()), 64)?;
            let at = self.at;
            let size = self.u32(&format!("the size of {}", entry()))?;
            if size as u64 > self.left() {
                return self.fail(
                    at,
                    format!(
                        "{} ({}) has a size of {size} bytes, but only {} bytes are left in {}: the file is corrupt",
                        entry(),
                        printable(&ty),
                        self.left(),
                        self.region
                    ),
                );
            }
            let fixed = match ty.as_str() {
                "bool" => Some(1),
                "float" | "int32" => Some(4),
                "double" | "int64" | "vec2i" | "vec2s" => Some(8),
                "vec3i" | "vec3s" => Some(12),
                "vec2d" | "vec4i" | "vec4s" => Some(16),
                "vec3d" => Some(24),
                "vec4d" => Some(32),
                "mat4s" => Some(64),
                "mat4d" => Some(128),
                _ => None,
            };
            if name == "is_saved_as_half_float" {
                // OpenVDB reads a grid's tree as half floats when this entry's asBool() is
                // true, whatever its type: only a bool of 0 or 1 is accepted.
                let value = if ty == "bool" && size == 1 {
                    self.bytes_at(self.at, 1)?[0]
                } else {
                    u8::MAX
                };
                if value > 1 {
                    return self.fail(
                        at,
                        format!(
                            "{} must be a bool of 0 or 1 (OpenVDB reads the tree as half floats by it), \
                             not {} of {size} bytes: the file is corrupt",
                            entry(),
                            printable(&ty)
                        ),
                    );
                }
                if let Some(g) = grid.as_deref_mut() {
                    g.half = Some((value == 1, at));
                }
            }
            match (fixed, ty.as_str()) {
                (Some(n), _) => {
                    if size != n {
                        return self.fail(
                            at,
                            format!(
                                "{} of type {ty} declares {size} bytes, but OpenVDB reads {n}: the file is corrupt",
                                entry()
                            ),
                        );
                    }
                    self.at += n as u64;
                }
                (None, "string") => {
                    let keep = (size as usize).min(256);
                    let value = String::from_utf8_lossy(self.bytes_at(self.at, keep)?).into_owned();
                    if name == "name" {
                        if let Some(g) = grid.as_deref_mut() {
                            g.name = Some(value);
                        }
                    }
                    self.at += size as u64;
                }
                (None, "__delayedload") => {
                    let count = self.delayed_load(size, &entry())?;
                    if let Some(g) = grid.as_deref_mut() {
                        g.delayed_leaves = count.map(|c| (c, at));
                    }
                }
                _ => self.at += size as u64,
            }
        }
        Ok(())
    }

    /// OpenVDB's `DelayedLoadMetadata::readValue` of `size` bytes: the leaf count, then the
    /// per-leaf mask bytes and compressed sizes, each raw or as one blosc chunk. Returns the
    /// leaf count (`None` for an empty value).
    fn delayed_load(&mut self, size: u32, entry: &str) -> R<Option<u32>> {
        if size == 0 {
            return Ok(None);
        }
        let start = self.at;
        let (outer_end, outer_region) = (self.end, std::mem::take(&mut self.region));
        self.end = start + size as u64;
        self.region = entry.to_string();
        let result = (|| {
            let at = self.at;
            let count = self.u32("the delayed-load leaf count")?;
            // Each leaf takes at least its masks in the grid.
            if count as u64 * MIN_LEAF_BYTES > outer_end - start {
                return self.fail(
                    at,
                    format!(
                        "{entry}: a leaf count of {count} cannot fit in the grid's {} bytes",
                        outer_end - start
                    ),
                );
            }
            for (part, elem) in [("mask", 1u64), ("compressed sizes", 8)] {
                let at = self.at;
                let bytes = self.u32(&format!("the size of the delayed-load {part}"))?;
                if part == "compressed sizes" && bytes == u32::MAX {
                    break;
                }
                let expected = count as u64 * elem;
                if bytes > 0 {
                    let what = || format!("{entry}: the blosc-compressed {part}");
                    self.need(bytes as u64, &what)?;
                    self.blosc(self.at, bytes as u64, expected, true, &what)?;
                    self.at += bytes as u64;
                } else {
                    let what = || format!("{entry}: the {part} of {count} leaves");
                    if expected > self.left() {
                        return self.fail(
                            at,
                            format!(
                                "{}: {expected} bytes, but only {} are left in it",
                                what(),
                                self.left()
                            ),
                        );
                    }
                    self.skip(expected, &what)?;
                }
            }
            Ok(count)
        })();
        self.region = outer_region;
        self.end = outer_end;
        let count = result?;
        self.at = start + size as u64;
        Ok(Some(count))
    }

    /// A blosc chunk of `size` bytes at `start` that must decompress to `expected` bytes:
    /// its header, block table and split sizes must agree with the chunk and stay inside it.
    /// `padded`: OpenVDB's stream compression (the delayed-load table) pads a buffer of
    /// fewer than 128 bytes to 128 before compressing it.
    fn blosc(
        &mut self,
        start: u64,
        size: u64,
        expected: u64,
        padded: bool,
        what: &dyn Fn() -> String,
    ) -> R<()> {
        if size < 16 {
            return self.fail(
                start,
                format!(
                    "{}: a blosc chunk of {size} bytes is shorter than its 16-byte header",
                    what()
                ),
            );
        }
        let h: [u8; 16] = self.bytes_at(start, 16)?.try_into().unwrap();
        let word = |i: usize| u32::from_le_bytes(h[i..i + 4].try_into().unwrap()) as u64;
        let (version, flags, typesize) = (h[0], h[2], h[3] as u64);
        let (nbytes, blocksize, cbytes) = (word(4), word(8), word(12));
        let bad = |s: String| Corrupt {
            at: start,
            what: format!("{}: blosc chunk header: {s}: the file is corrupt", what()),
        };
        if version == 0 || version > 2 {
            return Err(bad(format!("format version {version} is not 1 or 2")));
        }
        let pad = padded && expected <= BLOSC_PAD_BYTES && nbytes == BLOSC_PAD_BYTES;
        if nbytes != expected && !pad {
            return Err(bad(format!(
                "it decompresses to {nbytes} bytes, but the values take {expected}"
            )));
        }
        if cbytes != size {
            return Err(bad(format!(
                "it says {cbytes} compressed bytes, but the size prefix says {size}"
            )));
        }
        if nbytes == 0 {
            // OpenVDB writes a node without active values as a header-only chunk.
            if cbytes != 16 {
                return Err(bad(format!("an empty chunk takes 16 bytes, not {cbytes}")));
            }
            return Ok(());
        }
        if typesize == 0 || blocksize == 0 || blocksize > nbytes {
            return Err(bad(format!(
                "type size {typesize} and block size {blocksize} do not fit {nbytes} bytes"
            )));
        }
        if flags & 0x02 != 0 {
            // Stored uncompressed after the header.
            if cbytes != 16 + nbytes {
                return Err(bad(format!(
                    "an uncompressed chunk of {nbytes} bytes takes {} bytes, not {cbytes}",
                    16 + nbytes
                )));
            }
            return Ok(());
        }
        let nblocks = nbytes.div_ceil(blocksize);
        let table_end = 16 + 4 * nblocks;
        if table_end > cbytes {
            return Err(bad(format!(
                "its table of {nblocks} blocks does not fit in {cbytes} bytes"
            )));
        }
        let table: Vec<u64> = self
            .bytes_at(start + 16, 4 * nblocks as usize)?
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().unwrap()) as u64)
            .collect();
        let leftover = nbytes % blocksize;
        let dont_split = flags & 0x10 != 0;
        for (j, &bstart) in table.iter().enumerate() {
            let last = j as u64 == nblocks - 1;
            let bsize = if last && leftover > 0 {
                leftover
            } else {
                blocksize
            };
            if bstart < table_end || bstart >= cbytes {
                return Err(bad(format!(
                    "block {j} starts at {bstart}, outside the chunk's data ({table_end}..{cbytes})"
                )));
            }
            let leftover_block = last && leftover > 0;
            let splits = if !(dont_split || leftover_block) {
                typesize
            } else {
                1
            };
            let neblock = bsize / splits;
            if neblock == 0 {
                return Err(bad(format!(
                    "block {j} of {bsize} bytes cannot be split in {splits}"
                )));
            }
            let mut p = bstart;
            for s in 0..splits {
                if p + 4 > cbytes {
                    return Err(bad(format!("block {j} split {s} starts past the chunk")));
                }
                let raw: [u8; 4] = self.bytes_at(start + p, 4)?.try_into().unwrap();
                let csize = i32::from_le_bytes(raw) as i64;
                p += 4;
                if csize <= 0 || csize as u64 > neblock || p + csize as u64 > cbytes {
                    return Err(bad(format!(
                        "block {j} split {s} has {csize} compressed bytes (of at most {neblock}, {} left)",
                        cbytes - p
                    )));
                }
                p += csize as u64;
            }
        }
        Ok(())
    }

    /// One grid: the descriptor at the current position, then the grid at its offsets.
    fn grid(&mut self, g: u32) -> R<GridFacts> {
        let unique_name = self.string(&format!("grid {g}'s name"), 256)?;
        let label = format!("grid `{}`", printable(strip_suffix(&unique_name)));
        let full_type = self.string(&format!("{label}'s type name"), 256)?;
        let (grid_type, half) = match full_type.strip_suffix(HALF_SUFFIX) {
            Some(t) => (t.to_string(), true),
            None => (full_type.clone(), false),
        };
        let instance_parent = self.string(&format!("{label}'s instance parent name"), 256)?;
        let at = self.at;
        let grid_pos = self.i64(&format!("{label}'s grid offset"))?;
        let block_pos = self.i64(&format!("{label}'s block offset"))?;
        let end_pos = self.i64(&format!("{label}'s end offset"))?;
        let desc_end = self.at as i64;
        if !(desc_end <= grid_pos && grid_pos <= block_pos && block_pos <= end_pos) {
            return self.fail(
                at,
                format!(
                    "{label}'s descriptor is corrupt: offsets {grid_pos}, {block_pos}, {end_pos} \
                     (grid, block, end) must be ordered and after the descriptor (byte {desc_end})"
                ),
            );
        }
        if end_pos as u64 > self.len {
            return self.fail(
                at,
                format!(
                    "the file is truncated: {label}'s data ends at byte {end_pos} but the file has {} bytes",
                    self.len
                ),
            );
        }
        let (grid_pos, block_pos, end_pos) = (grid_pos as u64, block_pos as u64, end_pos as u64);
        self.at = grid_pos;
        self.end = end_pos;
        self.region = format!("{label} (bytes {grid_pos}..{end_pos})");
        let at = self.at;
        self.compression = self.u32(&format!("{label}'s compression flags"))?;
        if self.compression & !(COMPRESS_ZIP | COMPRESS_ACTIVE_MASK | COMPRESS_BLOSC) != 0 {
            return self.fail(
                at,
                format!(
                    "{label}'s compression flags {:#x} have bits OpenVDB does not define",
                    self.compression
                ),
            );
        }
        let mut meta = GridMeta::default();
        self.metamap(&format!("{label}'s metadata"), Some(&mut meta))?;
        // OpenVDB takes the half-float flag from the metadata (absent: full precision); a
        // valid file's type name says the same.
        let (meta_half, half_at) = meta.half.unwrap_or((false, at));
        if meta_half != half {
            return self.fail(
                half_at,
                format!(
                    "{label}'s type name {} half floats but its is_saved_as_half_float metadata {}: \
                     the file is corrupt",
                    if half { "says" } else { "does not say" },
                    if meta_half { "does" } else { "does not" }
                ),
            );
        }
        self.half = half;
        self.transform(&label)?;
        let value = ValueKind::of(&grid_type);
        let tree = match value {
            Some(v) if instance_parent.is_empty() => Some(self.tree(&label, v)?),
            _ => None,
        };
        match (meta.delayed_leaves, &tree) {
            (Some((count, at)), Some(t)) if count as u64 != t.leaves => {
                return self.fail(
                    at,
                    format!(
                        "{label}'s delayed-load metadata is for {count} leaves, but its tree has {}: the file is corrupt",
                        t.leaves
                    ),
                );
            }
            _ => {}
        }
        Ok(GridFacts {
            unique_name,
            meta_name: meta.name,
            grid_type,
            half,
            instance_parent,
            grid_pos,
            block_pos,
            end_pos,
            tree,
        })
    }

    fn transform(&mut self, label: &str) -> R<()> {
        let at = self.at;
        let map = self.string(&format!("{label}'s transform type"), 64)?;
        let body: u64 = match map.as_str() {
            "AffineMap" | "UnitaryMap" => 128,
            "ScaleMap" | "UniformScaleMap" => 120,
            "ScaleTranslateMap" | "UniformScaleTranslateMap" => 144,
            "TranslationMap" => 24,
            "NonlinearFrustumMap" => {
                self.skip(64, &|| format!("{label}'s frustum box, taper and depth"))?;
                let second = self.string(&format!("{label}'s frustum second map type"), 64)?;
                if second != "AffineMap" {
                    return self.fail(
                        at,
                        format!(
                            "{label}'s frustum map has a second map `{}`, not an AffineMap",
                            printable(&second)
                        ),
                    );
                }
                128
            }
            other => {
                return self.fail(
                    at,
                    format!(
                        "{label}'s transform type `{}` is not one OpenVDB defines",
                        printable(other)
                    ),
                )
            }
        };
        self.skip(body, &|| format!("{label}'s {map}"))
    }

    fn tree(&mut self, label: &str, value: ValueKind) -> R<TreeFacts> {
        let vsize = value.size();
        let at = self.at;
        let buffers = self.i32(&format!("{label}'s tree buffer count"))?;
        if buffers != 1 {
            return self.fail(
                at,
                format!("{label}'s tree has {buffers} buffers; OpenVDB writes 1"),
            );
        }
        self.skip(vsize, &|| format!("{label}'s background value"))?;
        let at = self.at;
        let tiles = self.u32(&format!("{label}'s root tile count"))?;
        let children = self.u32(&format!("{label}'s root child count"))?;
        let tile_bytes = 12 + vsize + 1;
        // A child is its origin and at least an internal node's two masks.
        let need = tiles as u64 * tile_bytes + children as u64 * (12 + 2 * 4096);
        if need > self.left() {
            return self.fail(
                at,
                format!(
                    "{label}'s root declares {tiles} tiles and {children} children, which need at least \
                     {need} bytes, but only {} are left in the grid: the file is corrupt",
                    self.left()
                ),
            );
        }
        let mut facts = TreeFacts {
            value,
            leaves: 0,
            tile_slots: tiles as u64,
            leaf_voxels: 0,
        };
        let mut keys: Vec<[i32; 3]> = Vec::with_capacity(tiles as usize + children as usize);
        let mut prev: Option<[i32; 3]> = None;
        for t in 0..tiles {
            let at = self.at;
            let key = self.coord(&format!("{label}'s root tile {t}"))?;
            self.root_key(at, label, "tile", key, prev)?;
            prev = Some(key);
            keys.push(key);
            self.skip(vsize, &|| format!("{label}'s root tile {t} value"))?;
            let at = self.at;
            let active = self.u8(&format!("{label}'s root tile {t} active flag"))?;
            if active > 1 {
                return self.fail(
                    at,
                    format!("{label}'s root tile {t} has an active flag of {active}, not 0 or 1"),
                );
            }
        }
        keys.sort_unstable();
        let mut leaves = Vec::new();
        let mut prev = None;
        for c in 0..children {
            let at = self.at;
            let key = self.coord(&format!("{label}'s root child {c}"))?;
            self.root_key(at, label, "child", key, prev)?;
            if keys.binary_search(&key).is_ok() {
                return self.fail(
                    at,
                    format!(
                        "{label}'s root child {c} at {key:?} has the key of a root tile: the file is corrupt"
                    ),
                );
            }
            prev = Some(key);
            self.internal5(label, key, vsize, &mut facts, &mut leaves)?;
        }
        facts.leaves = leaves.len() as u64;
        // The buffers, in the same order (root children in map order, which the keys follow).
        for (n, leaf) in leaves.iter().enumerate() {
            let what = || format!("{label}'s leaf {n} at {:?}", leaf.origin);
            let at = self.at;
            let mask = self.mask(8, &|| format!("{}'s buffer value mask", what()))?;
            if mask_hash(&mask) != leaf.mask_hash {
                return self.fail(
                    at,
                    format!(
                        "{}: the buffer's value mask differs from the topology's: the file is corrupt",
                        what()
                    ),
                );
            }
            self.values(&what, 512, leaf.active as u64, vsize)?;
            facts.leaf_voxels += leaf.active as u64;
        }
        Ok(facts)
    }

    fn coord(&mut self, what: &str) -> R<[i32; 3]> {
        let b: [u8; 12] = self.take(&format!("{what}'s origin"))?;
        Ok(std::array::from_fn(|a| {
            i32::from_le_bytes(b[4 * a..4 * a + 4].try_into().unwrap())
        }))
    }

    /// Root keys must be aligned to the 4096-voxel child size and strictly increasing in
    /// OpenVDB's map order (x, then y, then z), as OpenVDB writes them.
    fn root_key(
        &self,
        at: u64,
        label: &str,
        kind: &str,
        key: [i32; 3],
        prev: Option<[i32; 3]>,
    ) -> R<()> {
        if key.iter().any(|&k| k & 4095 != 0) {
            return self.fail(
                at,
                format!("{label}'s root {kind} key {key:?} is not a multiple of 4096: the file is corrupt"),
            );
        }
        if prev.is_some_and(|p| p >= key) {
            return self.fail(
                at,
                format!(
                    "{label}'s root {kind} key {key:?} does not follow {:?} in order: the file is corrupt",
                    prev.unwrap()
                ),
            );
        }
        Ok(())
    }

    fn internal5(
        &mut self,
        label: &str,
        origin: [i32; 3],
        vsize: u64,
        facts: &mut TreeFacts,
        leaves: &mut Vec<Leaf>,
    ) -> R<()> {
        let what = || format!("{label}'s upper internal node (32^3) at {origin:?}");
        let children = self.internal_masks(&what, 512, vsize)?;
        facts.tile_slots += 32768 - children.len() as u64;
        for i in children {
            let o = child_origin(origin, i, 5, 128);
            let what = || format!("{label}'s lower internal node (16^3) at {o:?}");
            let kids = self.internal_masks(&what, 64, vsize)?;
            facts.tile_slots += 4096 - kids.len() as u64;
            for j in kids {
                let lo = child_origin(o, j, 4, 8);
                let mask = self.mask(8, &|| format!("{label}'s leaf at {lo:?}'s value mask"))?;
                let active: u32 = mask.iter().map(|w| w.count_ones()).sum();
                leaves.push(Leaf {
                    origin: lo,
                    active: active as u16,
                    mask_hash: mask_hash(&mask),
                });
            }
        }
        Ok(())
    }

    /// An internal node's child and value masks of `words` words each and its compressed
    /// values; returns the child indices.
    fn internal_masks(
        &mut self,
        what: &dyn Fn() -> String,
        words: usize,
        vsize: u64,
    ) -> R<Vec<u32>> {
        let at = self.at;
        let child = self.mask(words, &|| format!("{}'s child mask", what()))?;
        let value = self.mask(words, &|| format!("{}'s value mask", what()))?;
        if child.iter().zip(&value).any(|(c, v)| c & v != 0) {
            return self.fail(
                at,
                format!(
                    "{}: an entry is both a child and an active tile: the file is corrupt",
                    what()
                ),
            );
        }
        let active: u64 = value.iter().map(|w| w.count_ones() as u64).sum();
        self.values(what, words as u64 * 64, active, vsize)?;
        let mut out = Vec::new();
        for (w, &bits) in child.iter().enumerate() {
            let mut b = bits;
            while b != 0 {
                out.push(w as u32 * 64 + b.trailing_zeros());
                b &= b - 1;
            }
        }
        Ok(out)
    }

    /// OpenVDB's `readCompressedValues` of a node of `count` values of which `active` are
    /// active (the value mask's count).
    fn values(&mut self, what: &dyn Fn() -> String, count: u64, active: u64, vsize: u64) -> R<()> {
        let at = self.at;
        let meta = self.u8(&format!("{}'s compression metadata byte", what()))?;
        if meta > 6 {
            return self.fail(
                at,
                format!(
                    "{}: compression metadata byte {meta} is not one OpenVDB writes (0-6): the file is corrupt",
                    what()
                ),
            );
        }
        if matches!(meta, 2 | 4 | 5) {
            self.skip(vsize, &|| format!("{}'s inactive value", what()))?;
        }
        if meta == 5 {
            self.skip(vsize, &|| format!("{}'s second inactive value", what()))?;
        }
        if matches!(meta, 3..=5) {
            self.skip(count / 8, &|| format!("{}'s selection mask", what()))?;
        }
        let n = if self.compression & COMPRESS_ACTIVE_MASK != 0 && meta != 6 {
            active
        } else {
            count
        };
        let esize = if self.half { 2 } else { vsize };
        if self.half && n == 0 {
            return Ok(());
        }
        let bytes = n * esize;
        let compressed = self.compression & (COMPRESS_BLOSC | COMPRESS_ZIP);
        if compressed == 0 {
            return self.skip(bytes, &|| format!("{}'s {n} values", what()));
        }
        let kind = if self.compression & COMPRESS_BLOSC != 0 {
            "blosc"
        } else {
            "zip"
        };
        let at = self.at;
        let size = self.i64(&format!("{}'s {kind} buffer size", what()))?;
        if size <= 0 {
            let raw = size.unsigned_abs();
            if raw != bytes {
                return self.fail(
                    at,
                    format!(
                        "compressed buffer size {size} of {} (negative: {raw} bytes stored uncompressed) does not \
                         match its {n} values of {esize} bytes ({bytes} bytes): the file is corrupt",
                        what()
                    ),
                );
            }
            return self.skip(raw, &|| format!("{}'s {n} uncompressed values", what()));
        }
        let size = size as u64;
        if size > self.left() {
            return self.fail(
                at,
                format!(
                    "compressed buffer size {size} of {} runs past the end of {} ({} bytes left): the file is \
                     truncated or corrupt",
                    what(),
                    self.region,
                    self.left()
                ),
            );
        }
        if kind == "blosc" {
            self.blosc(self.at, size, bytes, false, &|| {
                format!("{}'s compressed values", what())
            })?;
        }
        self.at += size;
        Ok(())
    }
}

/// What a grid's metadata says that the walk needs later.
#[derive(Default)]
struct GridMeta {
    name: Option<String>,
    /// The last `is_saved_as_half_float` entry's value and where it is.
    half: Option<(bool, u64)>,
    /// The delayed-load table's leaf count and where its entry's size is.
    delayed_leaves: Option<(u32, u64)>,
}

/// The origin of child `i` of an internal node at `origin` with `log2` entries per axis
/// of `child_dim` voxels each (OpenVDB's offset order: x slowest, z fastest).
fn child_origin(origin: [i32; 3], i: u32, log2: u32, child_dim: i32) -> [i32; 3] {
    let n = (1u32 << log2) - 1;
    let local = [i >> (2 * log2), (i >> log2) & n, i & n];
    std::array::from_fn(|a| origin[a] + local[a] as i32 * child_dim)
}
