//! wisp-vdb-sys — OpenVDB files for wisp caches, through the system OpenVDB 10.
//!
//! A C++ shim (`shim/wisp_vdb.cpp`, one translation unit, plain-C header
//! `shim/wisp_vdb.h`) wraps Debian's `libopenvdb`; every shim entry point
//! turns C++ exceptions into an error code and message. This crate's safe
//! layer is all a caller sees:
//!
//! - [`write_points`] / [`read_points`]: a `PointDataGrid` (default name
//!   `points`) with Houdini's attribute names `P`, `v`, `Cd`, `Alpha`,
//!   `pscale`, `id`, `age` and `orient` (a `quats` attribute, x y z w, as
//!   Houdini's quaternion `orient` converts to and from VDB), stored without lossy codecs so everything written
//!   reads back equal (positions to float rounding of the voxel-relative
//!   storage).
//! - [`write_density`] / [`read_density`]: a fog-volume `FloatGrid` (default
//!   name `density`, `GRID_FOG_VOLUME`, background 0) from sparse voxels.
//!   Rasterising particles into those voxels is the caller's job (wisp-export
//!   does it in Rust, in parallel and deterministically).
//!
//! Files are byte-for-byte deterministic: OpenVDB stamps every file with a
//! random UUID, which this crate replaces with one derived from the file's
//! contents.
//!
//! ```
//! use wisp_vdb_sys::{read_points, write_points, PointAttributes, PointsOptions};
//!
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("points_0001.vdb");
//! let position = [[0.0, 1.0, 0.0], [0.5, 1.0, -0.5]];
//! let pscale = [0.01, 0.02];
//! let points = PointAttributes { position: &position, pscale: Some(&pscale), ..Default::default() };
//! write_points(&path, &points, &PointsOptions::default())?;
//! let back = read_points(&path, Some("points"))?;
//! assert_eq!(back.len(), 2);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Building needs `libopenvdb-dev libboost-dev libtbb-dev libclang-dev`
//! (`scripts/install-vdb-deps.sh`); the crate is left out of the workspace's
//! default members so a plain `cargo build` needs no C++.

#![cfg_attr(test, allow(clippy::unwrap_used))]

mod sys;

use std::path::{Path, PathBuf};

/// Name of the points grid wisp writes.
pub const POINTS_GRID: &str = "points";
/// Name of the density grid wisp writes (what Blender's Principled Volume reads).
pub const DENSITY_GRID: &str = "density";

/// What went wrong reading or writing an OpenVDB file.
#[derive(Debug, thiserror::Error)]
pub enum VdbError {
    /// The caller's data cannot be written (mismatched lengths, non-finite values...).
    #[error("{path}: invalid input: {message}")]
    InvalidInput {
        /// File that was being written or read.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The file could not be created, opened, read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OpenVDB's or the OS's message.
        message: String,
    },
    /// OpenVDB refused the file or the data (wrong grid type, missing grid, corrupt file).
    #[error("{path}: OpenVDB: {message}")]
    OpenVdb {
        /// The file.
        path: PathBuf,
        /// OpenVDB's message.
        message: String,
    },
    /// Memory ran out inside OpenVDB.
    #[error("{path}: out of memory in OpenVDB")]
    OutOfMemory {
        /// The file.
        path: PathBuf,
    },
}

impl VdbError {
    fn from_shim(path: &Path, e: sys::ShimError) -> Self {
        let path = path.to_path_buf();
        let message = e.message;
        match e.code {
            sys::code::INVALID => VdbError::InvalidInput { path, message },
            sys::code::IO => VdbError::Io { path, message },
            sys::code::ALLOC => VdbError::OutOfMemory { path },
            _ => VdbError::OpenVdb { path, message },
        }
    }

    fn invalid(path: &Path, message: impl Into<String>) -> Self {
        VdbError::InvalidInput {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// Version of the OpenVDB library linked in, as `(major, minor, patch)`.
pub fn library_version() -> (u32, u32, u32) {
    let v = sys::library_version().max(0) as u32;
    (v / 10000, (v / 100) % 100, v % 100)
}

/// Borrowed particle attributes for [`write_points`]. Every present
/// attribute has one entry per position.
#[derive(Debug, Clone, Copy, Default)]
pub struct PointAttributes<'a> {
    /// `P`: world-space positions in metres.
    pub position: &'a [[f32; 3]],
    /// `v`: velocities in m/s.
    pub velocity: Option<&'a [[f32; 3]]>,
    /// `Cd`: linear RGB colour.
    pub color: Option<&'a [[f32; 3]]>,
    /// `Alpha`: opacity 0–1.
    pub alpha: Option<&'a [f32]>,
    /// `pscale`: radius in metres.
    pub pscale: Option<&'a [f32]>,
    /// `id`: stable particle id (Houdini's `id` is a 32-bit int).
    pub id: Option<&'a [i32]>,
    /// `age`: seconds since emission.
    pub age: Option<&'a [f32]>,
    /// `orient`: unit quaternions x y z w (real part last), stored as
    /// OpenVDB's `Quat<float>` ("quats"), which Houdini reads as its
    /// quaternion `orient`.
    pub orient: Option<&'a [[f32; 4]]>,
}

/// Options of [`write_points`].
#[derive(Debug, Clone, PartialEq)]
pub struct PointsOptions {
    /// Grid name. Default [`POINTS_GRID`] (`"points"`).
    pub grid_name: String,
    /// Voxel size of the point grid in metres; `None` (default) lets OpenVDB
    /// choose one for about 8 points per voxel.
    pub voxel_size: Option<f64>,
}

impl Default for PointsOptions {
    fn default() -> Self {
        Self {
            grid_name: POINTS_GRID.into(),
            voxel_size: None,
        }
    }
}

/// Points read back from a file by [`read_points`], in the file's order
/// (OpenVDB sorts points by voxel, so not the order they were written in;
/// match them by `id`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Points {
    /// Voxel size of the grid's transform, metres.
    pub voxel_size: f64,
    /// `P`, world space.
    pub position: Vec<[f32; 3]>,
    /// `v`, when present.
    pub velocity: Option<Vec<[f32; 3]>>,
    /// `Cd`, when present.
    pub color: Option<Vec<[f32; 3]>>,
    /// `Alpha`, when present.
    pub alpha: Option<Vec<f32>>,
    /// `pscale`, when present.
    pub pscale: Option<Vec<f32>>,
    /// `id`, when present.
    pub id: Option<Vec<i32>>,
    /// `age`, when present.
    pub age: Option<Vec<f32>>,
    /// `orient` (x y z w), when present: from a `quats` or `quatd` attribute.
    pub orient: Option<Vec<[f32; 4]>>,
}

impl Points {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when the grid holds no points.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
}

fn c_path(path: &Path) -> Result<std::ffi::CString, VdbError> {
    sys::c_string(path.as_os_str().as_encoded_bytes())
        .ok_or_else(|| VdbError::invalid(path, "path contains a NUL byte"))
}

fn c_name(path: &Path, name: &str) -> Result<std::ffi::CString, VdbError> {
    if name.is_empty() {
        return Err(VdbError::invalid(path, "grid name is empty"));
    }
    sys::c_string(name.as_bytes())
        .ok_or_else(|| VdbError::invalid(path, format!("grid name {name:?} contains a NUL byte")))
}

fn flat3(v: &[[f32; 3]]) -> &[f32] {
    v.as_flattened()
}

fn unflat3(v: Vec<f32>) -> Vec<[f32; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// Writes `points` to `path` as one `PointDataGrid` (overwriting the file).
///
/// Errors when an attribute's length differs from the point count, a
/// position is not finite, the voxel size is not a positive finite number,
/// or the file cannot be written.
pub fn write_points(
    path: &Path,
    points: &PointAttributes<'_>,
    options: &PointsOptions,
) -> Result<(), VdbError> {
    let n = points.position.len();
    let lens = [
        ("v", points.velocity.map(<[_]>::len)),
        ("Cd", points.color.map(<[_]>::len)),
        ("Alpha", points.alpha.map(<[_]>::len)),
        ("pscale", points.pscale.map(<[_]>::len)),
        ("id", points.id.map(<[_]>::len)),
        ("age", points.age.map(<[_]>::len)),
        ("orient", points.orient.map(<[_]>::len)),
    ];
    for (name, len) in lens {
        if let Some(len) = len.filter(|&l| l != n) {
            return Err(VdbError::invalid(
                path,
                format!("attribute {name} has {len} values for {n} points"),
            ));
        }
    }
    if let Some(i) = points
        .position
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        return Err(VdbError::invalid(
            path,
            format!(
                "position of point {i} is not finite: {:?}",
                points.position[i]
            ),
        ));
    }
    let voxel_size = match options.voxel_size {
        Some(v) if v.is_finite() && v > 0.0 => v,
        Some(v) => {
            return Err(VdbError::invalid(
                path,
                format!("voxel size must be a positive number of metres, got {v}"),
            ))
        }
        None => 0.0,
    };
    let raw = sys::RawPoints {
        count: n,
        position: flat3(points.position),
        velocity: points.velocity.map(flat3),
        color: points.color.map(flat3),
        alpha: points.alpha,
        pscale: points.pscale,
        id: points.id,
        age: points.age,
        orient: points.orient.map(<[[f32; 4]]>::as_flattened),
    };
    let cpath = c_path(path)?;
    let cname = c_name(path, &options.grid_name)?;
    sys::write_points(&cpath, &cname, &raw, voxel_size)
        .map_err(|e| VdbError::from_shim(path, e))?;
    uuid::make_deterministic(path)
}

/// Reads the `PointDataGrid` named `grid_name` (the first one in the file
/// when `None`) with the attributes wisp writes; attributes the file does
/// not carry come back as `None`.
pub fn read_points(path: &Path, grid_name: Option<&str>) -> Result<Points, VdbError> {
    let cpath = c_path(path)?;
    let cname = grid_name.map(|n| c_name(path, n)).transpose()?;
    let raw =
        sys::read_points(&cpath, cname.as_deref()).map_err(|e| VdbError::from_shim(path, e))?;
    Ok(Points {
        voxel_size: raw.voxel_size,
        position: unflat3(raw.position),
        velocity: raw.velocity.map(unflat3),
        color: raw.color.map(unflat3),
        alpha: raw.alpha,
        pscale: raw.pscale,
        id: raw.id,
        age: raw.age,
        orient: raw.orient.map(|v| {
            v.chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect()
        }),
    })
}

/// Sparse voxels of a density grid: voxel `ijk[n]` (index space; centred at
/// `ijk * voxel_size` in world space) has value `values[n]`.
#[derive(Debug, Clone, Copy)]
pub struct DensityVoxels<'a> {
    /// Voxel edge in metres.
    pub voxel_size: f64,
    /// Index coordinates, each at most once.
    pub ijk: &'a [[i32; 3]],
    /// Density of each voxel (finite, ≥ 0).
    pub values: &'a [f32],
}

/// Writes a fog-volume `FloatGrid` named `grid_name` (see [`DENSITY_GRID`])
/// holding `voxels` as active voxels, background 0.
///
/// Errors on mismatched lengths, a negative or non-finite value, a repeated
/// coordinate, a bad voxel size, or when the file cannot be written.
pub fn write_density(
    path: &Path,
    grid_name: &str,
    voxels: &DensityVoxels<'_>,
) -> Result<(), VdbError> {
    if voxels.ijk.len() != voxels.values.len() {
        return Err(VdbError::invalid(
            path,
            format!(
                "{} voxel coordinates for {} values",
                voxels.ijk.len(),
                voxels.values.len()
            ),
        ));
    }
    if !(voxels.voxel_size.is_finite() && voxels.voxel_size > 0.0) {
        return Err(VdbError::invalid(
            path,
            format!(
                "voxel size must be a positive number of metres, got {}",
                voxels.voxel_size
            ),
        ));
    }
    if let Some(i) = voxels
        .values
        .iter()
        .position(|v| !(v.is_finite() && *v >= 0.0))
    {
        return Err(VdbError::invalid(
            path,
            format!(
                "density of voxel {:?} must be finite and >= 0, got {}",
                voxels.ijk[i], voxels.values[i]
            ),
        ));
    }
    let cpath = c_path(path)?;
    let cname = c_name(path, grid_name)?;
    sys::write_density(
        &cpath,
        &cname,
        voxels.voxel_size,
        voxels.ijk.as_flattened(),
        voxels.values,
    )
    .map_err(|e| VdbError::from_shim(path, e))?;
    uuid::make_deterministic(path)
}

/// OpenVDB's grid class of a float grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridClass {
    /// No class set.
    Unknown,
    /// Narrow-band signed distance field.
    LevelSet,
    /// Density volume (what wisp writes).
    FogVolume,
    /// Staggered vector field (not expected on float grids).
    Staggered,
}

/// A float grid read back by [`read_density`]: every active voxel (active
/// tiles expanded), in OpenVDB's tree order.
#[derive(Debug, Clone, PartialEq)]
pub struct DensityGrid {
    /// Voxel edge in metres.
    pub voxel_size: f64,
    /// The grid's class.
    pub class: GridClass,
    /// Index coordinates of the active voxels.
    pub ijk: Vec<[i32; 3]>,
    /// Their values.
    pub values: Vec<f32>,
}

/// Reads the `FloatGrid` named `grid_name` (the first float grid when `None`).
pub fn read_density(path: &Path, grid_name: Option<&str>) -> Result<DensityGrid, VdbError> {
    let cpath = c_path(path)?;
    let cname = grid_name.map(|n| c_name(path, n)).transpose()?;
    let raw =
        sys::read_density(&cpath, cname.as_deref()).map_err(|e| VdbError::from_shim(path, e))?;
    let class = match raw.grid_class {
        1 => GridClass::LevelSet,
        2 => GridClass::FogVolume,
        3 => GridClass::Staggered,
        _ => GridClass::Unknown,
    };
    let ijk = raw
        .ijk
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    Ok(DensityGrid {
        voxel_size: raw.voxel_size,
        class,
        ijk,
        values: raw.values,
    })
}

#[doc(hidden)]
pub mod testing;
mod uuid;
