//! The raw bindgen bindings and the only unsafe code of the crate: each
//! function here checks what the C side needs (lengths, NUL-free strings),
//! calls the shim once and copies results into owned Rust values.
#![allow(unsafe_code)]

use std::ffi::{c_char, CStr, CString};

#[allow(
    non_camel_case_types,
    non_snake_case,
    non_upper_case_globals,
    dead_code,
    missing_docs,
    clippy::all
)]
mod bindings {
    include!(concat!(env!("OUT_DIR"), "/bindings.rs"));
}

/// Size of the message buffer handed to the shim.
const ERR_LEN: usize = 1024;

/// A failed shim call: its return code and message.
#[derive(Debug)]
pub(crate) struct ShimError {
    pub code: i32,
    pub message: String,
}

/// Return codes of the shim, mirrored from wisp_vdb.h.
pub(crate) mod code {
    pub const INVALID: i32 = super::bindings::WISP_VDB_ERR_INVALID as i32;
    pub const IO: i32 = super::bindings::WISP_VDB_ERR_IO as i32;
    pub const OPENVDB: i32 = super::bindings::WISP_VDB_ERR_OPENVDB as i32;
    pub const ALLOC: i32 = super::bindings::WISP_VDB_ERR_ALLOC as i32;
}

fn check(rc: i32, err: &[c_char; ERR_LEN]) -> Result<(), ShimError> {
    if rc == bindings::WISP_VDB_OK as i32 {
        return Ok(());
    }
    // SAFETY: the shim always NUL-terminates within ERR_LEN (snprintf), and
    // the buffer was zero-initialised in case it wrote nothing.
    let message = unsafe { CStr::from_ptr(err.as_ptr()) }
        .to_string_lossy()
        .into_owned();
    Err(ShimError { code: rc, message })
}

/// Borrowed point attributes in the shim's layout. All present slices have
/// `count` (scalars), `3 * count` (vectors) or `4 * count` (`orient`)
/// entries; callers check that.
pub(crate) struct RawPoints<'a> {
    pub count: usize,
    pub position: &'a [f32],
    pub velocity: Option<&'a [f32]>,
    pub color: Option<&'a [f32]>,
    pub alpha: Option<&'a [f32]>,
    pub pscale: Option<&'a [f32]>,
    pub id: Option<&'a [i32]>,
    pub age: Option<&'a [f32]>,
    pub orient: Option<&'a [f32]>,
}

fn opt_ptr<T>(s: Option<&[T]>) -> *const T {
    s.map_or(std::ptr::null(), <[T]>::as_ptr)
}

pub(crate) fn write_points(
    path: &CStr,
    grid: &CStr,
    p: &RawPoints<'_>,
    voxel_size: f64,
) -> Result<(), ShimError> {
    let check_len = |len: usize, per: usize| len == p.count * per;
    let lengths_ok = check_len(p.position.len(), 3)
        && p.velocity.is_none_or(|s| check_len(s.len(), 3))
        && p.color.is_none_or(|s| check_len(s.len(), 3))
        && [p.alpha, p.pscale, p.age]
            .iter()
            .all(|s| s.is_none_or(|s| check_len(s.len(), 1)))
        && p.id.is_none_or(|s| check_len(s.len(), 1))
        && p.orient.is_none_or(|s| check_len(s.len(), 4));
    if !lengths_ok {
        return Err(ShimError {
            code: code::INVALID,
            message: "attribute lengths differ from the point count".into(),
        });
    }
    let input = bindings::WispVdbPointsIn {
        count: p.count,
        position: p.position.as_ptr(),
        velocity: opt_ptr(p.velocity),
        color: opt_ptr(p.color),
        alpha: opt_ptr(p.alpha),
        pscale: opt_ptr(p.pscale),
        id: opt_ptr(p.id),
        age: opt_ptr(p.age),
        orient: opt_ptr(p.orient),
    };
    let mut err = [0 as c_char; ERR_LEN];
    // SAFETY: every pointer in `input` is null or points at a live slice of
    // the length the shim reads (checked above); strings are NUL-terminated;
    // the shim copies everything before returning and keeps no pointer.
    let rc = unsafe {
        bindings::wisp_vdb_write_points(
            path.as_ptr(),
            grid.as_ptr(),
            &input,
            voxel_size,
            err.as_mut_ptr(),
            ERR_LEN,
        )
    };
    check(rc, &err)
}

/// Points copied out of the shim, flat arrays.
pub(crate) struct OwnedPoints {
    pub voxel_size: f64,
    pub position: Vec<f32>,
    pub velocity: Option<Vec<f32>>,
    pub color: Option<Vec<f32>>,
    pub alpha: Option<Vec<f32>>,
    pub pscale: Option<Vec<f32>>,
    pub id: Option<Vec<i32>>,
    pub age: Option<Vec<f32>>,
    pub orient: Option<Vec<f32>>,
}

/// Copies `len` values from a shim-owned array (null = absent attribute).
///
/// # Safety
/// `ptr` is null or valid for `len` reads.
unsafe fn copy_out<T: Copy>(ptr: *const T, len: usize) -> Option<Vec<T>> {
    if ptr.is_null() {
        None
    } else if len == 0 {
        Some(Vec::new())
    } else {
        // SAFETY: guaranteed by the caller.
        Some(unsafe { std::slice::from_raw_parts(ptr, len) }.to_vec())
    }
}

/// A shim reader: `(path, grid name or null, out, err, err_len) -> code`.
type Reader<H> =
    unsafe extern "C" fn(*const c_char, *const c_char, *mut *mut H, *mut c_char, usize) -> i32;

/// Runs the shim reader `reader` on `path` and `grid` (None: the first grid
/// of its type) and checks its code and the handle it returns; `what` names
/// the result in the error when the handle is null.
fn read_handle<H>(
    what: &str,
    reader: Reader<H>,
    path: &CStr,
    grid: Option<&CStr>,
) -> Result<*mut H, ShimError> {
    let mut err = [0 as c_char; ERR_LEN];
    let mut handle: *mut H = std::ptr::null_mut();
    // SAFETY: valid NUL-terminated strings (or null for "first grid"), a
    // valid out pointer and error buffer of ERR_LEN bytes, as every shim
    // reader takes them.
    let rc = unsafe {
        reader(
            path.as_ptr(),
            grid.map_or(std::ptr::null(), CStr::as_ptr),
            &mut handle,
            err.as_mut_ptr(),
            ERR_LEN,
        )
    };
    check(rc, &err)?;
    if handle.is_null() {
        return Err(ShimError {
            code: code::OPENVDB,
            message: format!("shim returned no {what}"),
        });
    }
    Ok(handle)
}

pub(crate) fn read_points(path: &CStr, grid: Option<&CStr>) -> Result<OwnedPoints, ShimError> {
    let handle = read_handle("points", bindings::wisp_vdb_read_points, path, grid)?;
    // SAFETY: `handle` is a live result of wisp_vdb_read_points; zeroed
    // view is a valid all-null POD; the view's arrays have the lengths the
    // shim documents (count, 3 * count or 4 * count) and live until the free below.
    unsafe {
        let mut view: bindings::WispVdbPointsView = std::mem::zeroed();
        bindings::wisp_vdb_points_view(handle, &mut view);
        let n = view.count;
        let out = OwnedPoints {
            voxel_size: view.voxel_size,
            position: copy_out(view.position, 3 * n).unwrap_or_default(),
            velocity: copy_out(view.velocity, 3 * n),
            color: copy_out(view.color, 3 * n),
            alpha: copy_out(view.alpha, n),
            pscale: copy_out(view.pscale, n),
            id: copy_out(view.id, n),
            age: copy_out(view.age, n),
            orient: copy_out(view.orient, 4 * n),
        };
        bindings::wisp_vdb_points_free(handle);
        Ok(out)
    }
}

pub(crate) fn write_density(
    path: &CStr,
    grid: &CStr,
    voxel_size: f64,
    ijk: &[i32],
    values: &[f32],
) -> Result<(), ShimError> {
    if ijk.len() != 3 * values.len() {
        return Err(ShimError {
            code: code::INVALID,
            message: "voxel coordinates and values differ in length".into(),
        });
    }
    let mut err = [0 as c_char; ERR_LEN];
    // SAFETY: `ijk` holds 3 * values.len() ints (checked), strings are
    // NUL-terminated, the shim keeps no pointer.
    let rc = unsafe {
        bindings::wisp_vdb_write_density(
            path.as_ptr(),
            grid.as_ptr(),
            voxel_size,
            ijk.as_ptr(),
            values.as_ptr(),
            values.len(),
            err.as_mut_ptr(),
            ERR_LEN,
        )
    };
    check(rc, &err)
}

/// A float grid copied out of the shim.
pub(crate) struct OwnedDensity {
    pub voxel_size: f64,
    pub grid_class: i32,
    pub ijk: Vec<i32>,
    pub values: Vec<f32>,
}

pub(crate) fn read_density(path: &CStr, grid: Option<&CStr>) -> Result<OwnedDensity, ShimError> {
    let handle = read_handle("grid", bindings::wisp_vdb_read_density, path, grid)?;
    // SAFETY: as in read_points; arrays hold count and 3 * count values.
    unsafe {
        let mut view: bindings::WispVdbDensityView = std::mem::zeroed();
        bindings::wisp_vdb_density_view(handle, &mut view);
        let n = view.count;
        let out = OwnedDensity {
            voxel_size: view.voxel_size,
            grid_class: view.grid_class,
            ijk: copy_out(view.ijk, 3 * n).unwrap_or_default(),
            values: copy_out(view.values, n).unwrap_or_default(),
        };
        bindings::wisp_vdb_density_free(handle);
        Ok(out)
    }
}

pub(crate) fn library_version() -> i32 {
    // SAFETY: no arguments, no state.
    unsafe { bindings::wisp_vdb_library_version() }
}

/// `s` as a C string, or None when it holds a NUL byte.
pub(crate) fn c_string(s: &[u8]) -> Option<CString> {
    CString::new(s).ok()
}
