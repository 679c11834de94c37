use super::*;
use crate::ffi;
use std::ffi::{CStr, CString};

const ERR_LEN: usize = 1024;

fn message(buf: &[u8]) -> String {
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    // OpenVDB's messages can carry garbage from a corrupt file: keep them printable.
    let text: String = String::from_utf8_lossy(&buf[..end])
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    text.trim().to_string()
}

fn c_path(path: &Path) -> Result<CString> {
    use std::os::unix::ffi::OsStrExt;
    CString::new(path.as_os_str().as_bytes())
        .map_err(|_| Error::input(path, "the path contains a NUL byte"))
}

fn c_str(buf: &[std::os::raw::c_char]) -> String {
    // SAFETY: the shim NUL-terminates every fixed-size name it fills.
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_string_lossy()
        .into_owned()
}

/// An open file (owns the shim's handle).
pub struct File(*mut ffi::vdb_file);

impl Drop for File {
    fn drop(&mut self) {
        // SAFETY: the handle came from vdb_file_open and is freed once.
        unsafe { ffi::vdb_file_free(self.0) }
    }
}

/// A grid read into OpenVDB's memory (owns the shim's handle).
struct Grid(*mut ffi::vdb_grid);

impl Drop for Grid {
    fn drop(&mut self) {
        // SAFETY: the handle came from vdb_file_read_grid and is freed once.
        unsafe { ffi::vdb_grid_free(self.0) }
    }
}

impl File {
    /// Opens a file that passed [`check::check`] (the caller runs it).
    pub fn open(path: &Path) -> Result<File> {
        let p = c_path(path)?;
        let mut handle = std::ptr::null_mut();
        let mut err = [0u8; ERR_LEN];
        // SAFETY: valid C string, out pointer and buffer of ERR_LEN bytes.
        let code = unsafe {
            ffi::vdb_file_open(p.as_ptr(), &mut handle, err.as_mut_ptr().cast(), ERR_LEN)
        };
        if code != ffi::VDB_OK as i32 || handle.is_null() {
            return Err(Error::input(
                path,
                format!("OpenVDB cannot read the file: {}", message(&err)),
            ));
        }
        Ok(File(handle))
    }

    pub fn grids(&self, path: &Path) -> Result<Vec<GridInfo>> {
        // SAFETY: a live handle.
        let n = unsafe { ffi::vdb_file_grid_count(self.0) };
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            // SAFETY: vdb_grid_info is plain data; all-zero is a valid value.
            let mut info: ffi::vdb_grid_info = unsafe { std::mem::zeroed() };
            let mut err = [0u8; ERR_LEN];
            // SAFETY: live handle, index < count, valid out pointers.
            let code = unsafe {
                ffi::vdb_file_grid_info(self.0, i, &mut info, err.as_mut_ptr().cast(), ERR_LEN)
            };
            if code != ffi::VDB_OK as i32 {
                return Err(Error::input(
                    path,
                    format!("OpenVDB cannot read grid {i}'s metadata: {}", message(&err)),
                ));
            }
            let m = info.index_to_world;
            out.push(GridInfo {
                name: c_str(&info.name),
                value_type: c_str(&info.value_type),
                class: match info.grid_class as u32 {
                    ffi::VDB_CLASS_FOG_VOLUME => GridClass::FogVolume,
                    ffi::VDB_CLASS_LEVEL_SET => GridClass::LevelSet,
                    ffi::VDB_CLASS_STAGGERED => GridClass::Staggered,
                    _ => GridClass::Unknown,
                },
                voxel_size: info.voxel_size,
                index_to_world: (info.linear != 0)
                    .then(|| std::array::from_fn(|r| std::array::from_fn(|c| m[r * 4 + c]))),
                active_voxels: u64::try_from(info.active_voxels).ok(),
                bbox: (info.has_bbox != 0).then_some((info.bbox_min, info.bbox_max)),
                mem_bytes: u64::try_from(info.mem_bytes).ok(),
            });
        }
        Ok(out)
    }

    fn read_grid(&self, path: &Path, name: &str) -> Result<Grid> {
        let n = CString::new(name)
            .map_err(|_| Error::input(path, "a grid name contains a NUL byte"))?;
        let mut handle = std::ptr::null_mut();
        let mut err = [0u8; ERR_LEN];
        // SAFETY: live handle, valid C string, out pointer and buffer.
        let code = unsafe {
            ffi::vdb_file_read_grid(
                self.0,
                n.as_ptr(),
                &mut handle,
                err.as_mut_ptr().cast(),
                ERR_LEN,
            )
        };
        if code != ffi::VDB_OK as i32 || handle.is_null() {
            return Err(Error::input(
                path,
                format!("OpenVDB cannot read grid `{name}`: {}", message(&err)),
            ));
        }
        Ok(Grid(handle))
    }
}

/// Reads grid `requested` (see [`choose_grid`]) of a file that passed [`check::check`] and
/// hands its background, leaves and tiles to `sink`.
pub fn read(path: &Path, requested: Option<&str>, sink: &mut dyn GridSink) -> Result<()> {
    let file = File::open(path)?;
    let grids = file.grids(path)?;
    let info = choose_grid(&grids, requested)
        .map_err(|m| Error::input(path, m))?
        .clone();
    if info.index_to_world.is_none() {
        return Err(Error::input(path, format!("grid `{}` has a non-linear transform (e.g. a frustum); only affine transforms are supported", info.name)));
    }
    let grid = file.read_grid(path, &info.name)?;
    let g = grid.0;
    let (mut lo, mut hi) = ([0i32; 3], [0i32; 3]);
    // SAFETY: live grid handle, 3-element out arrays.
    let bounds = (unsafe { ffi::vdb_grid_bounds(g, lo.as_mut_ptr(), hi.as_mut_ptr()) }
        == ffi::VDB_OK as i32)
        .then_some((lo, hi));
    // SAFETY: live grid handle.
    let background = unsafe { ffi::vdb_grid_background(g) };
    // SAFETY: live grid handle.
    let (leaves, tiles) = unsafe { (ffi::vdb_grid_leaf_count(g), ffi::vdb_grid_tile_count(g)) };
    sink.begin(&info, background, bounds, leaves as u64, tiles as u64)?;
    let mut values = [0f32; 512];
    for i in 0..leaves {
        let mut origin = [0i32; 3];
        // SAFETY: index < count, 3- and 512-element buffers.
        if unsafe { ffi::vdb_grid_leaf(g, i, origin.as_mut_ptr(), values.as_mut_ptr()) }
            != ffi::VDB_OK as i32
        {
            return Err(Error::input(
                path,
                format!("grid `{}`: cannot copy leaf {i}", info.name),
            ));
        }
        sink.leaf(origin, &values)?;
    }
    for i in 0..tiles {
        let (mut a, mut b, mut v) = ([0i32; 3], [0i32; 3], 0f32);
        // SAFETY: index < count, valid out pointers.
        if unsafe { ffi::vdb_grid_tile(g, i, a.as_mut_ptr(), b.as_mut_ptr(), &mut v) }
            != ffi::VDB_OK as i32
        {
            return Err(Error::input(
                path,
                format!("grid `{}`: cannot copy tile {i}", info.name),
            ));
        }
        sink.tile(a, b, v)?;
    }
    Ok(())
}

pub fn write(path: &Path, volume: &Volume, name: &str, tolerance: f32) -> Result<()> {
    let g = &volume.geometry;
    let values: Vec<f32> = (0..volume.data.len())
        .map(|i| volume.data.get_f64(i) as f32)
        .collect();
    let m = index_to_world_of(g);
    let flat: Vec<f64> = m.iter().flatten().copied().collect();
    let class = match volume.stats.range {
        Some((lo, _)) if lo >= 0.0 => ffi::VDB_CLASS_FOG_VOLUME,
        _ => ffi::VDB_CLASS_UNKNOWN,
    };
    let c_name =
        CString::new(name).map_err(|_| Error::usage("the grid name contains a NUL byte"))?;
    let offset = [0i32; 3];
    // Through a temporary file renamed into place, or copied to a device or FIFO.
    crate::atomic::write_file_seekable(path, |tmp| {
        let c_tmp = c_path(tmp).map_err(|e| e.message)?;
        let mut err = [0u8; ERR_LEN];
        // SAFETY: valid C strings; dims (3), offset (3), values (dims product) and matrix
        // (16) buffers live for the call; error buffer of ERR_LEN bytes.
        let code = unsafe {
            ffi::vdb_write_float_grid(
                c_tmp.as_ptr(),
                c_name.as_ptr(),
                g.dims.as_ptr(),
                offset.as_ptr(),
                values.as_ptr(),
                0.0,
                tolerance,
                flat.as_ptr(),
                class as i32,
                err.as_mut_ptr().cast(),
                ERR_LEN,
            )
        };
        if code != ffi::VDB_OK as i32 {
            return Err(format!("OpenVDB cannot write the file: {}", message(&err)));
        }
        Ok(())
    })
    .map_err(|m| Error::output(path, m))
}
