//! The scenes `wisp render --engine povray` renders: one frame read back
//! from any cache (glb or ply, [`FrameData`]) seen by one [`Camera`] in one
//! [`Look`], with a sun, a sky light and, when the run had a floor, a ground
//! that catches the shadows.
//!
//! Everything a scene depends on besides its frame is fixed per render call
//! (camera, smoke scale, voxel size), so a frame renders the same whichever
//! other frames are rendered with it.

use std::fmt::Write as _;

use glam::{Vec3, Vec4};

use super::{df3_bytes, grid_box, pov, rgbt, Camera, PLACE_OBJECT};
use crate::vdb::{rasterize_density, DensityOptions};
use crate::{ExportError, FrameData};

/// How particles look.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Look {
    /// Small spheres in the cache's colours, lightly glossy.
    Points,
    /// Matte grains: the cache's colours, each grain a little lighter or
    /// darker, no highlight.
    Sand,
    /// A volume of the particles' density, normalised by particle count
    /// ([`smoke_extinction`]), coloured by the frame's mean colour.
    Smoke,
    /// Emissive points that cast no shadow.
    Glow,
}

/// Optical depth of a line of sight through all of a cache's particles
/// spread evenly over its framed box's largest face: smoke as dense for
/// 6 000 as for 1 000 000 particles.
pub const SMOKE_DEPTH: f64 = 0.5;

/// Smoke voxels along the longest side of a frame, at most.
const SMOKE_MAX_RESOLUTION: f64 = 400.0;

/// Positions a particle is smeared over when its smoke is motion blurred.
const BLUR_SAMPLES: usize = 5;

/// Extinction (1/m) per particle/m³ of density: [`SMOKE_DEPTH`] over the
/// column density (particles/m²) of `particles` spread over the largest
/// face of `lo..hi`, which a formed shape's letters exceed a few times.
pub fn smoke_extinction(particles: u32, lo: Vec3, hi: Vec3, smoke_radius: f32) -> f64 {
    let mut e = (hi - lo).max(Vec3::splat(2.0 * smoke_radius)).to_array();
    e.sort_by(f32::total_cmp);
    let face = f64::from(e[1]) * f64::from(e[2]);
    SMOKE_DEPTH * face / f64::from(particles.max(1))
}

/// Radius of a particle's puff of smoke, m: 1.5 times the spacing of
/// `particles` spread over 40 % of the largest face of `lo..hi` (a formed
/// word's letters), and at least 1/200 of the box's longest side so a
/// million particles make smoke rather than dust.
pub fn smoke_radius(particles: u32, lo: Vec3, hi: Vec3) -> f32 {
    let mut e = (hi - lo).max(Vec3::splat(1e-3)).to_array();
    e.sort_by(f32::total_cmp);
    let spacing = (0.4 * e[1] * e[2] / particles.max(1) as f32).sqrt();
    (1.5 * spacing).max(e[2] / 200.0)
}

/// Everything but the frame that a render-time scene depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct Shot {
    /// The one camera of the render.
    pub camera: Camera,
    /// How particles look.
    pub look: Look,
    /// The box the camera frames (places the sun, sizes the ground).
    pub framed: (Vec3, Vec3),
    /// Height of the floor (a ground plane), when the run had one.
    pub floor: Option<f32>,
    /// Motion blur: the shutter, in frames (`None`: off). Needs velocities.
    pub shutter: Option<f32>,
    /// Frames per second of the cache (turns velocities into a shutter's travel).
    pub fps: f32,
    /// Radius of particles whose cache records none, m.
    pub default_radius: f32,
    /// Smoke: extinction per particle/m³ ([`smoke_extinction`]).
    pub smoke_extinction: f64,
    /// Smoke: puff radius, m ([`smoke_radius`]); the voxel is a third of it.
    pub smoke_radius: f32,
    /// Background, linear RGB.
    pub background: [f32; 3],
}

/// The files of one frame's scene.
#[derive(Debug, Clone, PartialEq)]
pub struct ShotFiles {
    /// The `.pov` text.
    pub scene: String,
    /// For smoke, the `.df3` density it reads (named `<stem>.df3`).
    pub df3: Option<Vec<u8>>,
}

impl Shot {
    /// Version, background, camera, lights, ground and the look's finish.
    pub fn header(&self) -> String {
        let (lo, hi) = self.framed;
        let c = (lo + hi) * 0.5;
        let r = ((hi - lo).length() * 0.5).max(0.05);
        let sun = c + Vec3::new(-0.45, 1.0, 0.55).normalize() * r * 50.0;
        // Both lights parallel: a ground is evenly lit, its shadows the only shading.
        let fill = self.camera.eye + Vec3::new(0.0, r, 0.0);
        let [br, bg, bb] = self.background;
        let mut s = format!(
            "// Written by wisp render.\n#version 3.7;\n\
             global_settings {{ assumed_gamma 1.0 ambient_light rgb <0.55, 0.6, 0.7> }}\n\
             background {{ rgb <{br}, {bg}, {bb}> }}\n{camera}\
             light_source {{ {sun} color rgb <1, 0.96, 0.9> parallel point_at {at} }}\n\
             light_source {{ {fill} color rgb <0.25, 0.27, 0.32> parallel point_at {at} shadowless }}\n",
            camera = super::camera_block(&self.camera),
            sun = pov(sun),
            at = pov(c),
            fill = pov(fill),
        );
        s.push_str(match self.look {
            Look::Points | Look::Smoke => {
                "#declare Wisp_Finish = finish { ambient 0.15 diffuse 0.8 specular 0.25 roughness 0.05 };\n"
            }
            Look::Sand => "#declare Wisp_Finish = finish { ambient 0.12 diffuse 0.9 specular 0 brilliance 0.7 };\n",
            Look::Glow => "#declare Wisp_Finish = finish { ambient 0 diffuse 0 emission 1.2 };\n",
        });
        if let Some(y) = self.floor {
            let _ = writeln!(
                s,
                "plane {{ y, {y} texture {{ pigment {{ rgb <0.16, 0.16, 0.17> }} \
                 finish {{ ambient 0.15 diffuse 0.8 }} }} }}"
            );
        }
        s
    }

    /// The scene of a cache's own POV-Ray frame (`inc`, a `pov`, `pov-blob`
    /// or `pov-smoke` include declaring `Wisp_Particles`), for caches that
    /// hold no glb or ply frames.
    pub fn include_scene(&self, inc: &str) -> String {
        format!("{}#include \"{inc}\"\n{PLACE_OBJECT}", self.header())
    }

    /// The scene of `frame`; a smoke scene reads `<stem>.df3`.
    ///
    /// # Errors
    /// [`ExportError::InvalidInput`] for a non-finite position, or smoke
    /// whose grid would exceed a `.df3`.
    pub fn scene(&self, frame: &FrameData, stem: &str) -> Result<ShotFiles, ExportError> {
        if let Some(i) = frame.positions.iter().position(|p| !p.is_finite()) {
            return Err(ExportError::InvalidInput(format!(
                "particle {i} has a non-finite position"
            )));
        }
        let mut scene = self.header();
        if self.look == Look::Smoke {
            let df3 = self.smoke(frame, &format!("{stem}.df3"), &mut scene)?;
            return Ok(ShotFiles {
                scene,
                df3: Some(df3),
            });
        }
        self.spheres(frame, &mut scene);
        Ok(ShotFiles { scene, df3: None })
    }

    /// Where particle `i` travels while the shutter is open: `(from, to)`.
    fn travel(&self, frame: &FrameData, i: usize) -> Option<(Vec3, Vec3)> {
        let shutter = self.shutter?;
        let v = *frame.velocities.as_ref()?.get(i)?;
        let half = v * (shutter / self.fps.max(1e-3)) * 0.5;
        let p = frame.positions[i];
        (half.is_finite() && half.length() > 0.0).then_some((p - half, p + half))
    }

    fn spheres(&self, frame: &FrameData, out: &mut String) {
        let no_shadow = if self.look == Look::Glow {
            " no_shadow"
        } else {
            ""
        };
        let mut body = String::new();
        let mut drawn = 0usize;
        for (i, (&p, &c)) in frame.positions.iter().zip(&frame.colors).enumerate() {
            let r = frame
                .radii
                .as_ref()
                .and_then(|r| r.get(i).copied())
                .unwrap_or(self.default_radius);
            if r.is_nan() || r <= 0.0 {
                continue;
            }
            drawn += 1;
            let mut c = c;
            if self.look == Look::Sand {
                let id = frame.ids.as_ref().map_or(i as u32, |ids| ids[i]);
                let k = 0.72 + 0.28 * unit_hash(id);
                c = Vec4::new(c.x * k, c.y * k, c.z * k, c.w);
            }
            match self.travel(frame, i) {
                // A streak: its transparency spreads the particle's light
                // over its path, as an open shutter would.
                Some((a, b)) if (b - a).length() > 0.25 * r => {
                    let keep = 2.0 * r / (2.0 * r + (b - a).length());
                    c.w = (c.w * keep).clamp(0.0, 1.0);
                    let _ = writeln!(
                        body,
                        "  merge {{ sphere {{ {a}, {r} }} cylinder {{ {a}, {b}, {r} }} sphere {{ {b}, {r} }} \
                         texture {{ pigment {{ rgbt {t} }} finish {{ Wisp_Finish }} }}{no_shadow} }}",
                        a = pov(a),
                        b = pov(b),
                        t = rgbt(c),
                    );
                }
                _ => {
                    let _ = writeln!(
                        body,
                        "  sphere {{ {}, {r} texture {{ pigment {{ rgbt {} }} finish {{ Wisp_Finish }} }}{no_shadow} }}",
                        pov(p),
                        rgbt(c),
                    );
                }
            }
        }
        let _ = writeln!(out, "#declare Wisp_Count = {drawn};");
        if drawn > 0 {
            let _ = write!(out, "union {{\n{body}}}\n");
        }
    }

    /// The smoke media of `frame` into `out`; returns the `.df3` bytes.
    fn smoke(
        &self,
        frame: &FrameData,
        df3_name: &str,
        out: &mut String,
    ) -> Result<Vec<u8>, ExportError> {
        let (points, mass) = self.smeared(frame);
        let (lo, hi) = points
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| {
                (lo.min(p), hi.max(p))
            });
        let extent = f64::from((hi - lo).max_element());
        let mut voxel = f64::from(self.smoke_radius) / 3.0;
        if extent.is_finite() && extent / voxel > SMOKE_MAX_RESOLUTION {
            voxel = extent / SMOKE_MAX_RESOLUTION;
        }
        let radii = vec![self.smoke_radius; points.len()];
        let options = DensityOptions {
            mass,
            ..DensityOptions::default()
        };
        let grid = rasterize_density(&points, &radii, voxel, &options)?;
        let Some((blo, bhi, ilo, ihi)) = grid_box(&grid) else {
            out.push_str("#declare Wisp_Count = 0;\n");
            return Ok(vec![0, 1, 0, 1, 0, 1, 0, 0]);
        };
        // One empty voxel around the grid: the media fades to nothing
        // inside its box instead of ending at a face.
        let (ilo, ihi) = (ilo.map(|i| i - 1), ihi.map(|i| i + 1));
        let pad = Vec3::splat(voxel as f32);
        let (blo, bhi) = (blo - pad, bhi + pad);
        let max = grid.max_value();
        let df3 = df3_bytes(&grid, ilo, ihi, max)?;
        let n = frame.len().max(1) as f32;
        let mean = frame.colors.iter().fold(Vec4::ZERO, |a, &c| a + c) / n;
        let albedo = mean.truncate().clamp(Vec3::ZERO, Vec3::ONE);
        let absorb = Vec3::ONE - albedo;
        let k = f64::from(max) * self.smoke_extinction;
        let size = bhi - blo;
        let corner = pov(Vec3::new(blo.x, blo.y, bhi.z));
        let _ = write!(
            out,
            "// peak density {max} particles/m^3, extinction {ext} 1/m per particle/m^3\n\
             box {{\n  <0, 0, 0>, <1, 1, 1>\n  texture {{ pigment {{ rgbt 1 }} }}\n  hollow\n  \
             interior {{ media {{\n    method 3 samples 30 intervals 1\n    \
             scattering {{ 1, <{ar}, {ag}, {ab}> }}\n    absorption <{xr}, {xg}, {xb}>\n    \
             density {{ density_file df3 \"{df3_name}\" interpolate 1\n      \
             color_map {{ [0 rgb 0] [1 rgb {k}] }} }}\n  }} }}\n  \
             scale <{sx}, {sy}, {sz}>\n  translate {corner}\n}}\n",
            ext = self.smoke_extinction,
            ar = albedo.x,
            ag = albedo.y,
            ab = albedo.z,
            xr = absorb.x,
            xg = absorb.y,
            xb = absorb.z,
            sx = size.x,
            sy = size.y,
            sz = size.z,
        );
        Ok(df3)
    }

    /// The points smoke is made of and each one's mass: the positions, or
    /// with motion blur each particle at [`BLUR_SAMPLES`] points of its
    /// travel, sharing its mass.
    fn smeared(&self, frame: &FrameData) -> (Vec<Vec3>, f64) {
        if self.shutter.is_none() || frame.velocities.is_none() {
            return (frame.positions.clone(), 1.0);
        }
        let mut points = Vec::with_capacity(frame.len() * BLUR_SAMPLES);
        for i in 0..frame.len() {
            let (a, b) = self
                .travel(frame, i)
                .unwrap_or((frame.positions[i], frame.positions[i]));
            for s in 0..BLUR_SAMPLES {
                points.push(a.lerp(b, s as f32 / (BLUR_SAMPLES - 1) as f32));
            }
        }
        (points, 1.0 / BLUR_SAMPLES as f64)
    }
}

/// A number in [0, 1) from a particle id (splitmix64's finaliser): the same
/// grain is the same shade in every frame.
fn unit_hash(id: u32) -> f32 {
    let mut z = u64::from(id).wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 24) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoke_scale_is_per_particle_and_density_per_count_is_constant() {
        let (lo, hi) = (Vec3::new(-1.0, 0.0, 0.0), Vec3::new(1.0, 0.5, 0.0));
        let r = smoke_radius(6000, lo, hi);
        // 6000 particles: the spacing over 40 % of the 2 × 0.5 m face.
        assert!((r - 1.5 * (0.4f32 / 6000.0).sqrt()).abs() < 1e-6, "{r}");
        // A million: at least 1/200 of the longest side.
        assert!((smoke_radius(1_000_000, lo, hi) - 0.01).abs() < 1e-6);
        let a = smoke_extinction(6000, lo, hi, r);
        let b = smoke_extinction(1_000_000, lo, hi, r);
        // Column density grows with the count; the extinction per particle
        // shrinks by the same factor.
        assert!((a * 6000.0 - b * 1e6).abs() < 1e-9 * a * 6000.0);
    }

    #[test]
    fn motion_blur_streaks_follow_the_velocity() {
        let shot = Shot {
            camera: Camera {
                eye: Vec3::new(0.0, 0.0, 3.0),
                look_at: Vec3::ZERO,
                fov_degrees: 40.0,
            },
            look: Look::Points,
            framed: (Vec3::splat(-1.0), Vec3::ONE),
            floor: None,
            shutter: Some(0.5),
            fps: 16.0,
            default_radius: 0.01,
            smoke_extinction: 1.0,
            smoke_radius: 0.01,
            background: [0.0; 3],
        };
        let frame = FrameData {
            positions: vec![Vec3::ZERO, Vec3::X],
            colors: vec![Vec4::ONE; 2],
            velocities: Some(vec![Vec3::new(8.0, 0.0, 0.0), Vec3::ZERO]),
            ..FrameData::default()
        };
        let text = shot.scene(&frame, "f").unwrap().scene;
        // 8 m/s over half of a 1/16 s frame: 0.25 m, centred on the particle;
        // transparent by the streak's length over the sphere's diameter.
        assert!(
            text.contains("cylinder { <-0.125, 0, -0>, <0.125, 0, -0>, 0.01 }"),
            "{text}"
        );
        assert!(text.contains("rgbt <1, 1, 1, 0.9259259>"), "{text}");
        assert!(text.contains("sphere { <1, 0, -0>, 0.01 texture"), "{text}");
        let still = Shot {
            shutter: None,
            ..shot
        };
        assert!(!still.scene(&frame, "f").unwrap().scene.contains("cylinder"));
    }
}
