//! OpenVDB frames, and the particle → density splat shared with POV-Ray smoke.
//!
//! The splat ([`rasterize_density`]) is plain Rust and always built; the
//! `vdb` encoder that writes `points_%04d.vdb` (a `PointDataGrid` with
//! Houdini's attribute names) and `density_%04d.vdb` (a fog-volume
//! `FloatGrid` named `density`) needs the `vdb` cargo feature, which links
//! the system OpenVDB through `wisp-vdb-sys`. Without it, asking for `vdb`
//! is an error that says how to enable it.
//!
//! Why the splat is in Rust rather than OpenVDB's rasterisers: OpenVDB 10 has
//! no sphere-density rasteriser (only trilinear and frustum ones), the
//! POV-Ray `.df3` smoke needs the very same grid without any C++, and in
//! Rust the result is bit-identical for any thread count (see below) and
//! testable without OpenVDB.

use glam::Vec3;
use rayon::prelude::*;
use wisp_core::Frame;

use crate::encoder::{EncoderConfig, FrameEncoder};
use crate::ExportError;

/// Splats are never narrower than this many voxels (support radius), so a
/// particle smaller than a voxel still lands smoothly on several voxels
/// instead of aliasing onto one.
pub const MIN_SUPPORT_VOXELS: f64 = 1.5;

/// A single particle may not cover more voxels than this (a 128³ block):
/// beyond it the voxel size is far too small for the radii.
const MAX_SPLAT_VOXELS: u64 = 1 << 21;

/// Voxel coordinates must stay well inside `i32` (OpenVDB's `Coord`).
const MAX_INDEX: f64 = (1u32 << 30) as f64;

/// Bricks of 8³ voxels are the unit of parallel work.
const BRICK_LOG2: u32 = 3;
const BRICK: i32 = 1 << BRICK_LOG2;

/// How particles become a density grid.
#[derive(Debug, Clone, PartialEq)]
pub struct DensityOptions {
    /// Voxel edge in metres. Default `None`: chosen from the first non-empty
    /// frame by [`auto_voxel_size`] and kept for the whole sequence, so the
    /// grid does not change resolution from frame to frame.
    pub voxel_size: Option<f64>,
    /// Mass of one particle: the integral of its splat. Density is in mass
    /// per m³ (particles per m³ with the default 1, as in the solver).
    pub mass: f64,
    /// Splat radius as a multiple of the particle's radius. Default 1.
    pub radius_scale: f64,
    /// Automatic voxel sizes never resolve the longest side of the particle
    /// bounds with more than this many voxels. Default 256.
    pub max_resolution: u32,
}

impl Default for DensityOptions {
    fn default() -> Self {
        Self {
            voxel_size: None,
            mass: 1.0,
            radius_scale: 1.0,
            max_resolution: 256,
        }
    }
}

/// Sparse voxels of a density grid. Voxel `ijk` is centred at
/// `ijk * voxel_size` (OpenVDB's index space). Sorted by 8³ brick, then
/// z, y, x within the brick; only voxels with a positive value are listed.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SparseDensity {
    /// Voxel edge, metres.
    pub voxel_size: f64,
    /// Index coordinates of the non-zero voxels.
    pub ijk: Vec<[i32; 3]>,
    /// Their density, mass per m³.
    pub values: Vec<f32>,
}

impl SparseDensity {
    /// Σ density × voxel volume: the splatted mass (particle count × mass).
    pub fn total_mass(&self) -> f64 {
        let sum: f64 = self.values.iter().map(|&v| f64::from(v)).sum();
        sum * self.voxel_size.powi(3)
    }

    /// Inclusive index bounds of the voxels, `None` when there are none.
    pub fn index_bounds(&self) -> Option<([i32; 3], [i32; 3])> {
        let first = *self.ijk.first()?;
        Some(self.ijk.iter().fold((first, first), |(lo, hi), c| {
            (
                [lo[0].min(c[0]), lo[1].min(c[1]), lo[2].min(c[2])],
                [hi[0].max(c[0]), hi[1].max(c[1]), hi[2].max(c[2])],
            )
        }))
    }

    /// The largest voxel value (0 when empty).
    pub fn max_value(&self) -> f32 {
        self.values.iter().copied().fold(0.0, f32::max)
    }
}

/// Fallback voxel size (metres) when the particles give no scale at all
/// (one particle of radius 0).
const FALLBACK_VOXEL: f64 = 0.01;

/// A voxel size for `position`/`radius`: the median splat radius divided by
/// [`MIN_SUPPORT_VOXELS`] (so a typical particle's splat is exactly its
/// sphere), but never finer than the bounds' longest side divided by
/// `options.max_resolution`.
pub fn auto_voxel_size(position: &[Vec3], radius: &[f32], options: &DensityOptions) -> f64 {
    let mut radii: Vec<f64> = radius
        .iter()
        .map(|&r| f64::from(r) * options.radius_scale)
        .filter(|r| r.is_finite() && *r > 0.0)
        .collect();
    let from_radius = if radii.is_empty() {
        0.0
    } else {
        let mid = radii.len() / 2;
        let (_, median, _) = radii.select_nth_unstable_by(mid, f64::total_cmp);
        *median / MIN_SUPPORT_VOXELS
    };
    let (lo, hi) = position
        .iter()
        .filter(|p| p.is_finite())
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        });
    let extent = f64::from((hi - lo).max_element());
    let from_bounds = if extent.is_finite() {
        extent / f64::from(options.max_resolution.max(1))
    } else {
        0.0
    };
    let size = from_radius.max(from_bounds);
    if size > 0.0 {
        size
    } else {
        FALLBACK_VOXEL
    }
}

/// One particle's splat: support radius `h`, inclusive voxel range, and the
/// factor that makes its weights integrate to the particle's mass.
#[derive(Debug, Clone, Copy)]
struct Splat {
    center: [f64; 3],
    h: f64,
    lo: [i32; 3],
    hi: [i32; 3],
    scale: f64,
}

/// The smooth kernel: `(1 - (d/h)²)³` inside the support, C¹ at its edge.
#[inline]
fn kernel(d2: f64, h2: f64) -> f64 {
    if d2 >= h2 {
        0.0
    } else {
        let q = 1.0 - d2 / h2;
        q * q * q
    }
}

#[inline]
fn dist2(center: &[f64; 3], ijk: [i32; 3], vs: f64) -> f64 {
    (0..3)
        .map(|a| {
            let d = f64::from(ijk[a]) * vs - center[a];
            d * d
        })
        .sum()
}

fn plan_splat(
    i: usize,
    p: Vec3,
    r: f32,
    vs: f64,
    options: &DensityOptions,
) -> Result<Splat, ExportError> {
    if !p.is_finite() {
        return Err(ExportError::InvalidInput(format!(
            "density: particle {i} has a non-finite position {p}"
        )));
    }
    if !(r.is_finite() && r >= 0.0) {
        return Err(ExportError::InvalidInput(format!(
            "density: particle {i} has radius {r} (must be finite and >= 0)"
        )));
    }
    let center = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
    let h = (f64::from(r) * options.radius_scale).max(MIN_SUPPORT_VOXELS * vs);
    let mut lo = [0i32; 3];
    let mut hi = [0i32; 3];
    let mut cells: u64 = 1;
    for a in 0..3 {
        let l = ((center[a] - h) / vs).ceil();
        let u = ((center[a] + h) / vs).floor();
        if l.abs() > MAX_INDEX || u.abs() > MAX_INDEX {
            return Err(ExportError::InvalidInput(format!(
                "density: particle {i} at {p} is too far from the origin for voxel size {vs} m"
            )));
        }
        lo[a] = l as i32;
        hi[a] = u as i32;
        cells = cells.saturating_mul((i64::from(hi[a]) - i64::from(lo[a]) + 1).max(0) as u64);
    }
    if cells > MAX_SPLAT_VOXELS {
        return Err(ExportError::InvalidInput(format!(
            "density: particle {i} (radius {r} m) would cover {cells} voxels of {vs} m; \
             use a larger voxel size"
        )));
    }
    let h2 = h * h;
    let mut sum = 0.0;
    for z in lo[2]..=hi[2] {
        for y in lo[1]..=hi[1] {
            for x in lo[0]..=hi[0] {
                sum += kernel(dist2(&center, [x, y, z], vs), h2);
            }
        }
    }
    // h >= 1.5 voxels puts the nearest voxel centre (<= 0.87 voxels away)
    // well inside the support, so the sum is positive.
    let scale = if sum > 0.0 {
        options.mass / (sum * vs * vs * vs)
    } else {
        0.0
    };
    Ok(Splat {
        center,
        h,
        lo,
        hi,
        scale,
    })
}

/// Splats every particle into a sparse density grid of voxel edge
/// `voxel_size`: a smooth sphere kernel of support `max(radius ×
/// radius_scale, 1.5 voxels)`, normalised on the voxel lattice so that each
/// particle adds exactly `options.mass` (Σ density × voxel volume = count ×
/// mass, to float rounding).
///
/// Deterministic for any thread count: voxels are accumulated per 8³ brick,
/// each brick summing its particles in index order.
///
/// # Errors
/// [`ExportError::InvalidInput`] for mismatched slices, a non-finite position,
/// a negative or non-finite radius, a bad voxel size or mass, or a particle
/// that would cover more than 2²¹ voxels.
pub fn rasterize_density(
    position: &[Vec3],
    radius: &[f32],
    voxel_size: f64,
    options: &DensityOptions,
) -> Result<SparseDensity, ExportError> {
    check_density_inputs(position, radius, voxel_size, options)?;
    let vs = voxel_size;
    let splats: Vec<Splat> = position
        .par_iter()
        .zip(radius.par_iter())
        .enumerate()
        .map(|(i, (&p, &r))| plan_splat(i, p, r, vs, options))
        .collect::<Result<_, _>>()?;

    let pairs = brick_pairs(&splats);

    let mut runs: Vec<(usize, usize)> = Vec::new();
    let mut start = 0;
    for i in 1..=pairs.len() {
        if i == pairs.len() || pairs[i].0 != pairs[start].0 {
            runs.push((start, i));
            start = i;
        }
    }

    let bricks: Vec<Vec<([i32; 3], f32)>> = runs
        .par_iter()
        .map(|&(a, b)| accumulate_brick(&pairs[a..b], &splats, vs))
        .collect();

    let total: usize = bricks.iter().map(Vec::len).sum();
    let mut grid = SparseDensity {
        voxel_size: vs,
        ijk: Vec::with_capacity(total),
        values: Vec::with_capacity(total),
    };
    for (c, v) in bricks.into_iter().flatten() {
        grid.ijk.push(c);
        grid.values.push(v);
    }
    Ok(grid)
}

/// The checks of [`rasterize_density`]'s inputs.
fn check_density_inputs(
    position: &[Vec3],
    radius: &[f32],
    voxel_size: f64,
    options: &DensityOptions,
) -> Result<(), ExportError> {
    if position.len() != radius.len() {
        return Err(ExportError::InvalidInput(format!(
            "density: {} positions but {} radii",
            position.len(),
            radius.len()
        )));
    }
    if !(voxel_size.is_finite() && voxel_size > 0.0) {
        return Err(ExportError::InvalidInput(format!(
            "density: voxel size must be a positive number of metres, got {voxel_size}"
        )));
    }
    if !(options.mass.is_finite() && options.mass > 0.0) {
        return Err(ExportError::InvalidInput(format!(
            "density: particle mass must be positive, got {}",
            options.mass
        )));
    }
    if !(options.radius_scale.is_finite() && options.radius_scale >= 0.0) {
        return Err(ExportError::InvalidInput(format!(
            "density: radius scale must be >= 0, got {}",
            options.radius_scale
        )));
    }
    Ok(())
}

/// Every (brick, particle) pair of the splats, sorted by brick (z, y, x);
/// the stable sort keeps particles in index order inside each brick, which
/// fixes the summation order.
fn brick_pairs(splats: &[Splat]) -> Vec<([i32; 3], u32)> {
    let mut pairs: Vec<([i32; 3], u32)> = splats
        .par_iter()
        .enumerate()
        .flat_map_iter(|(i, s)| {
            let b0 = s.lo.map(|c| c >> BRICK_LOG2);
            let b1 = s.hi.map(|c| c >> BRICK_LOG2);
            (b0[2]..=b1[2]).flat_map(move |bz| {
                (b0[1]..=b1[1])
                    .flat_map(move |by| (b0[0]..=b1[0]).map(move |bx| ([bx, by, bz], i as u32)))
            })
        })
        .collect();
    pairs.par_sort_by_key(|&(b, _)| [b[2], b[1], b[0]]);
    pairs
}

/// The non-zero voxels of one brick: the sum, in particle order, of the
/// splats of `pairs` (all in that brick).
fn accumulate_brick(pairs: &[([i32; 3], u32)], splats: &[Splat], vs: f64) -> Vec<([i32; 3], f32)> {
    let origin = pairs[0].0.map(|c| c * BRICK);
    let mut acc = [0.0f64; (BRICK * BRICK * BRICK) as usize];
    for &(_, pi) in pairs {
        let s = &splats[pi as usize];
        let h2 = s.h * s.h;
        let lo: [i32; 3] = std::array::from_fn(|k| s.lo[k].max(origin[k]));
        let hi: [i32; 3] = std::array::from_fn(|k| s.hi[k].min(origin[k] + BRICK - 1));
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let w = kernel(dist2(&s.center, [x, y, z], vs), h2);
                    let idx = (((z - origin[2]) * BRICK + (y - origin[1])) * BRICK
                        + (x - origin[0])) as usize;
                    acc[idx] += w * s.scale;
                }
            }
        }
    }
    let mut out = Vec::new();
    for (idx, &v) in acc.iter().enumerate() {
        let v = v as f32;
        if v > 0.0 {
            let idx = idx as i32;
            let x = idx % BRICK;
            let y = (idx / BRICK) % BRICK;
            let z = idx / (BRICK * BRICK);
            out.push(([origin[0] + x, origin[1] + y, origin[2] + z], v));
        }
    }
    out
}

/// The voxel size for a sequence: the configured one, or the automatic one
/// from the first frame that has particles (kept afterwards).
#[derive(Debug, Clone, Default)]
pub(crate) struct SequenceVoxelSize {
    chosen: Option<f64>,
}

impl SequenceVoxelSize {
    /// The chosen size as bits, for checkpoints.
    pub(crate) fn chosen_bits(&self) -> Option<u64> {
        self.chosen.map(f64::to_bits)
    }

    /// Restore [`SequenceVoxelSize::chosen_bits`].
    pub(crate) fn set_chosen_bits(&mut self, bits: Option<u64>) {
        self.chosen = bits.map(f64::from_bits);
    }

    pub(crate) fn get(&mut self, frame: &Frame<'_>, options: &DensityOptions) -> f64 {
        if let Some(v) = options.voxel_size.or(self.chosen) {
            return v;
        }
        let v = auto_voxel_size(frame.position, frame.radius, options);
        if !frame.is_empty() {
            self.chosen = Some(v);
        }
        v
    }
}

/// File name patterns of the `vdb` format.
pub const POINTS_PATTERN: &str = "points_%04d.vdb";
/// Density files: a sequence Blender's volume import takes directly.
pub const DENSITY_PATTERN: &str = "density_%04d.vdb";

/// What `--format vdb` says when this build has no OpenVDB.
pub const VDB_DISABLED: &str = "the vdb format is not in this build of wisp: rebuild with \
     `cargo build --release -p wisp-cli --features vdb` (needs the Debian packages libopenvdb-dev libboost-dev \
     libtbb-dev libclang-dev; scripts/install-vdb-deps.sh installs them)";

/// Makes the `vdb` encoder with default options (registered as `vdb`).
///
/// # Errors
/// Without the `vdb` feature, always: [`ExportError::InvalidInput`] with
/// [`VDB_DISABLED`]. With it, when particle ids may not fit Houdini's
/// 32-bit signed `id`.
pub fn factory(config: &EncoderConfig) -> Result<Box<dyn FrameEncoder>, ExportError> {
    #[cfg(feature = "vdb")]
    {
        Ok(Box::new(encoder::VdbEncoder::new(
            config,
            VdbOptions::default(),
        )?))
    }
    #[cfg(not(feature = "vdb"))]
    {
        let _ = config;
        Err(ExportError::InvalidInput(VDB_DISABLED.into()))
    }
}

/// Options of the `vdb` encoder.
#[derive(Debug, Clone, PartialEq)]
pub struct VdbOptions {
    /// Write `points_%04d.vdb`. Default true.
    pub points: bool,
    /// Write `density_%04d.vdb`. Default true.
    pub density: bool,
    /// Voxel size of the points grid in metres; `None` (default) lets
    /// OpenVDB pick one for about 8 points per voxel.
    pub points_voxel_size: Option<f64>,
    /// How the density grid is made.
    pub density_options: DensityOptions,
}

impl Default for VdbOptions {
    fn default() -> Self {
        Self {
            points: true,
            density: true,
            points_voxel_size: None,
            density_options: DensityOptions::default(),
        }
    }
}

#[cfg(feature = "vdb")]
pub use encoder::VdbEncoder;

#[cfg(feature = "vdb")]
mod encoder {
    use std::path::{Path, PathBuf};

    use wisp_core::Frame;
    use wisp_vdb_sys as vdb;

    use super::{
        rasterize_density, SequenceVoxelSize, VdbOptions, DENSITY_PATTERN, POINTS_PATTERN,
    };
    use crate::encoder::{Attributes, EncoderConfig, FileInfo, FrameEncoder};
    use crate::manifest::{expand_pattern, FormatEntry};
    use crate::ExportError;

    fn vdb_error(e: vdb::VdbError) -> ExportError {
        match e {
            vdb::VdbError::Io { path, message } => {
                ExportError::io(path, std::io::Error::other(message))
            }
            vdb::VdbError::InvalidInput { path, message } => {
                ExportError::InvalidInput(format!("{}: {message}", path.display()))
            }
            vdb::VdbError::OpenVdb { path, message } => {
                ExportError::malformed(path, format!("OpenVDB: {message}"))
            }
            vdb::VdbError::OutOfMemory { path } => {
                ExportError::malformed(path, "OpenVDB ran out of memory")
            }
        }
    }

    fn file_info(path: PathBuf) -> Result<FileInfo, ExportError> {
        let bytes = std::fs::metadata(&path)
            .map_err(|e| ExportError::io(&path, e))?
            .len();
        Ok(FileInfo {
            path,
            bytes,
            crc32: None,
        })
    }

    fn name_of(pattern: &str, frame: u32) -> Result<String, ExportError> {
        expand_pattern(pattern, frame)
            .ok_or_else(|| ExportError::InvalidInput(format!("bad file pattern {pattern}")))
    }

    /// Writes `points_%04d.vdb` and `density_%04d.vdb` per frame.
    #[derive(Debug)]
    pub struct VdbEncoder {
        attributes: Attributes,
        options: VdbOptions,
        voxel: SequenceVoxelSize,
    }

    impl VdbEncoder {
        /// An encoder writing the attributes `config` selects (`pscale`,
        /// `Cd` and `Alpha` always: point renderers need them; `orient`
        /// with `orientation`).
        ///
        /// # Errors
        /// [`ExportError::InvalidInput`] when ids may reach 2³¹ (Houdini's
        /// `id` is a signed 32-bit int) or an option is out of range.
        pub fn new(config: &EncoderConfig, options: VdbOptions) -> Result<Self, ExportError> {
            if config.attributes.id && config.run.id_limit() > 1 << 31 {
                return Err(ExportError::InvalidInput(format!(
                    "vdb: particle ids reach {}, but the VDB point attribute `id` is a 32-bit \
                     signed int",
                    config.run.id_limit() - 1
                )));
            }
            if let Some(v) = options.density_options.voxel_size {
                if !(v.is_finite() && v > 0.0) {
                    return Err(ExportError::InvalidInput(format!(
                        "vdb: density voxel size must be a positive number of metres, got {v}"
                    )));
                }
            }
            Ok(Self {
                attributes: config.attributes,
                options,
                voxel: SequenceVoxelSize::default(),
            })
        }

        fn write_points(&self, frame: &Frame<'_>, path: &Path) -> Result<(), ExportError> {
            let position: &[[f32; 3]] = bytemuck::cast_slice(frame.position);
            let velocity: &[[f32; 3]] = bytemuck::cast_slice(frame.velocity);
            let color: Vec<[f32; 3]> = frame.color.iter().map(|c| [c.x, c.y, c.z]).collect();
            let alpha: Vec<f32> = frame.color.iter().map(|c| c.w).collect();
            let id: Option<Vec<i32>> = if self.attributes.id {
                Some(
                    frame
                        .id
                        .iter()
                        .map(|&id| {
                            i32::try_from(id).map_err(|_| {
                                ExportError::InvalidInput(format!(
                                    "vdb: particle id {id} does not fit the 32-bit `id` attribute"
                                ))
                            })
                        })
                        .collect::<Result<_, _>>()?,
                )
            } else {
                None
            };
            // Houdini's `orient`: x y z w, identity when the scene has no
            // orientations but the attribute was asked for.
            let orient = self
                .attributes
                .orientation
                .then(|| crate::encoder::orientation_floats(frame));
            let attrs = vdb::PointAttributes {
                position,
                velocity: self.attributes.velocity.then_some(velocity),
                color: Some(&color),
                alpha: Some(&alpha),
                pscale: Some(frame.radius),
                id: id.as_deref(),
                age: self.attributes.age.then_some(frame.age),
                orient: orient.as_deref().map(bytemuck::cast_slice),
            };
            let options = vdb::PointsOptions {
                voxel_size: self.options.points_voxel_size,
                ..Default::default()
            };
            vdb::write_points(path, &attrs, &options).map_err(vdb_error)
        }
    }

    impl FrameEncoder for VdbEncoder {
        fn name(&self) -> &str {
            "vdb"
        }

        fn manifest_entry(&self) -> FormatEntry {
            let mut entry = FormatEntry::new(POINTS_PATTERN);
            entry
                .extra
                .insert("points_grid".into(), vdb::POINTS_GRID.into());
            if self.options.density {
                entry.extra.insert("density".into(), DENSITY_PATTERN.into());
                entry
                    .extra
                    .insert("density_grid".into(), vdb::DENSITY_GRID.into());
            }
            if !self.options.points {
                entry.extra.insert("points_written".into(), false.into());
            }
            entry
        }

        fn encode(&mut self, frame: &Frame<'_>, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
            let mut files = Vec::new();
            if self.options.points {
                let path = dir.join(name_of(POINTS_PATTERN, frame.number)?);
                self.write_points(frame, &path)?;
                files.push(file_info(path)?);
            }
            if self.options.density {
                let dopt = &self.options.density_options;
                let vs = self.voxel.get(frame, dopt);
                let grid = rasterize_density(frame.position, frame.radius, vs, dopt)?;
                let path = dir.join(name_of(DENSITY_PATTERN, frame.number)?);
                let voxels = vdb::DensityVoxels {
                    voxel_size: grid.voxel_size,
                    ijk: &grid.ijk,
                    values: &grid.values,
                };
                vdb::write_density(&path, vdb::DENSITY_GRID, &voxels).map_err(vdb_error)?;
                files.push(file_info(path)?);
            }
            Ok(files)
        }

        fn save_state(&mut self) -> Result<Vec<u8>, ExportError> {
            Ok(self
                .voxel
                .chosen_bits()
                .map_or_else(Vec::new, |b| b.to_le_bytes().to_vec()))
        }

        fn restore_state(&mut self, state: &[u8], dir: &Path) -> Result<Vec<String>, ExportError> {
            let bits = match state.len() {
                0 => None,
                8 => {
                    let mut b = [0u8; 8];
                    b.copy_from_slice(state);
                    Some(u64::from_le_bytes(b))
                }
                _ => {
                    return Err(ExportError::malformed(
                        dir.join(crate::checkpoint::CHECKPOINT_FILE),
                        "vdb state is not a voxel size",
                    ))
                }
            };
            self.voxel.set_chosen_bits(bits);
            Ok(Vec::new())
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn ball(n: usize, radius: f32) -> (Vec<Vec3>, Vec<f32>) {
        // A deterministic Fibonacci-spiral ball: points at varied radii.
        let pos = (0..n)
            .map(|i| {
                let t = (i as f32 + 0.5) / n as f32;
                let phi = i as f32 * 2.399_963;
                let y = 1.0 - 2.0 * t;
                let r = (1.0 - y * y).max(0.0).sqrt();
                let s = 0.4 * ((i * 37 % 101) as f32 / 101.0).cbrt();
                Vec3::new(
                    r * phi.cos() * s + 1.0,
                    y * s + 2.0,
                    r * phi.sin() * s - 0.5,
                )
            })
            .collect();
        (pos, vec![radius; n])
    }

    #[test]
    fn each_particle_contributes_exactly_its_mass() {
        let (pos, rad) = ball(2000, 0.03);
        let opts = DensityOptions {
            mass: 0.5,
            ..Default::default()
        };
        let vs = auto_voxel_size(&pos, &rad, &opts);
        assert!((vs - 0.02).abs() < 1e-9, "median radius / 1.5, got {vs}");
        let g = rasterize_density(&pos, &rad, vs, &opts).unwrap();
        let total = g.total_mass();
        assert!((total - 1000.0).abs() < 1e-3, "total mass {total}");
    }

    #[test]
    fn sub_voxel_particles_keep_their_mass() {
        let pos = vec![Vec3::new(0.013, -0.027, 0.0041), Vec3::new(5.0, 5.0, 5.0)];
        let rad = vec![0.0, 0.0001];
        let g = rasterize_density(&pos, &rad, 0.1, &DensityOptions::default()).unwrap();
        assert!((g.total_mass() - 2.0).abs() < 1e-6, "{}", g.total_mass());
        // At least a 2-voxel-wide footprint, centred on the particle.
        let near: Vec<_> = g.ijk.iter().filter(|c| c[0] < 10).collect();
        assert!(near.len() >= 8, "{}", near.len());
        assert!(near.contains(&&[0, 0, 0]));
    }

    #[test]
    fn splat_is_a_sphere_around_the_particle() {
        let pos = vec![Vec3::new(0.5, 0.5, 0.5)];
        let g = rasterize_density(&pos, &[0.29], 0.05, &DensityOptions::default()).unwrap();
        for (c, &v) in g.ijk.iter().zip(&g.values) {
            let w = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) * 0.05;
            let d = (w - pos[0]).length();
            assert!(d < 0.29 + 1e-6, "voxel {c:?} at {d} m");
            assert!(v > 0.0);
        }
        // Peak at the centre voxel, falling off outwards.
        let at = |c: [i32; 3]| g.ijk.iter().position(|x| *x == c).map(|i| g.values[i]);
        let centre = at([10, 10, 10]).unwrap();
        assert_eq!(centre, g.max_value());
        assert!(at([13, 10, 10]).unwrap() < centre);
        assert!(at([15, 10, 10]).unwrap() < at([13, 10, 10]).unwrap());
        assert_eq!(at([16, 10, 10]), None);
        let (lo, hi) = g.index_bounds().unwrap();
        assert_eq!((lo, hi), ([5, 5, 5], [15, 15, 15]));
    }

    #[test]
    fn output_is_identical_for_any_thread_count() {
        let (pos, rad) = ball(3000, 0.05);
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| rasterize_density(&pos, &rad, 0.02, &DensityOptions::default()))
                .unwrap()
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert_eq!(one, run(7));
        // Sorted, no duplicates.
        let mut keys = one.ijk.clone();
        keys.dedup();
        let mut sorted = keys.clone();
        sorted.sort_by_key(|c| (c[2] >> 3, c[1] >> 3, c[0] >> 3, c[2], c[1], c[0]));
        assert_eq!(keys, sorted);
        assert_eq!(keys.len(), one.ijk.len());
    }

    #[test]
    fn bad_particles_are_errors() {
        let d = DensityOptions::default();
        let e = rasterize_density(&[Vec3::new(f32::NAN, 0.0, 0.0)], &[0.1], 0.1, &d).unwrap_err();
        assert!(e.to_string().contains("particle 0"), "{e}");
        let e = rasterize_density(&[Vec3::ZERO], &[-1.0], 0.1, &d).unwrap_err();
        assert!(e.to_string().contains("radius"), "{e}");
        let e = rasterize_density(&[Vec3::ZERO], &[10.0], 0.01, &d).unwrap_err();
        assert!(e.to_string().contains("larger voxel size"), "{e}");
        assert!(rasterize_density(&[Vec3::ZERO], &[0.1], 0.0, &d).is_err());
        assert!(rasterize_density(&[Vec3::ZERO], &[], 0.1, &d).is_err());
        let g = rasterize_density(&[], &[], 0.1, &d).unwrap();
        assert!(g.ijk.is_empty() && g.index_bounds().is_none());
    }

    #[test]
    fn auto_voxel_size_respects_the_resolution_cap() {
        let pos = vec![Vec3::ZERO, Vec3::new(10.0, 0.0, 0.0)];
        let v = auto_voxel_size(&pos, &[0.001, 0.001], &DensityOptions::default());
        assert!((v - 10.0 / 256.0).abs() < 1e-9, "{v}");
        assert_eq!(
            auto_voxel_size(&[Vec3::ONE], &[0.0], &DensityOptions::default()),
            0.01
        );
    }
}

/// Frames and configurations for the encoders' tests.
#[cfg(test)]
pub(crate) mod test_support {
    use glam::{Vec3, Vec4};
    use wisp_core::Frame;

    use crate::encoder::{Attributes, EncoderConfig, IdEncoding, RunInfo};
    use crate::manifest::Group;
    pub(crate) use crate::state::StateFrame;

    /// Test particles: owned arrays ([`StateFrame`]) lent out as any frame.
    impl StateFrame {
        /// `position` with the given radius and varied, known other attributes.
        pub(crate) fn test_particles(position: Vec<Vec3>, radius: f32) -> Self {
            let n = position.len();
            let f = |i: usize, k: usize| ((i * 31 + k * 17) % 97) as f32 / 97.0;
            Self {
                velocity: (0..n)
                    .map(|i| Vec3::new(f(i, 0) - 0.5, f(i, 1), -f(i, 2)))
                    .collect(),
                color: (0..n)
                    .map(|i| Vec4::new(0.5 + 0.5 * f(i, 3), 0.8, 0.3 + 0.7 * f(i, 4), 1.0))
                    .collect(),
                radius: vec![radius; n],
                id: (0..n as u32).collect(),
                age: (0..n).map(|i| f(i, 5) * 3.0).collect(),
                position,
                ..Self::default()
            }
        }

        /// Borrowed as frame `number` (at 24 fps).
        pub(crate) fn numbered(&self, number: u32) -> Frame<'_> {
            Frame {
                number,
                time: (number - 1) as f32 / 24.0,
                ..self.frame()
            }
        }
    }

    /// `n` points filling a ball (deterministic, roughly uniform).
    pub(crate) fn ball(n: usize, center: Vec3, radius: f32) -> Vec<Vec3> {
        (0..n)
            .map(|i| {
                let t = (i as f32 + 0.5) / n as f32;
                let phi = i as f32 * 2.399_963;
                let y = 1.0 - 2.0 * t;
                let r = (1.0 - y * y).max(0.0).sqrt();
                let s = radius * (((i * 37) % 101) as f32 / 101.0 + 0.005).cbrt();
                center + Vec3::new(r * phi.cos(), y, r * phi.sin()) * s
            })
            .collect()
    }

    pub(crate) fn config(count: u32, frames: u32) -> EncoderConfig {
        EncoderConfig {
            attributes: Attributes::ALL,
            id_encoding: IdEncoding::F32,
            instance: None,
            run: RunInfo {
                scene: "test.json".into(),
                scene_hash: "sha256:00".into(),
                seed: 1,
                fps: 24.0,
                substeps: 1,
                frame_start: 1,
                frame_end: frames,
                groups: vec![Group {
                    name: "smoke".into(),
                    first: 0,
                    count,
                }],
                wisp_version: "0.1.0".into(),
                target_bounds: None,
                floor: None,
            },
        }
    }

    /// A path that cannot be created even by root: under a regular file.
    pub(crate) fn unwritable_dir(tmp: &std::path::Path) -> std::path::PathBuf {
        let file = tmp.join("plain_file");
        std::fs::write(&file, b"x").ok();
        file.join("cache")
    }

    #[cfg(feature = "vdb")]
    pub(crate) use wisp_vdb_sys::testing::pyopenvdb;
}

#[cfg(all(test, not(feature = "vdb")))]
mod disabled_tests {
    #![allow(clippy::unwrap_used)]
    use super::test_support::config;

    #[test]
    fn vdb_without_the_feature_says_how_to_enable_it() {
        let registry = crate::EncoderRegistry::builtin();
        let err = registry.create("vdb", &config(10, 1)).err().unwrap();
        let msg = err.to_string();
        assert!(msg.contains("--features vdb"), "{msg}");
        assert!(msg.contains("libopenvdb-dev"), "{msg}");
    }
}

#[cfg(all(test, feature = "vdb"))]
mod encoder_tests {
    #![allow(clippy::unwrap_used)]
    use glam::Vec3;
    use std::path::Path;

    use super::test_support::{ball, config, pyopenvdb, unwritable_dir, StateFrame};
    use super::*;
    use crate::EncoderRegistry;

    #[test]
    fn points_read_back_with_every_attribute() {
        let dir = tempfile::tempdir().unwrap();
        let p = StateFrame::test_particles(ball(2000, Vec3::new(1.0, 2.0, -0.5), 0.4), 0.03);
        let mut enc = EncoderRegistry::builtin()
            .create("vdb", &config(2000, 1))
            .unwrap();
        let files = enc.encode(&p.numbered(1), dir.path()).unwrap();
        let names: Vec<_> = files
            .iter()
            .map(|f| f.path.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["points_0001.vdb", "density_0001.vdb"]);
        assert!(files.iter().all(|f| f.bytes > 100));

        let back =
            wisp_vdb_sys::read_points(&dir.path().join("points_0001.vdb"), Some("points")).unwrap();
        assert_eq!(back.len(), 2000);
        let ids = back.id.as_ref().unwrap();
        let mut max_err = 0.0f32;
        for (k, &id) in ids.iter().enumerate() {
            let i = id as usize;
            max_err = max_err.max(
                (Vec3::from(back.position[k]) - p.position[i])
                    .abs()
                    .max_element(),
            );
            assert_eq!(back.velocity.as_ref().unwrap()[k], p.velocity[i].to_array());
            let c = p.color[i];
            assert_eq!(back.color.as_ref().unwrap()[k], [c.x, c.y, c.z]);
            assert_eq!(back.alpha.as_ref().unwrap()[k], c.w);
            assert_eq!(back.pscale.as_ref().unwrap()[k], p.radius[i]);
            assert_eq!(back.age.as_ref().unwrap()[k], p.age[i]);
        }
        let mut sorted = ids.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..2000).collect::<Vec<i32>>());
        assert!(max_err < 1e-6, "position error {max_err}");
    }

    /// Unit quaternions of every sign and axis (real part anywhere), one per particle.
    fn spun(n: usize) -> Vec<glam::Quat> {
        (0..n)
            .map(|i| {
                let axis = Vec3::new(i as f32 - 7.0, (i % 5) as f32 - 2.0, 1.5).normalize();
                glam::Quat::from_axis_angle(axis, i as f32 * 0.37 - 3.0)
            })
            .collect()
    }

    #[test]
    fn orient_reads_back_as_the_frames_quaternions() {
        let dir = tempfile::tempdir().unwrap();
        let n = 1500;
        let mut p = StateFrame::test_particles(ball(n, Vec3::new(-1.0, 0.5, 2.0), 0.4), 0.03);
        p.orientation = spun(n);
        let mut enc = EncoderRegistry::builtin()
            .create("vdb", &config(n as u32, 2))
            .unwrap();
        enc.encode(&p.numbered(1), dir.path()).unwrap();
        // A frame without orientations (a scene without spin) gets identities.
        let still = StateFrame::test_particles(p.position.clone(), 0.03);
        enc.encode(&still.numbered(2), dir.path()).unwrap();

        let path = dir.path().join("points_0001.vdb");
        let back = wisp_vdb_sys::read_points(&path, Some("points")).unwrap();
        let (ids, orient) = (back.id.unwrap(), back.orient.unwrap());
        assert_eq!(orient.len(), n);
        for (k, &id) in ids.iter().enumerate() {
            // Bit for bit, in Houdini's x y z w order.
            assert_eq!(orient[k], p.orientation[id as usize].to_array(), "id {id}");
        }
        // The attribute is OpenVDB's Quat<float> ("quats", no codec): what
        // Houdini's VDB conversion turns into its quaternion `orient`.
        let bytes = std::fs::read(&path).unwrap();
        let has = |s: &[u8]| bytes.windows(s.len()).any(|w| w == s);
        assert!(has(b"orient") && has(b"quats"));
        let back = wisp_vdb_sys::read_points(&dir.path().join("points_0002.vdb"), None).unwrap();
        assert!(back
            .orient
            .unwrap()
            .iter()
            .all(|q| *q == [0.0, 0.0, 0.0, 1.0]));
    }

    #[test]
    fn no_orient_without_the_attribute() {
        let dir = tempfile::tempdir().unwrap();
        let mut p = StateFrame::test_particles(ball(50, Vec3::ZERO, 0.3), 0.02);
        p.orientation = spun(50);
        let mut c = config(50, 1);
        c.attributes.orientation = false;
        let mut enc = EncoderRegistry::builtin().create("vdb", &c).unwrap();
        enc.encode(&p.numbered(1), dir.path()).unwrap();
        let back = wisp_vdb_sys::read_points(&dir.path().join("points_0001.vdb"), None).unwrap();
        assert!(back.orient.is_none() && back.age.is_some());
    }

    /// Prints a line per density file: grid names, grid type and class,
    /// active voxel count, total value, active voxel bounds and voxel size.
    const DENSITY_SUMMARY_PY: &str = r#"
import sys, pyopenvdb as vdb
for path in sys.argv[1:]:
    names = [g.name for g in vdb.readAllGridMetadata(path)]
    g = vdb.read(path, "density")
    total = sum(v.value * v.count for v in g.citerOnValues())
    lo, hi = g.evalActiveVoxelBoundingBox()
    print(",".join(names), type(g).__name__, g.gridClass.replace(" ", "_"), g.activeVoxelCount(),
          repr(total), *lo, *hi, repr(g.transform.voxelSize()[0]))
"#;

    /// Two frames of `n` particles around `center` written into `dir` by one
    /// encoder: a ball, then the same ball spread 1.7 times wider.
    fn encode_ball_then_spread(dir: &Path, n: usize, center: Vec3) -> (StateFrame, StateFrame) {
        let p = StateFrame::test_particles(ball(n, center, 0.5), 0.04);
        let mut enc = EncoderRegistry::builtin()
            .create("vdb", &config(n as u32, 2))
            .unwrap();
        enc.encode(&p.numbered(1), dir).unwrap();
        // Frame 2: the cloud has spread; the voxel size must stay the same.
        let spread = StateFrame::test_particles(
            p.position
                .iter()
                .map(|&x| center + (x - center) * 1.7)
                .collect(),
            0.04,
        );
        enc.encode(&spread.numbered(2), dir).unwrap();
        (p, spread)
    }

    /// One line `f` of [`DENSITY_SUMMARY_PY`] (all of it in `out`) for `frame`
    /// of `n` particles: only a fog-volume float density grid, the voxel size
    /// `vs0` of the first frame, the mass of `n` particles.
    fn assert_density_summary(f: &[&str], frame: &StateFrame, n: usize, vs0: f64, out: &str) {
        assert_eq!(f[0], "density", "only the density grid: {out}");
        assert_eq!(f[1], "FloatGrid");
        assert_eq!(f[2], "fog_volume");
        let vs: f64 = f[11].parse().unwrap();
        assert_eq!(vs, vs0, "one voxel size for the sequence");
        assert!(
            (vs - 0.04 / MIN_SUPPORT_VOXELS).abs() < 1e-6,
            "auto voxel size {vs}"
        );
        let total: f64 = f[4].parse().unwrap();
        let mass = total * vs.powi(3);
        // Each splat is normalised on the lattice: only f32 rounding of
        // the stored voxels separates the total from the count.
        assert!(
            ((mass - n as f64) / n as f64).abs() < 1e-5,
            "mass {mass} for {n} particles"
        );
        assert_active_bounds_fit(f, frame, vs);
    }

    /// The active voxel bounds of line `f` (voxel size `vs`) hold every
    /// particle of `frame` and reach at most a splat radius and a voxel beyond.
    fn assert_active_bounds_fit(f: &[&str], frame: &StateFrame, vs: f64) {
        let lo: Vec<f64> = f[5..8]
            .iter()
            .map(|s| s.parse::<f64>().unwrap() * vs)
            .collect();
        let hi: Vec<f64> = f[8..11]
            .iter()
            .map(|s| s.parse::<f64>().unwrap() * vs)
            .collect();
        let (plo, phi) = frame
            .position
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        for a in 0..3 {
            let (pl, ph) = (f64::from(plo[a]), f64::from(phi[a]));
            assert!(
                lo[a] <= pl && hi[a] >= ph,
                "axis {a}: voxels {lo:?}..{hi:?} vs particles {plo}..{phi}"
            );
            // ... and not much more: at most the splat radius plus a voxel.
            assert!(
                lo[a] >= pl - 0.04 - vs && hi[a] <= ph + 0.04 + vs,
                "axis {a}: too wide"
            );
        }
    }

    #[test]
    fn density_total_and_bounds_in_pyopenvdb() {
        let dir = tempfile::tempdir().unwrap();
        let n = 3000;
        let (p, spread) = encode_ball_then_spread(dir.path(), n, Vec3::new(-0.3, 1.2, 0.4));
        let d1 = dir.path().join("density_0001.vdb");
        let d2 = dir.path().join("density_0002.vdb");
        let out = pyopenvdb(DENSITY_SUMMARY_PY, &[&d1, &d2]);
        let lines: Vec<Vec<&str>> = out
            .lines()
            .map(|l| l.split_whitespace().collect())
            .collect();
        assert_eq!(lines.len(), 2, "{out}");
        let vs0: f64 = lines[0][11].parse().unwrap();
        for (f, frame) in lines.iter().zip([&p, &spread]) {
            assert_density_summary(f, frame, n, vs0, &out);
        }
    }

    #[test]
    fn vdb_files_are_deterministic() {
        let p = StateFrame::test_particles(ball(1500, Vec3::ZERO, 0.3), 0.02);
        let write = || {
            let dir = tempfile::tempdir().unwrap();
            let mut enc = EncoderRegistry::builtin()
                .create("vdb", &config(1500, 1))
                .unwrap();
            enc.encode(&p.numbered(1), dir.path()).unwrap();
            let pts = std::fs::read(dir.path().join("points_0001.vdb")).unwrap();
            let den = std::fs::read(dir.path().join("density_0001.vdb")).unwrap();
            (pts, den)
        };
        assert!(write() == write());
    }

    #[test]
    fn unwritable_folder_is_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = unwritable_dir(tmp.path());
        let p = StateFrame::test_particles(ball(10, Vec3::ZERO, 0.3), 0.02);
        let mut enc = EncoderRegistry::builtin()
            .create("vdb", &config(10, 1))
            .unwrap();
        let err = enc.encode(&p.numbered(1), &dir).unwrap_err();
        assert!(
            matches!(err, crate::ExportError::File(crate::IoError::Io { .. })),
            "{err}"
        );
        assert!(err.to_string().contains("plain_file"), "{err}");
    }

    #[test]
    fn ids_beyond_i32_are_refused_up_front() {
        let mut c = config(10, 1);
        c.run.groups[0].first = u32::MAX - 20;
        let err = EncoderRegistry::builtin().create("vdb", &c).err().unwrap();
        assert!(err.to_string().contains("32-bit"), "{err}");
    }
}

/// The encoders through the real [`crate::CacheWriter`]: names, patterns and
/// manifest entries are accepted and every announced file is there.
#[cfg(test)]
mod cache_tests {
    #![allow(clippy::unwrap_used)]
    use glam::Vec3;
    use wisp_core::FrameSink;

    use super::test_support::{ball, config, StateFrame};
    use crate::manifest::expand_pattern;
    use crate::{read_manifest, Attributes, CacheWriter};

    #[test]
    fn pov_pc2_and_vdb_in_a_cache() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("cache");
        let mut formats = vec!["glb", "pc2", "pov", "pov-blob", "pov-smoke"];
        if cfg!(feature = "vdb") {
            formats.push("vdb");
        }
        let run = config(200, 3).run;
        let mut sink = CacheWriter::new(&dir, &formats, Attributes::ALL, run).unwrap();
        for n in 1..=3u32 {
            let p = StateFrame::test_particles(
                ball(200, Vec3::new(0.0, n as f32 * 0.1, 0.0), 0.3),
                0.03,
            );
            sink.write_frame(&p.numbered(n)).unwrap();
        }
        sink.finish().unwrap();
        let m = read_manifest(&dir).unwrap();
        for name in &formats {
            let entry = &m.formats[*name];
            for n in 1..=3 {
                let file = expand_pattern(&entry.pattern, n).unwrap();
                let exists = dir.join(&file).is_file();
                // pc2 is one file, named after the first frame.
                assert_eq!(exists, *name != "pc2" || n == 1, "{name}: {file}");
            }
        }
        let smoke = &m.formats["pov-smoke"];
        assert_eq!(smoke.extra["df3"], "pov_smoke_%04d.df3");
        for f in [
            "pov_smoke_0003.df3",
            "pov_sequence.ini",
            "pov_blob_sequence.pov",
        ] {
            assert!(dir.join(f).is_file(), "{f}");
        }
        if cfg!(feature = "vdb") {
            assert_eq!(m.formats["vdb"].extra["density"], "density_%04d.vdb");
            assert!(dir.join("density_0003.vdb").is_file());
        }
    }
}
