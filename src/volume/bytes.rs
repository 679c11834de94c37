//! A file's bytes as the readers take them: bytes already in memory, or an open file read
//! where needed, so that the VTK readers read the text and the arrays they decode (the
//! values straight from the file into their own memory) and the VDB check reads only the
//! file's framing.

use std::io::{Read, Seek, SeekFrom};

/// The message for a failed read of the file, the same from every reader.
pub(crate) fn cannot_read(e: std::io::Error) -> String {
    format!("cannot read the file: {e}")
}

/// Bytes that can be read at any offset.
pub(crate) trait Bytes: Sync {
    /// How many bytes there are (not `len`, which the blanket implementation would
    /// shadow on vectors and slices where the trait is in scope).
    fn size(&self) -> u64;
    /// Fills `dst` with the bytes from `pos` on (an error if there are fewer).
    fn read_at(&self, pos: u64, dst: &mut [u8]) -> std::io::Result<()>;
}

impl<T: AsRef<[u8]> + Sync> Bytes for T {
    fn size(&self) -> u64 {
        self.as_ref().len() as u64
    }

    fn read_at(&self, pos: u64, dst: &mut [u8]) -> std::io::Result<()> {
        let src = usize::try_from(pos)
            .ok()
            .and_then(|p| self.as_ref().get(p..p.checked_add(dst.len())?))
            .ok_or(std::io::ErrorKind::UnexpectedEof)?;
        dst.copy_from_slice(src);
        Ok(())
    }
}

/// An open file, its length taken when opened.
pub(crate) struct FileBytes {
    file: std::sync::Mutex<std::fs::File>,
    len: u64,
}

impl FileBytes {
    pub(crate) fn open(path: &std::path::Path) -> std::io::Result<FileBytes> {
        let file = std::fs::File::open(path)?;
        let len = file.metadata()?.len();
        Ok(FileBytes {
            file: std::sync::Mutex::new(file),
            len,
        })
    }
}

impl Bytes for FileBytes {
    fn size(&self) -> u64 {
        self.len
    }

    fn read_at(&self, pos: u64, dst: &mut [u8]) -> std::io::Result<()> {
        let mut file = self.file.lock().unwrap_or_else(|e| e.into_inner());
        file.seek(SeekFrom::Start(pos))?;
        file.read_exact(dst)
    }
}

/// The bytes `start..start + len` of `src`, read at offsets from `start`.
#[derive(Clone, Copy)]
pub(crate) struct Region<'a> {
    pub src: &'a dyn Bytes,
    pub start: u64,
    pub len: u64,
}

impl<'a> Region<'a> {
    /// All of `src`.
    pub(crate) fn all(src: &'a dyn Bytes) -> Region<'a> {
        Region {
            src,
            start: 0,
            len: src.size(),
        }
    }

    /// Fills `dst` from `pos` (counted from the region's start) on; an error past its end.
    pub(crate) fn read_at(&self, pos: u64, dst: &mut [u8]) -> std::io::Result<()> {
        if pos.saturating_add(dst.len() as u64) > self.len {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        self.src.read_at(self.start + pos, dst)
    }

    /// `len` bytes from `pos` on, in a new vector.
    pub(crate) fn read_vec(&self, pos: u64, len: usize) -> std::io::Result<Vec<u8>> {
        let mut v = vec![0; len];
        self.read_at(pos, &mut v)?;
        Ok(v)
    }
}
