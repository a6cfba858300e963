//! POV-Ray 3.7 scenes: per frame a `.pov` (camera framing the frame, lights)
//! and an `.inc` holding the particles, plus one `.pov`/`.ini` pair at the
//! end that renders the whole sequence.
//!
//! Three styles, each its own format name so they can be written side by side:
//!
//! | format      | files per frame                         | particles as                          |
//! |-------------|-----------------------------------------|---------------------------------------|
//! | `pov`       | `pov_0001.pov`, `pov_0001.inc`          | spheres, colour and radius per particle |
//! | `pov-blob`  | `pov_blob_0001.pov`, `.inc`             | one `blob`, components merge smoothly |
//! | `pov-smoke` | `pov_smoke_0001.pov`, `.inc`, `.df3`    | `media` in a box, 16-bit density file |
//!
//! and once, at the end: `<prefix>_view.inc` (the one camera and the lights
//! every frame's `.pov` includes: framing the run's keyframe targets, else
//! everything drawn), `<prefix>_sequence.pov` and `<prefix>_sequence.ini`.
//! The camera's `right` follows `image_width / image_height`, so any
//! picture size renders unstretched. [`shot`] writes the scenes
//! `wisp render` renders (any cache, a chosen camera and look). POV-Ray (Debian's `povray.conf`) reads files only
//! from the current folder and a few others, so render from inside the cache
//! folder: `cd CACHE && povray pov_sequence.ini`.
//!
//! POV-Ray is left-handed; wisp is right-handed, +Y up. Writing `z` negated
//! keeps the picture unmirrored: the camera looks from +Z toward −Z in wisp
//! space, as glTF's default front view.

use std::fmt::Write as _;
use std::path::Path;

use glam::{Vec3, Vec4};
use wisp_core::Frame;

use crate::encoder::{write_file, EncoderConfig, FileInfo, FrameEncoder};
use crate::manifest::FormatEntry;
pub mod camera;
pub mod shot;

pub use camera::Camera;

use crate::vdb::{rasterize_density, DensityOptions, SequenceVoxelSize, SparseDensity};
use crate::ExportError;

/// How particles appear in POV-Ray.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PovStyle {
    /// One sphere per particle (format `pov`).
    Spheres,
    /// One `blob` whose components are the particles (format `pov-blob`).
    Blobs,
    /// Participating media from a 16-bit `.df3` density (format `pov-smoke`).
    Smoke,
}

impl PovStyle {
    /// The format name (`pov`, `pov-blob`, `pov-smoke`).
    pub fn format_name(self) -> &'static str {
        match self {
            PovStyle::Spheres => "pov",
            PovStyle::Blobs => "pov-blob",
            PovStyle::Smoke => "pov-smoke",
        }
    }

    /// File name prefix (`pov`, `pov_blob`, `pov_smoke`).
    pub fn prefix(self) -> &'static str {
        match self {
            PovStyle::Spheres => "pov",
            PovStyle::Blobs => "pov_blob",
            PovStyle::Smoke => "pov_smoke",
        }
    }
}

/// Options of the POV-Ray encoders.
#[derive(Debug, Clone, PartialEq)]
pub struct PovOptions {
    /// Spheres, blob or smoke. Default spheres.
    pub style: PovStyle,
    /// Image width in pixels written to the `.ini`. Default 640.
    pub width: u32,
    /// Image height in pixels written to the `.ini`. Default 480.
    pub height: u32,
    /// Horizontal field of view, degrees. Default 40.
    pub fov_degrees: f64,
    /// Background colour, linear RGB. Default a near-black blue-grey.
    pub background: [f32; 3],
    /// Blob threshold (0–1 exclusive); each component's radius is set so an
    /// isolated particle's surface lies at its radius. Default 0.5.
    pub blob_threshold: f64,
    /// How smoke density is made from the particles (as for VDB density).
    pub density: DensityOptions,
    /// Smoke extinction coefficient (1/m) per unit of density (mass/m³).
    /// Default `None`: chosen on the first non-empty frame so that the mean
    /// density gives an optical depth of 2 across the smoke's longest side,
    /// then kept for the whole sequence (smoke does not flicker).
    pub smoke_extinction: Option<f64>,
    /// `samples` of the smoke media. Default 40.
    pub smoke_samples: u32,
}

impl Default for PovOptions {
    fn default() -> Self {
        Self {
            style: PovStyle::Spheres,
            width: 640,
            height: 480,
            fov_degrees: 40.0,
            background: [0.02, 0.02, 0.03],
            blob_threshold: 0.5,
            density: DensityOptions::default(),
            smoke_extinction: None,
            smoke_samples: 40,
        }
    }
}

/// A box, min and max corners, wisp space.
type Aabb = (Vec3, Vec3);

/// Largest `.df3` written: 512³ voxels (256 MiB at 16 bits).
const MAX_DF3_VOXELS: u64 = 512 * 512 * 512;

/// A right-handed wisp point in POV-Ray's left-handed frame.
pub(crate) fn pov(p: Vec3) -> String {
    format!("<{}, {}, {}>", p.x, p.y, -p.z)
}

/// Version, gamma, background and the particles' finish: the part of a
/// scene that does not depend on the view. The camera and lights come from
/// the `<prefix>_view.inc` written at the end ([`view_text`]), so every
/// frame of a sequence is seen by one camera.
fn scene_header(o: &PovOptions, comment: &str) -> String {
    let [br, bg, bb] = o.background;
    format!(
        "// {comment}\n\
         // Written by wisp. Render from inside the cache folder (POV-Ray reads\n\
         // files only from the current folder), e.g.\n\
         //   povray +I<this file> +O<image>.png +W{w} +H{h} -D +FN\n\
         #version 3.7;\n\
         global_settings {{ assumed_gamma 1.0 }}\n\
         background {{ rgb <{br}, {bg}, {bb}> }}\n\
         #declare Wisp_Finish = finish {{ ambient 0.12 diffuse 0.8 specular 0.2 }};\n",
        w = o.width,
        h = o.height,
    )
}

/// A POV-Ray camera block for `cam`. `right` follows the picture's aspect
/// (`image_width / image_height`), so any `+W`/`+H` renders unstretched.
pub fn camera_block(cam: &Camera) -> String {
    format!(
        "camera {{\n  perspective\n  location {eye}\n  look_at {at}\n  \
         right x * image_width / image_height\n  up y\n  angle {fov}\n}}\n",
        eye = pov(cam.eye),
        at = pov(cam.look_at),
        fov = cam.fov_degrees,
    )
}

/// Camera and lights: a key light from above left and a shadowless fill,
/// placed around the box `lo..hi` (wisp space).
fn view_text(cam: &Camera, lo: Vec3, hi: Vec3) -> String {
    let c = (lo + hi) * 0.5;
    let r = ((hi - lo).length() * 0.5).max(1e-3);
    let key = c + Vec3::new(-3.0, 5.0, 4.0) * r * 2.0;
    let fill = c + Vec3::new(4.0, 1.5, 3.0) * r * 2.0;
    format!(
        "{camera}light_source {{ {key} color rgb <1, 0.97, 0.92> }}\n\
         light_source {{ {fill} color rgb <0.3, 0.32, 0.38> shadowless }}\n",
        camera = camera_block(cam),
        key = pov(key),
        fill = pov(fill),
    )
}

/// What the `.pov` files append after the header to show the frame.
pub(crate) const PLACE_OBJECT: &str = "#if (Wisp_Count > 0)\n  object { Wisp_Particles }\n#end\n";

pub(crate) fn rgbt(c: Vec4) -> String {
    let t = (1.0 - c.w).clamp(0.0, 1.0);
    format!(
        "<{}, {}, {}, {}>",
        c.x.max(0.0),
        c.y.max(0.0),
        c.z.max(0.0),
        t
    )
}

/// A frame's box around its particles' spheres; `None` when it draws nothing.
fn sphere_bounds(frame: &Frame<'_>) -> Option<Aabb> {
    let mut lo = Vec3::INFINITY;
    let mut hi = Vec3::NEG_INFINITY;
    for (&p, &r) in frame.position.iter().zip(frame.radius) {
        if r > 0.0 {
            lo = lo.min(p - Vec3::splat(r));
            hi = hi.max(p + Vec3::splat(r));
        }
    }
    (lo.x <= hi.x).then_some((lo, hi))
}

/// Voxels along the longest side of a frame's smoke box at most (a .df3 of
/// 256³ u16 voxels is 32 MiB).
pub(crate) const DF3_MAX_RESOLUTION: f64 = 256.0;

/// The smoke box of a grid (wisp space, voxel faces), `None` when empty.
pub(crate) fn grid_box(g: &SparseDensity) -> Option<(Vec3, Vec3, [i32; 3], [i32; 3])> {
    let (lo, hi) = g.index_bounds()?;
    let vs = g.voxel_size;
    let corner = |c: [i32; 3], off: f64| {
        Vec3::new(
            ((f64::from(c[0]) + off) * vs) as f32,
            ((f64::from(c[1]) + off) * vs) as f32,
            ((f64::from(c[2]) + off) * vs) as f32,
        )
    };
    Some((corner(lo, -0.5), corner(hi, 0.5), lo, hi))
}

/// The `.df3` bytes of `g` over index box `lo..=hi`: big-endian u16 sizes,
/// then big-endian u16 voxels scaled so `max` is 65535, x fastest, then y,
/// then z. The z layers are reversed: POV-Ray's z is wisp's −z.
pub(crate) fn df3_bytes(
    g: &SparseDensity,
    lo: [i32; 3],
    hi: [i32; 3],
    max: f32,
) -> Result<Vec<u8>, ExportError> {
    let n: [u64; 3] = std::array::from_fn(|a| (i64::from(hi[a]) - i64::from(lo[a]) + 1) as u64);
    let total = n[0] * n[1] * n[2];
    if n.iter().any(|&d| d > u64::from(u16::MAX)) || total > MAX_DF3_VOXELS {
        return Err(ExportError::InvalidInput(format!(
            "pov-smoke: the density grid is {}×{}×{} voxels, more than a .df3 may hold here \
             ({MAX_DF3_VOXELS} voxels); use a larger voxel size",
            n[0], n[1], n[2]
        )));
    }
    let mut dense = vec![0u16; total as usize];
    let scale = if max > 0.0 {
        65535.0 / f64::from(max)
    } else {
        0.0
    };
    for (c, &v) in g.ijk.iter().zip(&g.values) {
        let x = (c[0] - lo[0]) as u64;
        let y = (c[1] - lo[1]) as u64;
        let z = (hi[2] - c[2]) as u64;
        let q = (f64::from(v) * scale).round().clamp(0.0, 65535.0) as u16;
        dense[((z * n[1] + y) * n[0] + x) as usize] = q;
    }
    let mut out = Vec::with_capacity(6 + 2 * dense.len());
    for d in n {
        out.extend_from_slice(&(d as u16).to_be_bytes());
    }
    for v in dense {
        out.extend_from_slice(&v.to_be_bytes());
    }
    Ok(out)
}

/// Writes POV-Ray scenes for every frame and the sequence files at the end.
#[derive(Debug)]
pub struct PovEncoder {
    options: PovOptions,
    voxel: SequenceVoxelSize,
    extinction: Option<f64>,
    /// Box around everything drawn so far (for the sequence camera).
    bounds: Option<Aabb>,
    first_frame: Option<u32>,
    last_frame: Option<u32>,
    fallback_frames: (u32, u32),
    /// The run's keyframe targets (what the camera frames), if it has any.
    targets: Option<Aabb>,
}

impl PovEncoder {
    /// An encoder of `options.style`.
    ///
    /// # Errors
    /// [`ExportError::InvalidInput`] for a zero image size, a field of view
    /// outside (0°, 180°), a blob threshold outside (0, 1) or a non-positive
    /// smoke extinction.
    pub fn new(config: &EncoderConfig, options: PovOptions) -> Result<Self, ExportError> {
        let bad = |m: String| {
            Err(ExportError::InvalidInput(format!(
                "{}: {m}",
                options.style.format_name()
            )))
        };
        if options.width == 0 || options.height == 0 {
            return bad(format!(
                "image size {}×{} must be positive",
                options.width, options.height
            ));
        }
        if !(options.fov_degrees > 0.0 && options.fov_degrees < 180.0) {
            return bad(format!(
                "field of view {}° must be between 0 and 180",
                options.fov_degrees
            ));
        }
        if !(options.blob_threshold > 0.0 && options.blob_threshold < 1.0) {
            return bad(format!(
                "blob threshold {} must be between 0 and 1",
                options.blob_threshold
            ));
        }
        if let Some(e) = options
            .smoke_extinction
            .filter(|e| !(e.is_finite() && *e > 0.0))
        {
            return bad(format!("smoke extinction {e} must be positive"));
        }
        Ok(Self {
            extinction: options.smoke_extinction,
            options,
            voxel: SequenceVoxelSize::default(),
            bounds: None,
            first_frame: None,
            last_frame: None,
            fallback_frames: (config.run.frame_start, config.run.frame_end),
            targets: config
                .run
                .target_bounds
                .map(|b| (Vec3::from(b.min), Vec3::from(b.max))),
        })
    }

    fn file_name(&self, frame: u32, ext: &str) -> String {
        format!("{}_{frame:04}.{ext}", self.options.style.prefix())
    }

    fn particles_inc(&self, frame: &Frame<'_>, out: &mut String) {
        let blob = self.options.style == PovStyle::Blobs;
        // Blob field: s (1 - (d/R)²)²; with strength 1 the surface of a lone
        // component is at d = R sqrt(1 - sqrt(threshold)).
        let grow = 1.0 / (1.0 - self.options.blob_threshold.sqrt()).sqrt();
        let drawn = frame.radius.iter().filter(|&&r| r > 0.0).count();
        let _ = writeln!(out, "#declare Wisp_Count = {drawn};");
        if drawn == 0 {
            return;
        }
        if blob {
            let _ = writeln!(
                out,
                "#declare Wisp_Particles = blob {{\n  threshold {}",
                self.options.blob_threshold
            );
        } else {
            out.push_str("#declare Wisp_Particles = union {\n");
        }
        for ((&p, &r), &c) in frame.position.iter().zip(frame.radius).zip(frame.color) {
            if r <= 0.0 {
                continue;
            }
            if blob {
                let _ = writeln!(
                    out,
                    "  sphere {{ {}, {}, 1 texture {{ pigment {{ rgbt {} }} finish {{ Wisp_Finish }} }} }}",
                    pov(p),
                    (f64::from(r) * grow) as f32,
                    rgbt(c)
                );
            } else {
                let _ = writeln!(
                    out,
                    "  sphere {{ {}, {} texture {{ pigment {{ rgbt {} }} finish {{ Wisp_Finish }} }} }}",
                    pov(p),
                    r,
                    rgbt(c)
                );
            }
        }
        out.push_str("}\n");
    }

    /// The smoke `.inc` and `.df3` of a frame, and the box it fills.
    fn smoke(
        &mut self,
        frame: &Frame<'_>,
        df3_name: &str,
        out: &mut String,
    ) -> Result<(Vec<u8>, Option<Aabb>), ExportError> {
        let dopt = &self.options.density;
        // The sequence's voxel size, coarsened for frames whose particles have
        // spread too far for a .df3 at that resolution (smoke drifting apart);
        // density is per m³, so frames of either size share one extinction.
        let (lo_p, hi_p) = frame
            .position
            .iter()
            .filter(|p| p.is_finite())
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| {
                (lo.min(p), hi.max(p))
            });
        let extent = f64::from((hi_p - lo_p).max_element());
        let mut vs = self.voxel.get(frame, dopt);
        if extent.is_finite() && extent / vs > DF3_MAX_RESOLUTION {
            vs = extent / DF3_MAX_RESOLUTION;
        }
        let grid = rasterize_density(frame.position, frame.radius, vs, dopt)?;
        let Some((blo, bhi, lo, hi)) = grid_box(&grid) else {
            let _ = writeln!(out, "#declare Wisp_Count = 0;");
            // A 1×1×1 empty density keeps one .df3 per frame.
            return Ok((vec![0, 1, 0, 1, 0, 1, 0, 0], None));
        };
        let max = grid.max_value();
        let size = bhi - blo;
        let extinction = *self.extinction.get_or_insert_with(|| {
            let mean =
                grid.values.iter().map(|&v| f64::from(v)).sum::<f64>() / grid.values.len() as f64;
            2.0 / (mean * f64::from(size.max_element())).max(f64::MIN_POSITIVE)
        });
        let df3 = df3_bytes(&grid, lo, hi, max)?;
        let n = frame.len().max(1) as f32;
        let mean_color = frame.color.iter().fold(Vec4::ZERO, |a, &c| a + c) / n;
        let albedo = mean_color.truncate().clamp(Vec3::ZERO, Vec3::ONE);
        let absorb = Vec3::ONE - albedo;
        // The .df3 holds density / max; the colour map scales it back and to
        // an extinction coefficient, so every frame shares one physical scale.
        let k = f64::from(max) * extinction;
        let pov_min = Vec3::new(blo.x, blo.y, -bhi.z);
        let _ = write!(
            out,
            "#declare Wisp_Count = {count};\n\
             // peak density {max} (mass/m^3), extinction {extinction} 1/m per unit density\n\
             #declare Wisp_Particles = box {{\n  <0, 0, 0>, <1, 1, 1>\n  \
             texture {{ pigment {{ rgbt 1 }} }}\n  hollow\n  interior {{\n    media {{\n      \
             method 3\n      samples {samples}\n      intervals 1\n      \
             scattering {{ 1, <{ar}, {ag}, {ab}> }}\n      absorption <{xr}, {xg}, {xb}>\n      \
             density {{\n        density_file df3 \"{df3_name}\" interpolate 1\n        \
             color_map {{ [0 rgb 0] [1 rgb {k}] }}\n      }}\n    }}\n  }}\n  \
             scale <{sx}, {sy}, {sz}>\n  translate <{tx}, {ty}, {tz}>\n}}\n",
            count = grid.values.len(),
            samples = self.options.smoke_samples.max(1),
            ar = albedo.x,
            ag = albedo.y,
            ab = albedo.z,
            xr = absorb.x,
            xg = absorb.y,
            xb = absorb.z,
            sx = size.x,
            sy = size.y,
            sz = size.z,
            tx = pov_min.x,
            ty = pov_min.y,
            tz = pov_min.z,
        );
        Ok((df3, Some((blo, bhi))))
    }
}

impl FrameEncoder for PovEncoder {
    fn name(&self) -> &str {
        self.options.style.format_name()
    }

    fn manifest_entry(&self) -> FormatEntry {
        let p = self.options.style.prefix();
        let mut e = FormatEntry::new(format!("{p}_%04d.pov"));
        e.extra
            .insert("include".into(), format!("{p}_%04d.inc").into());
        if self.options.style == PovStyle::Smoke {
            e.extra.insert("df3".into(), format!("{p}_%04d.df3").into());
        }
        e.extra
            .insert("sequence".into(), format!("{p}_sequence.pov").into());
        e.extra
            .insert("view".into(), format!("{p}_view.inc").into());
        e.extra
            .insert("ini".into(), format!("{p}_sequence.ini").into());
        e
    }

    fn encode(&mut self, frame: &Frame<'_>, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        if let Some(i) = frame.position.iter().position(|p| !p.is_finite()) {
            return Err(ExportError::InvalidInput(format!(
                "{}: frame {}: particle {i} has a non-finite position",
                self.options.style.format_name(),
                frame.number
            )));
        }
        let inc_name = self.file_name(frame.number, "inc");
        let mut inc = format!(
            "// wisp frame {}, t = {} s, {} particles ({})\n",
            frame.number,
            frame.time,
            frame.len(),
            self.options.style.format_name()
        );
        let mut files = Vec::new();
        let bounds = if self.options.style == PovStyle::Smoke {
            let df3_name = self.file_name(frame.number, "df3");
            let (df3, b) = self.smoke(frame, &df3_name, &mut inc)?;
            files.push(write_file(dir, &df3_name, &df3)?);
            b
        } else {
            self.particles_inc(frame, &mut inc);
            sphere_bounds(frame)
        };
        files.insert(0, write_file(dir, &inc_name, inc.as_bytes())?);

        if let Some((lo, hi)) = bounds {
            self.bounds = Some(match self.bounds {
                Some((a, b)) => (a.min(lo), b.max(hi)),
                None => (lo, hi),
            });
        }
        let mut scene = scene_header(&self.options, &format!("wisp frame {}", frame.number));
        let view = format!("{}_view.inc", self.options.style.prefix());
        let _ = writeln!(scene, "#include \"{view}\"\n#include \"{inc_name}\"");
        scene.push_str(PLACE_OBJECT);
        files.insert(
            0,
            write_file(dir, &self.file_name(frame.number, "pov"), scene.as_bytes())?,
        );

        self.first_frame.get_or_insert(frame.number);
        self.last_frame = Some(frame.number);
        Ok(files)
    }

    fn save_state(&mut self) -> Result<Vec<u8>, ExportError> {
        let bounds = self
            .bounds
            .map(|(lo, hi)| [lo.x, lo.y, lo.z, hi.x, hi.y, hi.z].map(f32::to_bits));
        let state = (
            self.voxel.chosen_bits(),
            self.extinction.map(f64::to_bits),
            bounds,
            self.first_frame,
            self.last_frame,
        );
        postcard::to_stdvec(&state)
            .map_err(|e| ExportError::WriterStopped(format!("pov state: {e}")))
    }

    fn restore_state(&mut self, state: &[u8], dir: &Path) -> Result<Vec<String>, ExportError> {
        type State = (
            Option<u64>,
            Option<u64>,
            Option<[u32; 6]>,
            Option<u32>,
            Option<u32>,
        );
        let (voxel, extinction, bounds, first, last): State =
            postcard::from_bytes(state).map_err(|e| {
                ExportError::malformed(
                    dir.join(crate::checkpoint::CHECKPOINT_FILE),
                    format!("pov state: {e}"),
                )
            })?;
        self.voxel.set_chosen_bits(voxel);
        self.extinction = extinction.map(f64::from_bits);
        self.bounds = bounds.map(|b| {
            let f = b.map(f32::from_bits);
            (Vec3::new(f[0], f[1], f[2]), Vec3::new(f[3], f[4], f[5]))
        });
        self.first_frame = first;
        self.last_frame = last;
        Ok(Vec::new())
    }

    fn finish(&mut self, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        let p = self.options.style.prefix();
        let first = self.first_frame.unwrap_or(self.fallback_frames.0);
        let last = self.last_frame.unwrap_or(self.fallback_frames.1);
        // One camera for every frame: framing the keyframes' targets when
        // the run has any, else everything drawn.
        let (lo, hi) = self
            .targets
            .or(self.bounds)
            .unwrap_or((Vec3::splat(-1.0), Vec3::ONE));
        let aspect = f64::from(self.options.width) / f64::from(self.options.height);
        let cam = Camera::framing(lo, hi, self.options.fov_degrees, aspect);
        let (all_lo, all_hi) = self.bounds.unwrap_or((lo, hi));
        let view = write_file(
            dir,
            &format!("{p}_view.inc"),
            view_text(&cam, all_lo.min(lo), all_hi.max(hi)).as_bytes(),
        )?;
        let mut scene = scene_header(
            &self.options,
            &format!("wisp sequence, frames {first}-{last}: povray {p}_sequence.ini"),
        );
        let _ = writeln!(
            scene,
            "#include \"{p}_view.inc\"\n#include concat(\"{p}_\", str(frame_number, -4, 0), \".inc\")"
        );
        scene.push_str(PLACE_OBJECT);
        let ini = format!(
            "; wisp: renders frames {first}-{last}. Run from inside the cache folder:\n\
             ;   povray {p}_sequence.ini\n\
             Input_File_Name={p}_sequence.pov\n\
             Output_File_Name={p}_render_\n\
             Output_File_Type=N\n\
             Width={w}\nHeight={h}\n\
             Antialias=On\n\
             Display=Off\n\
             Initial_Frame={first}\nFinal_Frame={last}\n",
            w = self.options.width,
            h = self.options.height,
        );
        Ok(vec![
            view,
            write_file(dir, &format!("{p}_sequence.pov"), scene.as_bytes())?,
            write_file(dir, &format!("{p}_sequence.ini"), ini.as_bytes())?,
        ])
    }
}

/// Makes a POV-Ray encoder of `style` with default options.
pub fn factory_for(
    style: PovStyle,
    config: &EncoderConfig,
) -> Result<Box<dyn FrameEncoder>, ExportError> {
    let options = PovOptions {
        style,
        ..Default::default()
    };
    Ok(Box::new(PovEncoder::new(config, options)?))
}

/// Factory of format `pov` (spheres).
pub fn factory(config: &EncoderConfig) -> Result<Box<dyn FrameEncoder>, ExportError> {
    factory_for(PovStyle::Spheres, config)
}

/// Factory of format `pov-blob`.
pub fn factory_blob(config: &EncoderConfig) -> Result<Box<dyn FrameEncoder>, ExportError> {
    factory_for(PovStyle::Blobs, config)
}

/// Factory of format `pov-smoke`.
pub fn factory_smoke(config: &EncoderConfig) -> Result<Box<dyn FrameEncoder>, ExportError> {
    factory_for(PovStyle::Smoke, config)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use std::path::Path;
    use std::process::Command;

    use glam::Vec3;

    use super::*;
    use crate::vdb::test_support::{ball, config, unwritable_dir, StateFrame};

    /// An 8-bit RGB picture.
    struct Picture {
        w: usize,
        h: usize,
        rgb: Vec<u8>,
    }

    impl Picture {
        fn at(&self, x: usize, y: usize) -> [u8; 3] {
            let i = 3 * (y * self.w + x);
            [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
        }
    }

    /// Binary PPM (P6, 8 bit), what `+FP` writes.
    fn read_ppm(path: &Path) -> Picture {
        let b = std::fs::read(path).unwrap();
        let mut fields = Vec::new();
        let mut i = 0;
        while fields.len() < 4 {
            while b[i].is_ascii_whitespace() {
                i += 1;
            }
            if b[i] == b'#' {
                while b[i] != b'\n' {
                    i += 1;
                }
                continue;
            }
            let s = i;
            while !b[i].is_ascii_whitespace() {
                i += 1;
            }
            fields.push(String::from_utf8_lossy(&b[s..i]).into_owned());
        }
        assert_eq!(fields[0], "P6");
        assert_eq!(fields[3], "255");
        let (w, h): (usize, usize) = (fields[1].parse().unwrap(), fields[2].parse().unwrap());
        let rgb = b[i + 1..].to_vec();
        assert_eq!(rgb.len(), w * h * 3);
        Picture { w, h, rgb }
    }

    /// Renders `scene` inside `dir` (POV-Ray reads only from the current
    /// folder) as the brief's `povray +I.. +O.. +W160 +H120 -D`, in PPM.
    fn render(dir: &Path, scene: &str, w: usize, h: usize) -> Picture {
        let out = Command::new("povray")
            .current_dir(dir)
            .args([
                format!("+I{scene}"),
                "+Oout.ppm".into(),
                format!("+W{w}"),
                format!("+H{h}"),
                "-D".into(),
                "+FP".into(),
            ])
            .output()
            .unwrap_or_else(|e| {
                panic!("povray not runnable ({e}): run scripts/install-vdb-deps.sh")
            });
        assert!(
            out.status.success(),
            "povray failed on {scene}:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        read_ppm(&dir.join("out.ppm"))
    }

    /// Pixel of wisp-space point `p` seen by the sequence camera framing
    /// box `lo..hi` (what `finish` writes into the view).
    fn project(p: Vec3, lo: Vec3, hi: Vec3, o: &PovOptions, w: usize, h: usize) -> (f32, f32) {
        Camera::framing(lo, hi, o.fov_degrees, w as f64 / h as f64)
            .project(p, w as u32, h as u32)
            .unwrap()
    }

    fn differs(a: [u8; 3], b: [u8; 3], by: i32) -> bool {
        (0..3).any(|k| (i32::from(a[k]) - i32::from(b[k])).abs() > by)
    }

    /// Two separated balls of particles: a shape with known empty space.
    fn two_balls() -> StateFrame {
        let mut pos = ball(150, Vec3::new(-0.6, 0.5, 0.0), 0.18);
        pos.extend(ball(150, Vec3::new(0.6, 0.5, 0.0), 0.18));
        StateFrame::test_particles(pos, 0.04)
    }

    fn encode_one(style: PovStyle, p: &StateFrame, dir: &Path) -> PovOptions {
        let options = PovOptions {
            style,
            width: 160,
            height: 120,
            ..Default::default()
        };
        let mut enc =
            PovEncoder::new(&config(p.position.len() as u32, 1), options.clone()).unwrap();
        enc.encode(&p.numbered(1), dir).unwrap();
        enc.finish(dir).unwrap();
        options
    }

    fn check_particles_picture(style: PovStyle) {
        let dir = tempfile::tempdir().unwrap();
        let p = two_balls();
        let o = encode_one(style, &p, dir.path());
        let pic = render(
            dir.path(),
            &format!("{}_0001.pov", style.prefix()),
            160,
            120,
        );
        let bg = pic.at(0, 0);
        // Linear 0.02-0.03 is about 39-48 once POV-Ray applies the sRGB curve.
        assert!(
            bg.iter().all(|&c| c < 60),
            "dark background expected, got {bg:?}"
        );
        let (lo, hi) = sphere_bounds(&p.numbered(1)).unwrap();
        let px: Vec<(f32, f32)> = p
            .position
            .iter()
            .map(|&x| project(x, lo, hi, &o, 160, 120))
            .collect();
        // Where the particles are: the projections of the ball centres are lit.
        for c in [Vec3::new(-0.6, 0.5, 0.0), Vec3::new(0.6, 0.5, 0.0)] {
            let (x, y) = project(c, lo, hi, &o, 160, 120);
            let v = pic.at(x as usize, y as usize);
            assert!(
                differs(v, bg, 30),
                "{style:?}: pixel ({x}, {y}) is background {v:?}"
            );
        }
        // Far from every particle's projection, the background is untouched.
        let spread = 0.04 * 2.0 / ((hi - lo).length() * 0.5) * 60.0 + 6.0;
        let mut far = 0;
        for y in 0..pic.h {
            for x in 0..pic.w {
                let near = px.iter().any(|&(u, v)| {
                    ((u - x as f32).powi(2) + (v - y as f32).powi(2)).sqrt() < spread
                });
                if !near {
                    far += 1;
                    assert_eq!(
                        pic.at(x, y),
                        bg,
                        "{style:?}: pixel ({x}, {y}) far from particles"
                    );
                }
            }
        }
        assert!(
            far > pic.w * pic.h / 3,
            "most of the picture is away from the balls: {far}"
        );
        // The gap between the balls is background too.
        let (gx, gy) = project(Vec3::new(0.0, 0.5, 0.0), lo, hi, &o, 160, 120);
        assert_eq!(pic.at(gx as usize, gy as usize), bg);
    }

    #[test]
    fn spheres_render_where_the_particles_are() {
        check_particles_picture(PovStyle::Spheres);
    }

    #[test]
    fn blobs_render_where_the_particles_are() {
        check_particles_picture(PovStyle::Blobs);
    }

    #[test]
    fn smoke_renders_inside_its_box_only() {
        let dir = tempfile::tempdir().unwrap();
        let center = Vec3::new(0.2, 1.0, -0.3);
        let p = StateFrame::test_particles(ball(400, center, 0.3), 0.06);
        let o = encode_one(PovStyle::Smoke, &p, dir.path());
        let df3 = std::fs::read(dir.path().join("pov_smoke_0001.df3")).unwrap();
        let dims: Vec<usize> = (0..3)
            .map(|i| usize::from(u16::from_be_bytes([df3[2 * i], df3[2 * i + 1]])))
            .collect();
        assert_eq!(df3.len(), 6 + 2 * dims.iter().product::<usize>());
        assert!(
            df3[6..].chunks(2).any(|c| c == [0xff, 0xff]),
            "peak voxel at 65535"
        );

        let pic = render(dir.path(), "pov_smoke_0001.pov", 160, 120);
        let bg = pic.at(0, 0);
        let (x, y) = project(center, center - 0.36, center + 0.36, &o, 160, 120);
        // The smoke box is the grid's box, not the particle box; the ball's
        // centre still projects near the picture's centre.
        assert!(
            (x - 80.0).abs() < 8.0 && (y - 60.0).abs() < 8.0,
            "({x}, {y})"
        );
        let v = pic.at(80, 60);
        assert!(
            differs(v, bg, 20),
            "smoke centre {v:?} vs background {bg:?}"
        );
        for (cx, cy) in [(0, 0), (159, 0), (0, 119), (159, 119), (2, 60), (157, 60)] {
            assert_eq!(pic.at(cx, cy), bg, "({cx}, {cy}) outside the smoke");
        }
    }

    #[test]
    fn sequence_ini_renders_every_frame() {
        let dir = tempfile::tempdir().unwrap();
        let a = StateFrame::test_particles(ball(50, Vec3::ZERO, 0.2), 0.03);
        let b = StateFrame::test_particles(ball(50, Vec3::new(0.3, 0.1, 0.0), 0.2), 0.03);
        let mut enc = PovEncoder::new(&config(50, 2), PovOptions::default()).unwrap();
        enc.encode(&a.numbered(1), dir.path()).unwrap();
        enc.encode(&b.numbered(2), dir.path()).unwrap();
        let files = enc.finish(dir.path()).unwrap();
        assert_eq!(files.len(), 3, "view, sequence and ini");
        let ini = std::fs::read_to_string(dir.path().join("pov_sequence.ini")).unwrap();
        assert!(ini.contains("Initial_Frame=1\nFinal_Frame=2\n"), "{ini}");
        let out = Command::new("povray")
            .current_dir(dir.path())
            .args(["pov_sequence.ini", "+W64", "+H48", "+FP", "-A"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut rendered: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("pov_render_"))
            .collect();
        rendered.sort();
        assert_eq!(rendered, ["pov_render_1.ppm", "pov_render_2.ppm"]);
        // Different frames, different pictures.
        let (p1, p2) = (
            read_ppm(&dir.path().join(&rendered[0])),
            read_ppm(&dir.path().join(&rendered[1])),
        );
        assert_ne!(p1.rgb, p2.rgb);
    }

    #[test]
    fn scene_text_is_deterministic_and_mirrors_z() {
        let dir = tempfile::tempdir().unwrap();
        let p = StateFrame::test_particles(vec![Vec3::new(0.25, 0.5, 2.0)], 0.125);
        let mut enc = PovEncoder::new(&config(1, 1), PovOptions::default()).unwrap();
        enc.encode(&p.numbered(1), dir.path()).unwrap();
        let inc = std::fs::read_to_string(dir.path().join("pov_0001.inc")).unwrap();
        let c = p.color[0];
        let want = format!(
            "  sphere {{ <0.25, 0.5, -2>, 0.125 texture {{ pigment {{ rgbt <{}, {}, {}, 0> }} finish {{ Wisp_Finish }} }} }}\n",
            c.x, c.y, c.z
        );
        assert!(inc.contains(&want), "{inc}");
        assert!(inc.contains("#declare Wisp_Count = 1;"));
        let scene = std::fs::read_to_string(dir.path().join("pov_0001.pov")).unwrap();
        assert!(scene.contains("#include \"pov_0001.inc\""));
        let again = tempfile::tempdir().unwrap();
        let mut enc = PovEncoder::new(&config(1, 1), PovOptions::default()).unwrap();
        enc.encode(&p.numbered(1), again.path()).unwrap();
        assert_eq!(
            scene,
            std::fs::read_to_string(again.path().join("pov_0001.pov")).unwrap()
        );
    }

    #[test]
    fn df3_layout_is_x_fastest_with_z_reversed() {
        let g = SparseDensity {
            voxel_size: 0.1,
            ijk: vec![[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
            values: vec![4.0, 1.0, 2.0, 3.0],
        };
        let b = df3_bytes(&g, [0, 0, 0], [1, 1, 1], 4.0).unwrap();
        assert_eq!(&b[..6], &[0, 2, 0, 2, 0, 2]);
        let v: Vec<u16> = b[6..]
            .chunks(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]))
            .collect();
        // POV layer 0 is wisp k = 1 (z mirrored), then k = 0.
        assert_eq!(v, [49151, 0, 0, 0, 65535, 16384, 32768, 0]);
    }

    #[test]
    fn empty_frames_and_bad_input() {
        let dir = tempfile::tempdir().unwrap();
        let empty = StateFrame::test_particles(Vec::new(), 0.1);
        for style in [PovStyle::Spheres, PovStyle::Smoke] {
            let mut enc = PovEncoder::new(
                &config(0, 1),
                PovOptions {
                    style,
                    ..Default::default()
                },
            )
            .unwrap();
            enc.encode(&empty.numbered(1), dir.path()).unwrap();
            enc.finish(dir.path()).unwrap();
            // An empty frame still parses and renders (the background only).
            let pic = render(dir.path(), &format!("{}_0001.pov", style.prefix()), 32, 24);
            assert!(pic.rgb.chunks(3).all(|c| c == &pic.rgb[..3]));
        }
        let mut bad =
            StateFrame::test_particles(vec![Vec3::ZERO, Vec3::new(f32::INFINITY, 0.0, 0.0)], 0.1);
        bad.radius[0] = 0.2;
        let mut enc = PovEncoder::new(&config(2, 1), PovOptions::default()).unwrap();
        let err = enc.encode(&bad.numbered(1), dir.path()).unwrap_err();
        assert!(err.to_string().contains("particle 1"), "{err}");
        let err = PovEncoder::new(
            &config(2, 1),
            PovOptions {
                blob_threshold: 1.0,
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(err.to_string().contains("threshold"), "{err}");
    }

    #[test]
    fn unwritable_folder_is_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = unwritable_dir(tmp.path());
        let p = two_balls();
        for style in [PovStyle::Spheres, PovStyle::Smoke] {
            let mut enc = PovEncoder::new(
                &config(300, 1),
                PovOptions {
                    style,
                    ..Default::default()
                },
            )
            .unwrap();
            let err = enc.encode(&p.numbered(1), &dir).unwrap_err();
            assert!(
                matches!(err, ExportError::File(crate::IoError::Io { .. })),
                "{err}"
            );
            assert!(enc.finish(&dir).is_err());
        }
    }
}
