//! The splat renderer: project and bin into 32-pixel tiles, sort each
//! tile's splats by depth, composite front to back in linear light, encode
//! sRGB.
//!
//! Determinism: particles are cut into chunks of a fixed size (not one per
//! thread), each chunk bins its particles in particle order, each tile
//! gathers its lists in chunk order and sorts them by (depth, particle
//! index), a key with no ties, and one task composites each tile. The bytes
//! never depend on the thread count.

use glam::{Vec3, Vec4};
use image::RgbaImage;
use rayon::prelude::*;

use crate::camera::{Bounds, Camera};
use crate::color::{linear_to_srgb8, srgb8_to_linear};
use crate::grid::{self, Grid};
use crate::PreviewError;

/// Tile edge in pixels: small enough that a 800×600 picture has hundreds of
/// tiles to share among threads, large enough that most splats touch one.
const TILE: u32 = 32;

/// Transmittance below which a pixel takes no more splats (it is opaque to
/// within a quarter of an 8-bit code).
const OPAQUE_T: f32 = 1.0 / 1024.0;

/// Particles to draw: structure of arrays, as the solver and the readers hold them.
#[derive(Debug, Clone, Copy)]
pub struct Points<'a> {
    positions: &'a [Vec3],
    colors: &'a [Vec4],
    radii: &'a [f32],
}

impl<'a> Points<'a> {
    /// Positions in metres, linear RGBA colours and radii in metres.
    /// `colors` and `radii` are either one per position or empty, in which
    /// case every particle takes [`RenderOptions::default_color`] /
    /// [`RenderOptions::default_radius`].
    ///
    /// # Errors
    /// [`PreviewError::LengthMismatch`] when a non-empty slice has another length.
    pub fn new(
        positions: &'a [Vec3],
        colors: &'a [Vec4],
        radii: &'a [f32],
    ) -> Result<Self, PreviewError> {
        for (what, len) in [("colours", colors.len()), ("radii", radii.len())] {
            if len != 0 && len != positions.len() {
                return Err(PreviewError::LengthMismatch {
                    what,
                    len,
                    positions: positions.len(),
                });
            }
        }
        if u32::try_from(positions.len()).is_err() {
            return Err(PreviewError::InvalidOption(format!(
                "{} points: at most {} can be drawn at once",
                positions.len(),
                u32::MAX
            )));
        }
        Ok(Self {
            positions,
            colors,
            radii,
        })
    }

    /// Positions only, drawn in the default colour and radius.
    pub fn positions(positions: &'a [Vec3]) -> Result<Self, PreviewError> {
        Self::new(positions, &[], &[])
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True when there is nothing to draw.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The box around the finite positions; `None` when there are none.
    pub fn bounds(&self) -> Option<Bounds> {
        Bounds::of(self.positions)
    }
}

/// How a picture is drawn. Colours given as bytes are sRGB codes.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Picture width, pixels (1..=16384). Default 800.
    pub width: u32,
    /// Picture height, pixels (1..=16384). Default 600.
    pub height: u32,
    /// Background, sRGB. Default `[14, 16, 22]`, a blue-black that lets dark
    /// smoke still read.
    pub background: [u8; 3],
    /// Scale on every splat's projected radius (> 0). Default 1.
    pub point_size: f32,
    /// Smallest splat radius, pixels, so that particles far below a pixel
    /// stay visible. Default 0.6 (about one pixel across).
    pub min_radius_px: f32,
    /// Largest splat radius, pixels, so that a particle touching a
    /// perspective eye does not cover the picture. Default 128.
    pub max_radius_px: f32,
    /// Colour of particles drawn without colours, linear RGBA. Default a pale blue.
    pub default_color: Vec4,
    /// Radius of particles drawn without radii, metres. Default 0.01.
    pub default_radius: f32,
    /// The ground grid and axes drawn behind the particles; `None` for a
    /// plain background. Default `None` (see [`Grid::for_bounds`]).
    pub grid: Option<Grid>,
    /// Scale on every particle's alpha, in [0, 1]: below 1, overlapping
    /// particles build up like smoke instead of hiding each other. Default 1.
    pub opacity: f32,
    /// Depth cue, in [0, 1]: the farthest particles drawn are darkened by
    /// this fraction, the nearest not at all, linearly in between, so a
    /// dense cloud shows its shape. Default 0.
    pub depth_cue: f32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            width: 800,
            height: 600,
            background: [14, 16, 22],
            point_size: 1.0,
            min_radius_px: 0.6,
            max_radius_px: 128.0,
            default_color: Vec4::new(0.62, 0.72, 0.95, 1.0),
            default_radius: 0.01,
            grid: None,
            opacity: 1.0,
            depth_cue: 0.0,
        }
    }
}

impl RenderOptions {
    /// Checks every field's range.
    ///
    /// # Errors
    /// [`PreviewError::InvalidOption`] naming the field.
    pub fn validate(&self) -> Result<(), PreviewError> {
        let bad = |m: String| Err(PreviewError::InvalidOption(m));
        if !(1..=16384).contains(&self.width) || !(1..=16384).contains(&self.height) {
            return bad(format!(
                "size {}x{}: width and height must be 1..16384 pixels",
                self.width, self.height
            ));
        }
        if !(self.point_size > 0.0 && self.point_size.is_finite()) {
            return bad(format!(
                "point size must be positive, got {}",
                self.point_size
            ));
        }
        if !(self.min_radius_px > 0.0
            && self.min_radius_px.is_finite()
            && self.max_radius_px >= self.min_radius_px
            && self.max_radius_px.is_finite())
        {
            return bad(format!(
                "splat radius limits must satisfy 0 < min ≤ max, got {} and {}",
                self.min_radius_px, self.max_radius_px
            ));
        }
        if !(self.default_radius >= 0.0 && self.default_radius.is_finite()) {
            return bad(format!(
                "default radius must be finite and not negative, got {}",
                self.default_radius
            ));
        }
        if !(0.0..=1.0).contains(&self.opacity) || !(0.0..=1.0).contains(&self.depth_cue) {
            return bad(format!(
                "opacity and depth cue must be in [0, 1], got {} and {}",
                self.opacity, self.depth_cue
            ));
        }
        if !self.default_color.is_finite() {
            return bad("default colour must be finite".into());
        }
        Ok(())
    }
}

/// One projected particle: pixel centre, radius and premultiplied colour.
#[derive(Debug, Clone, Copy)]
struct Splat {
    x: f32,
    y: f32,
    r: f32,
    /// Linear RGB × alpha, alpha.
    c: [f32; 4],
}

impl Splat {
    /// Inner and outer radius of the soft rim: full coverage inside `inner`,
    /// none past `outer`, half at `r`. The rim is at least 0.75 px wide so
    /// small splats are antialiased, and 40 % of the radius for big ones so
    /// they read as soft blobs rather than discs.
    fn rim(&self) -> (f32, f32) {
        let edge = (0.4 * self.r).max(0.75);
        ((self.r - 0.5 * edge).max(0.0), self.r + 0.5 * edge)
    }
}

/// Sort key: depth as order-preserving bits, then the index, so no two keys tie.
fn sort_key(depth: f32, index: u32) -> u64 {
    let bits = depth.to_bits();
    let ordered = if bits & 0x8000_0000 != 0 {
        !bits
    } else {
        bits | 0x8000_0000
    };
    (u64::from(ordered) << 32) | u64::from(index)
}

/// Renders `points` seen by `camera` into an opaque RGBA8 picture.
///
/// Splats are soft discs of the particle's projected radius × `point_size`
/// (clamped to `[min_radius_px, max_radius_px]`), composited front to back
/// with the particles' alpha over the background (and the grid) in linear
/// light, then encoded as sRGB. Non-finite particles, and particles behind a
/// perspective camera's near plane, are skipped. Colours are clamped to
/// [0, 1]. Pixels no splat touches are exactly the background.
///
/// # Errors
/// [`PreviewError::InvalidOption`] from [`RenderOptions::validate`].
pub fn render(
    points: &Points<'_>,
    camera: &Camera,
    options: &RenderOptions,
) -> Result<RgbaImage, PreviewError> {
    options.validate()?;
    let (w, h) = (options.width, options.height);
    let tiles = Tiles {
        x: w.div_ceil(TILE),
        y: h.div_ceil(TILE),
        width: w,
        height: h,
    };
    let binned = bin_points(points, camera, options, &tiles);
    let cue = Cue::over(&binned, options.depth_cue);
    let background = grid::background_layer(options.grid, (w, h), options.background, camera);
    let bg_linear = options.background.map(srgb8_to_linear);

    // Each tile gathers its splats from every chunk, in chunk order, sorts
    // them front to back and composites them on its own.
    let pixels: Vec<Vec<[u8; 4]>> = (0..tiles.count())
        .into_par_iter()
        .map(|t| {
            let (list, order) = tile_splats(&binned, t);
            let rect = tiles.rect(t);
            composite_tile(&list, &order, cue, rect, w, background.as_ref(), bg_linear)
        })
        .collect();
    drop(binned);
    Ok(tiles.assemble(&pixels))
}

/// The picture cut into [`TILE`]-pixel tiles, `x` across and `y` down,
/// numbered row by row.
struct Tiles {
    x: u32,
    y: u32,
    width: u32,
    height: u32,
}

impl Tiles {
    fn count(&self) -> usize {
        (self.x * self.y) as usize
    }

    /// Tile `t`'s left, top, width and height, pixels.
    fn rect(&self, t: usize) -> (u32, u32, u32, u32) {
        let x0 = (t as u32 % self.x) * TILE;
        let y0 = (t as u32 / self.x) * TILE;
        (
            x0,
            y0,
            TILE.min(self.width - x0),
            TILE.min(self.height - y0),
        )
    }

    /// The picture from each tile's pixels (row by row within the tile).
    fn assemble(&self, tiles: &[Vec<[u8; 4]>]) -> RgbaImage {
        let mut img = RgbaImage::new(self.width, self.height);
        for (t, pixels) in tiles.iter().enumerate() {
            let (x0, y0, tw, _) = self.rect(t);
            for (k, px) in pixels.iter().enumerate() {
                let (dx, dy) = (k as u32 % tw, k as u32 / tw);
                img.put_pixel(x0 + dx, y0 + dy, image::Rgba(*px));
            }
        }
        img
    }
}

/// Projects and bins every particle, in fixed-size chunks in parallel: each
/// chunk's splats ordered by tile, then particle.
fn bin_points(
    points: &Points<'_>,
    camera: &Camera,
    options: &RenderOptions,
    tiles: &Tiles,
) -> Vec<Binned> {
    let n = points.len();
    // Fixed-size chunks (never a function of the thread count), large
    // enough that the per-chunk tile tables stay small beside the splats.
    let chunk = CHUNK.max(tiles.count() * 4);
    let chunks = n.div_ceil(chunk);
    (0..chunks)
        .into_par_iter()
        .map(|c| {
            bin_chunk(
                points,
                c * chunk..n.min((c + 1) * chunk),
                camera,
                options,
                tiles.x,
                tiles.y,
            )
        })
        .collect()
}

/// Tile `t`'s splats gathered from every chunk in chunk order, and the sort
/// keys that put them front to back.
fn tile_splats(binned: &[Binned], t: usize) -> (Vec<Entry>, Vec<u64>) {
    let list: Vec<Entry> = binned
        .iter()
        .flat_map(|b| &b.entries[b.starts[t] as usize..b.starts[t + 1] as usize])
        .copied()
        .collect();
    // `list` is in particle order, so (depth, position in `list`)
    // orders as (depth, particle index) and never ties: the
    // unstable sort has one possible result.
    let mut order: Vec<u64> = list
        .iter()
        .enumerate()
        .map(|(k, e)| sort_key(e.depth, k as u32))
        .collect();
    order.sort_unstable();
    (list, order)
}

/// Depth cue: brightness `1 − (depth − near) · per_metre`.
#[derive(Debug, Clone, Copy)]
struct Cue {
    near: f32,
    per_metre: f32,
}

impl Cue {
    /// The cue darkening the farthest of the `binned` splats by `depth_cue`.
    fn over(binned: &[Binned], depth_cue: f32) -> Cue {
        // Min and max are exact whatever the order: the shading is deterministic.
        let (near, far) = binned
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |a, b| {
                (a.0.min(b.depths.0), a.1.max(b.depths.1))
            });
        Cue {
            near,
            per_metre: if far > near {
                depth_cue / (far - near)
            } else {
                0.0
            },
        }
    }
}

/// Particles per binning task.
const CHUNK: usize = 16 * 1024;

/// A splat in a tile list, with its depth.
#[derive(Debug, Clone, Copy)]
struct Entry {
    depth: f32,
    splat: Splat,
}

/// One chunk's splats grouped by tile: tile `t` owns `entries[starts[t]..starts[t + 1]]`.
struct Binned {
    entries: Vec<Entry>,
    starts: Vec<u32>,
    /// Nearest and farthest depth of the chunk's splats.
    depths: (f32, f32),
}

/// The splat of particle `i`, or `None` when it is not drawn.
fn project_one(
    points: &Points<'_>,
    i: usize,
    camera: &Camera,
    options: &RenderOptions,
) -> Option<(f32, Splat)> {
    let (w, h) = (options.width, options.height);
    let p = camera.project(points.positions[i], w, h)?;
    let radius = points
        .radii
        .get(i)
        .copied()
        .unwrap_or(options.default_radius);
    if !radius.is_finite() {
        return None;
    }
    let r = (radius.max(0.0) * p.pixels_per_metre * options.point_size)
        .clamp(options.min_radius_px, options.max_radius_px);
    let splat = Splat {
        x: p.x,
        y: p.y,
        r,
        c: [0.0; 4],
    };
    let (_, outer) = splat.rim();
    if p.x + outer < 0.0 || p.y + outer < 0.0 || p.x - outer > w as f32 || p.y - outer > h as f32 {
        return None;
    }
    let c = points
        .colors
        .get(i)
        .copied()
        .unwrap_or(options.default_color);
    // `max` before `min` turns NaN into 0.
    let c = c.max(Vec4::ZERO).min(Vec4::ONE);
    let alpha = c.w * options.opacity;
    if alpha <= 0.0 {
        return None;
    }
    let k = alpha;
    Some((
        p.depth,
        Splat {
            c: [c.x * k, c.y * k, c.z * k, alpha],
            ..splat
        },
    ))
}

/// Projects particles `range` and sorts them into tiles (a counting sort,
/// so each tile keeps particle order). Projects twice, counting then
/// filling, rather than keeping the first pass: recomputing is cheaper than
/// the memory.
fn bin_chunk(
    points: &Points<'_>,
    range: std::ops::Range<usize>,
    camera: &Camera,
    options: &RenderOptions,
    tiles_x: u32,
    tiles_y: u32,
) -> Binned {
    let tile_count = (tiles_x * tiles_y) as usize;
    let tile = |v: f32, tiles: u32| (v.max(0.0) as u32 / TILE).min(tiles - 1);
    let visit = |f: &mut dyn FnMut(Entry, (u32, u32, u32, u32))| {
        for i in range.clone() {
            if let Some((depth, s)) = project_one(points, i, camera, options) {
                let (_, outer) = s.rim();
                let span = (
                    tile(s.x - outer, tiles_x),
                    tile(s.x + outer, tiles_x),
                    tile(s.y - outer, tiles_y),
                    tile(s.y + outer, tiles_y),
                );
                f(Entry { depth, splat: s }, span);
            }
        }
    };
    let mut starts = vec![0u32; tile_count + 1];
    let mut depths = (f32::INFINITY, f32::NEG_INFINITY);
    visit(&mut |e, (tx0, tx1, ty0, ty1)| {
        depths = (depths.0.min(e.depth), depths.1.max(e.depth));
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                starts[(ty * tiles_x + tx) as usize + 1] += 1;
            }
        }
    });
    for t in 0..tile_count {
        starts[t + 1] += starts[t];
    }
    let mut fill = starts.clone();
    let placeholder = Entry {
        depth: 0.0,
        splat: Splat {
            x: 0.0,
            y: 0.0,
            r: 0.0,
            c: [0.0; 4],
        },
    };
    let mut entries = vec![placeholder; starts[tile_count] as usize];
    visit(&mut |entry, (tx0, tx1, ty0, ty1)| {
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                let t = (ty * tiles_x + tx) as usize;
                entries[fill[t] as usize] = entry;
                fill[t] += 1;
            }
        }
    });
    Binned {
        entries,
        starts,
        depths,
    }
}

/// Front-to-back compositing of one tile's splats, `list[k]` for the
/// positions `k` in the low halves of `order`.
fn composite_tile(
    list: &[Entry],
    order: &[u64],
    cue: Cue,
    (x0, y0, tw, th): (u32, u32, u32, u32),
    width: u32,
    layer: Option<&grid::Layer>,
    bg_linear: [f32; 3],
) -> Vec<[u8; 4]> {
    let n = (tw * th) as usize;
    // Accumulated premultiplied colour and remaining transmittance.
    let mut acc = vec![[0.0f32, 0.0, 0.0, 1.0]; n];
    let mut opaque = 0usize;
    for &key in order {
        if opaque == n {
            break;
        }
        let Entry { depth, splat: s } = list[key as u32 as usize];
        // Premultiplied: scaling RGB alone darkens without thinning.
        let shade = 1.0 - (depth - cue.near) * cue.per_metre;
        let (inner, outer) = s.rim();
        let span = outer - inner;
        let lx0 = ((s.x - outer).floor().max(x0 as f32) as u32).max(x0);
        let ly0 = ((s.y - outer).floor().max(y0 as f32) as u32).max(y0);
        let lx1 = ((s.x + outer).ceil().min((x0 + tw) as f32) as u32).min(x0 + tw);
        let ly1 = ((s.y + outer).ceil().min((y0 + th) as f32) as u32).min(y0 + th);
        let outer2 = outer * outer;
        let inner2 = inner * inner;
        for py in ly0..ly1 {
            let dy = py as f32 + 0.5 - s.y;
            let row = ((py - y0) * tw) as usize;
            for px in lx0..lx1 {
                let dx = px as f32 + 0.5 - s.x;
                let d2 = dx * dx + dy * dy;
                if d2 >= outer2 {
                    continue;
                }
                let a = &mut acc[row + (px - x0) as usize];
                if a[3] < OPAQUE_T {
                    continue;
                }
                let cover = if d2 <= inner2 {
                    1.0
                } else {
                    let t = (d2.sqrt() - inner) / span;
                    1.0 - t * t * (3.0 - 2.0 * t)
                };
                let k = a[3] * cover;
                let ks = k * shade;
                a[0] += ks * s.c[0];
                a[1] += ks * s.c[1];
                a[2] += ks * s.c[2];
                a[3] -= k * s.c[3];
                if a[3] < OPAQUE_T {
                    opaque += 1;
                }
            }
        }
    }
    acc.iter()
        .enumerate()
        .map(|(k, a)| {
            let gx = x0 + k as u32 % tw;
            let gy = y0 + k as u32 / tw;
            let bg = layer.map_or(bg_linear, |l| l.at(gx, gy, width));
            // An untouched pixel encodes to exactly the background's bytes:
            // every 8-bit code survives decode → encode.
            let t = a[3].max(0.0);
            [
                linear_to_srgb8(a[0] + t * bg[0]),
                linear_to_srgb8(a[1] + t * bg[1]),
                linear_to_srgb8(a[2] + t * bg[2]),
                255,
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Projection, View};

    fn ortho(half_height: f32) -> Camera {
        Camera::look_at(
            Vec3::new(0.0, 0.0, 10.0),
            Vec3::ZERO,
            Vec3::Y,
            Projection::Orthographic { half_height },
        )
        .expect("valid camera")
    }

    fn opts(w: u32, h: u32) -> RenderOptions {
        RenderOptions {
            width: w,
            height: h,
            ..RenderOptions::default()
        }
    }

    fn rgb(img: &RgbaImage, x: u32, y: u32) -> [u8; 3] {
        let p = img.get_pixel(x, y).0;
        [p[0], p[1], p[2]]
    }

    #[test]
    fn a_single_particle_lands_at_its_projected_pixel() {
        // 2 m tall view over 100 px: 50 px per metre.
        let cam = ortho(1.0);
        let pos = [Vec3::new(0.5, -0.3, 0.0)];
        let col = [Vec4::new(1.0, 1.0, 1.0, 1.0)];
        let rad = [0.04]; // 2 px
        let o = opts(100, 100);
        let img = render(&Points::new(&pos, &col, &rad).expect("valid"), &cam, &o).expect("render");
        let p = cam.project(pos[0], 100, 100).expect("visible");
        assert_eq!((p.x, p.y), (75.0, 65.0));
        // Pixels (74,64), (75,64), (74,65), (75,65) share the centre: all full white.
        for (x, y) in [(74, 64), (75, 64), (74, 65), (75, 65)] {
            assert_eq!(rgb(&img, x, y), [255, 255, 255], "pixel {x},{y}");
        }
        // Every lit pixel lies within the splat's outer radius.
        let mut lit = 0;
        for (x, y, px) in img.enumerate_pixels() {
            if [px[0], px[1], px[2]] != o.background {
                lit += 1;
                let d = ((x as f32 + 0.5 - p.x).powi(2) + (y as f32 + 0.5 - p.y).powi(2)).sqrt();
                assert!(d < 2.0 * 1.2 + 0.375, "pixel {x},{y} lit at {d} px");
            }
            assert_eq!(px[3], 255);
        }
        // A 2 px disc covers about 4π ≈ 12.6 pixels.
        assert!((8..=24).contains(&lit), "{lit} pixels lit");
    }

    #[test]
    fn colours_come_through_srgb_encoded() {
        let cam = ortho(1.0);
        let pos = [Vec3::ZERO];
        // Linear 0.5 is sRGB code 188; 0.2 is 124; 0.0 is 0.
        let col = [Vec4::new(0.5, 0.2, 0.0, 1.0)];
        let img = render(
            &Points::new(&pos, &col, &[0.2]).expect("valid"),
            &cam,
            &opts(64, 64),
        )
        .expect("render");
        assert_eq!(rgb(&img, 32, 32), [188, 124, 0]);
        // Half alpha over black: linear 0.25 → 137.
        let col = [Vec4::new(0.5, 0.5, 0.5, 0.5)];
        let o = RenderOptions {
            background: [0, 0, 0],
            ..opts(64, 64)
        };
        let img =
            render(&Points::new(&pos, &col, &[0.2]).expect("valid"), &cam, &o).expect("render");
        assert_eq!(rgb(&img, 32, 32), [137, 137, 137]);
    }

    #[test]
    fn nearer_particles_cover_farther_ones_whatever_the_order() {
        let cam = ortho(1.0);
        let red = Vec4::new(1.0, 0.0, 0.0, 1.0);
        let blue = Vec4::new(0.0, 0.0, 1.0, 1.0);
        // Camera at +Z: z = 0.5 is nearer than z = -0.5.
        for (pos, col) in [
            (
                [Vec3::new(0.0, 0.0, 0.5), Vec3::new(0.0, 0.0, -0.5)],
                [red, blue],
            ),
            (
                [Vec3::new(0.0, 0.0, -0.5), Vec3::new(0.0, 0.0, 0.5)],
                [blue, red],
            ),
        ] {
            let img = render(
                &Points::new(&pos, &col, &[0.3, 0.3]).expect("valid"),
                &cam,
                &opts(64, 64),
            )
            .expect("render");
            assert_eq!(rgb(&img, 32, 32), [255, 0, 0]);
        }
    }

    #[test]
    fn tiny_particles_stay_visible() {
        let cam = ortho(100.0); // 0.32 px per metre at 64 px
        let pos = [Vec3::new(0.0, 0.0, 0.0)];
        let img = render(
            &Points::new(&pos, &[], &[1e-4]).expect("valid"),
            &cam,
            &opts(64, 64),
        )
        .expect("render");
        let o = RenderOptions::default();
        assert_ne!(rgb(&img, 32, 32), o.background);
        // And point_size scales splats up.
        let big = RenderOptions {
            point_size: 2000.0,
            ..opts(64, 64)
        };
        let img =
            render(&Points::new(&pos, &[], &[1e-2]).expect("valid"), &cam, &big).expect("render");
        assert_ne!(rgb(&img, 32 + 4, 32), o.background);
    }

    #[test]
    fn skipped_particles_leave_the_background_exact() {
        let cam = ortho(1.0);
        let pos = [
            Vec3::new(f32::NAN, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(50.0, 0.0, 0.0),
        ];
        let col = [Vec4::ONE, Vec4::new(1.0, 1.0, 1.0, 0.0), Vec4::ONE];
        let o = opts(40, 30);
        let img = render(&Points::new(&pos, &col, &[]).expect("valid"), &cam, &o).expect("render");
        assert!(img
            .pixels()
            .all(|p| [p[0], p[1], p[2]] == o.background && p[3] == 255));
    }

    #[test]
    fn output_is_identical_for_any_thread_count() {
        // A cloud dense enough to saturate pixels and cross tile borders.
        let n = 60_000;
        let pos: Vec<Vec3> = (0..n)
            .map(|i| {
                let f = i as f32;
                Vec3::new(
                    (f * 0.618).sin() * 0.9,
                    (f * 0.377).cos() * 0.7,
                    (f * 0.131).sin(),
                )
            })
            .collect();
        let col: Vec<Vec4> = (0..n)
            .map(|i| Vec4::new((i % 7) as f32 / 6.0, 0.5, (i % 3) as f32 / 2.0, 0.35))
            .collect();
        let rad: Vec<f32> = (0..n).map(|i| 0.005 + (i % 5) as f32 * 0.004).collect();
        let points = Points::new(&pos, &col, &rad).expect("valid");
        let b = points.bounds().expect("points");
        let cam = Camera::fit(View::Perspective, b, 4.0 / 3.0, 0.05);
        let o = RenderOptions {
            grid: Some(Grid::for_bounds(b)),
            ..opts(320, 240)
        };
        let images: Vec<Vec<u8>> = [1, 2, 3, 8]
            .iter()
            .map(|&threads| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .expect("thread pool");
                pool.install(|| render(&points, &cam, &o).expect("render").into_raw())
            })
            .collect();
        for img in &images[1..] {
            assert!(img == &images[0]);
        }
        // Not trivially equal: the cloud is drawn.
        let lit = images[0]
            .chunks_exact(4)
            .filter(|p| p[..3] != o.background)
            .count();
        assert!(lit > 320 * 240 / 10, "{lit} pixels lit");
    }

    #[test]
    fn auto_framing_draws_every_point_inside_the_picture() {
        let pos = [
            Vec3::new(-3.0, 0.2, 1.0),
            Vec3::new(4.0, 2.5, -2.0),
            Vec3::new(0.5, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 3.0),
        ];
        let points = Points::new(&pos, &[], &[]).expect("valid");
        let b = points.bounds().expect("points");
        for view in View::ALL {
            let o = opts(160, 90);
            let cam = Camera::fit(view, b, 160.0 / 90.0, 0.05);
            for q in pos {
                let p = cam.project(q, 160, 90).expect("in front");
                assert!(
                    (0.0..160.0).contains(&p.x) && (0.0..90.0).contains(&p.y),
                    "{view}"
                );
                // And the drawn picture has the splat there.
                let img = render(
                    &Points::new(&[q], &[Vec4::ONE], &[]).expect("valid"),
                    &cam,
                    &o,
                )
                .expect("render");
                assert_ne!(rgb(&img, p.x as u32, p.y as u32), o.background, "{view}");
            }
        }
    }

    #[test]
    fn length_mismatches_and_bad_options_are_errors() {
        let pos = [Vec3::ZERO; 3];
        assert!(matches!(
            Points::new(&pos, &[Vec4::ONE; 2], &[]),
            Err(PreviewError::LengthMismatch {
                what: "colours",
                len: 2,
                positions: 3
            })
        ));
        assert!(Points::new(&pos, &[], &[0.1; 4]).is_err());
        let points = Points::positions(&pos).expect("valid");
        for bad in [
            RenderOptions {
                width: 0,
                ..RenderOptions::default()
            },
            RenderOptions {
                point_size: f32::NAN,
                ..RenderOptions::default()
            },
            RenderOptions {
                point_size: -1.0,
                ..RenderOptions::default()
            },
            RenderOptions {
                min_radius_px: 0.0,
                ..RenderOptions::default()
            },
            RenderOptions {
                default_radius: f32::INFINITY,
                ..RenderOptions::default()
            },
        ] {
            assert!(matches!(
                render(&points, &ortho(1.0), &bad),
                Err(PreviewError::InvalidOption(_))
            ));
        }
    }

    #[test]
    fn sort_keys_order_by_depth_then_index() {
        let mut keys = [
            sort_key(1.0, 0),
            sort_key(-2.0, 5),
            sort_key(0.5, 9),
            sort_key(-0.5, 1),
            sort_key(0.5, 3),
        ];
        keys.sort_unstable();
        let decoded: Vec<u32> = keys.iter().map(|k| *k as u32).collect();
        assert_eq!(decoded, [5, 1, 3, 9, 0]);
    }
}
