//! Images as flat shapes: the pixels that pass a threshold, with their colours.
//!
//! A pixel qualifies when `alpha × luma` (or `alpha × (1 − luma)` with
//! `invert`) is greater than `threshold`, where luma is the Rec. 709 weighted
//! sum of the stored (sRGB-encoded) channels in [0, 1], so a threshold of 0.5
//! splits at perceptual mid-grey. The shape is the union of the qualifying
//! pixels' squares, `width` metres wide in total, centred on `center` in the
//! plane `z = center.z` with the image's top row at +Y. Colours are linear RGBA
//! (sRGB decoded; alpha as stored).
//!
//! The signed distance is exact for the union of squares: qualifying pixels are
//! merged into horizontal runs (rectangles) and distances are taken to the
//! nearest run, or from inside to the nearest non-qualifying run or the image
//! border, through a BVH.

use crate::bvh::{Aabb, Bvh};
use crate::{finite, finite3, rng::Stream, Shape, ShapeError};
use glam::{DVec2, DVec3, Vec3, Vec4};

/// How an image becomes a shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageOptions {
    /// Width of the whole image, m (the height follows the aspect ratio). Default 1.
    pub width: f32,
    /// Where the image centre is placed, m. Default origin.
    pub center: Vec3,
    /// Pixels with `alpha × luma` above this (0–1) are in the shape. Default 0.5.
    pub threshold: f32,
    /// Use `alpha × (1 − luma)` instead: dark pixels form the shape. Default false.
    pub invert: bool,
    /// Extrusion thickness, m; 0 keeps the image flat. Default 0.
    pub depth: f32,
}

impl Default for ImageOptions {
    fn default() -> Self {
        ImageOptions {
            width: 1.0,
            center: Vec3::ZERO,
            threshold: 0.5,
            invert: false,
            depth: 0.0,
        }
    }
}

/// One qualifying pixel: its centre and colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelPoint {
    /// Pixel centre, m.
    pub position: Vec3,
    /// Linear RGBA.
    pub color: Vec4,
    /// Column, from the left.
    pub x: u32,
    /// Row, from the top.
    pub y: u32,
}

/// The shape of an image's qualifying pixels.
#[derive(Debug, Clone)]
pub struct ImageShape {
    width_px: u32,
    height_px: u32,
    mask: Vec<bool>,
    colors: Vec<Vec4>,
    /// Row-major indices of the qualifying pixels.
    filled: Vec<u32>,
    /// Pixel side, m.
    pixel: f64,
    /// Local coordinates of the image's top-left corner.
    top_left: DVec2,
    center: DVec3,
    depth: f64,
    runs_in: Vec<Aabb>,
    runs_out: Vec<Aabb>,
    bvh_in: Bvh,
    bvh_out: Bvh,
    tol: f64,
}

#[inline]
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Most pixels an image shape may have (64 Mi: 2 GiB while decoding).
pub const MAX_PIXELS: u64 = 1 << 26;

impl ImageShape {
    /// Decode PNG or JPEG (or GIF) bytes and build the shape.
    ///
    /// Errors: undecodable bytes, more than [`MAX_PIXELS`] pixels, an empty image, non-finite or non-positive
    /// width, a threshold outside [0, 1], or no qualifying pixel.
    pub fn from_bytes(bytes: &[u8], opts: &ImageOptions) -> Result<ImageShape, ShapeError> {
        // Decoding keeps 16 B (RGBA f32) per pixel twice over: a small file
        // claiming huge dimensions must be refused from its header.
        let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| ShapeError::Image(e.to_string()))?;
        if let Ok((w, h)) = reader.into_dimensions() {
            if w as u64 * h as u64 > MAX_PIXELS {
                return Err(ShapeError::Image(format!(
                    "{w}x{h} pixels is more than the {MAX_PIXELS} an image shape may have"
                )));
            }
        }
        let img = image::load_from_memory(bytes).map_err(|e| ShapeError::Image(e.to_string()))?;
        let rgba = img.to_rgba32f();
        let (w, h) = rgba.dimensions();
        let pixels: Vec<[f32; 4]> = rgba.pixels().map(|p| p.0).collect();
        Self::from_rgba(w, h, &pixels, opts)
    }

    /// Build from raw pixels: `w × h` sRGB-encoded RGBA values in [0, 1],
    /// row-major from the top-left.
    pub fn from_rgba(
        w: u32,
        h: u32,
        pixels: &[[f32; 4]],
        opts: &ImageOptions,
    ) -> Result<ImageShape, ShapeError> {
        check_options(opts)?;
        if w == 0 || h == 0 || pixels.len() != w as usize * h as usize {
            return Err(ShapeError::Image(format!(
                "{w}x{h} image with {} pixel values",
                pixels.len()
            )));
        }
        let (mask, colors, filled) = classify(pixels, opts);
        if filled.is_empty() {
            return Err(ShapeError::EmptyImage {
                width: w,
                height: h,
                threshold: opts.threshold,
                invert: opts.invert,
            });
        }
        let pixel = opts.width as f64 / w as f64;
        let top_left = DVec2::new(-0.5 * opts.width as f64, 0.5 * pixel * h as f64);
        let (runs_in, runs_out) = mask_runs(&mask, w as usize, pixel, top_left);
        let bvh_in = Bvh::build(&runs_in);
        let bvh_out = Bvh::build(&runs_out);
        let center = opts.center.as_dvec3();
        let scale = (opts.width as f64)
            .max(pixel * h as f64)
            .max(center.abs().max_element());
        Ok(ImageShape {
            width_px: w,
            height_px: h,
            mask,
            colors,
            filled,
            pixel,
            top_left,
            center,
            depth: opts.depth as f64,
            runs_in,
            runs_out,
            bvh_in,
            bvh_out,
            tol: scale * 4.0 * f32::EPSILON as f64,
        })
    }

    /// Image size in pixels (width, height).
    pub fn pixel_size(&self) -> (u32, u32) {
        (self.width_px, self.height_px)
    }

    /// Number of qualifying pixels.
    pub fn pixel_count(&self) -> usize {
        self.filled.len()
    }

    fn pixel_center(&self, i: u32) -> Vec3 {
        let (x, y) = (i % self.width_px, i / self.width_px);
        let q = self.top_left
            + DVec2::new(
                (x as f64 + 0.5) * self.pixel,
                -(y as f64 + 0.5) * self.pixel,
            );
        (self.center + q.extend(0.0)).as_vec3()
    }

    /// One point per qualifying pixel (its centre, at z = center.z) with its
    /// colour, row by row from the top-left: "one particle per pixel".
    pub fn pixel_points(&self) -> Vec<PixelPoint> {
        self.filled
            .iter()
            .map(|&i| PixelPoint {
                position: self.pixel_center(i),
                color: self.colors[i as usize],
                x: i % self.width_px,
                y: i / self.width_px,
            })
            .collect()
    }

    /// The pixel (column, row) under local point `q`, if inside the image.
    fn pixel_at(&self, q: DVec2) -> Option<usize> {
        let fx = (q.x - self.top_left.x) / self.pixel;
        let fy = (self.top_left.y - q.y) / self.pixel;
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.width_px as f64 && fy < self.height_px as f64) {
            return None;
        }
        Some(fy as usize * self.width_px as usize + fx as usize)
    }

    fn nearest(bvh: &Bvh, rects: &[Aabb], q: DVec2) -> f64 {
        let q3 = q.extend(0.0);
        bvh.nearest(q3, |id| rects[id as usize].dist2(q3))
            .map_or(f64::INFINITY, |(_, d2)| d2.sqrt())
    }

    fn signed_distance_2d(&self, q: DVec2) -> f64 {
        match self.pixel_at(q) {
            Some(i) if self.mask[i] => {
                // Inside: to the nearest non-qualifying pixel or the image border.
                let br = self.top_left
                    + DVec2::new(self.width_px as f64, -(self.height_px as f64)) * self.pixel;
                let border = (q.x - self.top_left.x)
                    .min(br.x - q.x)
                    .min(self.top_left.y - q.y)
                    .min(q.y - br.y);
                -Self::nearest(&self.bvh_out, &self.runs_out, q).min(border)
            }
            _ => Self::nearest(&self.bvh_in, &self.runs_in, q),
        }
    }
}

/// The options' numbers: finite, a positive width, a threshold in [0, 1]
/// and a non-negative depth.
fn check_options(opts: &ImageOptions) -> Result<(), ShapeError> {
    finite("image width", opts.width)?;
    finite("image threshold", opts.threshold)?;
    finite("image depth", opts.depth)?;
    finite3("image center", opts.center)?;
    if opts.width <= 0.0 {
        return Err(ShapeError::InvalidParameter {
            what: "image width",
            expected: "> 0",
            got: opts.width as f64,
        });
    }
    if !(0.0..=1.0).contains(&opts.threshold) {
        return Err(ShapeError::InvalidParameter {
            what: "image threshold",
            expected: "in [0, 1]",
            got: opts.threshold as f64,
        });
    }
    if opts.depth < 0.0 {
        return Err(ShapeError::InvalidParameter {
            what: "image depth",
            expected: ">= 0",
            got: opts.depth as f64,
        });
    }
    Ok(())
}

/// Per pixel, whether it passes the threshold and its linear colour, and
/// the indices of those that pass.
fn classify(pixels: &[[f32; 4]], opts: &ImageOptions) -> (Vec<bool>, Vec<Vec4>, Vec<u32>) {
    let mut mask = Vec::with_capacity(pixels.len());
    let mut colors = Vec::with_capacity(pixels.len());
    let mut filled = Vec::new();
    for (i, px) in pixels.iter().enumerate() {
        let [r, g, b, a] = px.map(|c| {
            if c.is_finite() {
                c.clamp(0.0, 1.0)
            } else {
                0.0
            }
        });
        let luma = 0.2126 * r + 0.7152 * g + 0.0722 * b;
        let v = a * if opts.invert { 1.0 - luma } else { luma };
        let on = v > opts.threshold;
        mask.push(on);
        if on {
            filled.push(i as u32);
        }
        colors.push(Vec4::new(
            srgb_to_linear(r),
            srgb_to_linear(g),
            srgb_to_linear(b),
            a,
        ));
    }
    (mask, colors, filled)
}

/// Horizontal runs of equal mask value in rows of `w` pixels, as rectangles
/// (`pixel` metres square, the image's top left at `top_left`): those of
/// filled pixels, then those of empty ones.
fn mask_runs(mask: &[bool], w: usize, pixel: f64, top_left: DVec2) -> (Vec<Aabb>, Vec<Aabb>) {
    // Horizontal runs of equal mask value, as rectangles.
    let (mut runs_in, mut runs_out) = (Vec::new(), Vec::new());
    for (y, row) in mask.chunks_exact(w).enumerate() {
        let mut x0 = 0;
        while x0 < row.len() {
            let mut x1 = x0;
            while x1 < row.len() && row[x1] == row[x0] {
                x1 += 1;
            }
            let min = top_left + DVec2::new(x0 as f64 * pixel, -((y + 1) as f64) * pixel);
            let max = top_left + DVec2::new(x1 as f64 * pixel, -(y as f64) * pixel);
            let b = Aabb {
                min: min.extend(0.0),
                max: max.extend(0.0),
            };
            if row[x0] {
                runs_in.push(b);
            } else {
                runs_out.push(b);
            }
            x0 = x1;
        }
    }
    (runs_in, runs_out)
}

impl Shape for ImageShape {
    fn contains(&self, p: Vec3) -> bool {
        let d = p.as_dvec3() - self.center;
        if d.z.abs() > self.depth * 0.5 + self.tol {
            return false;
        }
        let q = d.truncate();
        self.pixel_at(q).is_some_and(|i| self.mask[i])
            || Self::nearest(&self.bvh_in, &self.runs_in, q) <= self.tol
    }

    /// Exact; flat images follow the flat-shape convention of [`Shape::signed_distance`].
    fn signed_distance(&self, p: Vec3) -> f32 {
        let d = p.as_dvec3() - self.center;
        let d2 = self.signed_distance_2d(d.truncate());
        let dz = d.z.abs() - self.depth * 0.5;
        crate::planar::extruded_distance(d2, dz, self.depth) as f32
    }

    fn bounds(&self) -> (Vec3, Vec3) {
        let (lo, hi) = self.runs_in.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(a, b), r| (a.min(r.min), b.max(r.max)),
        );
        let h = DVec3::new(0.0, 0.0, self.depth * 0.5);
        (
            (self.center + lo - h).as_vec3(),
            (self.center + hi + h).as_vec3(),
        )
    }

    fn measure(&self) -> f32 {
        let area = self.filled.len() as f64 * self.pixel * self.pixel;
        if self.depth > 0.0 {
            (area * self.depth) as f32
        } else {
            area as f32
        }
    }

    fn dimension(&self) -> u8 {
        if self.depth > 0.0 {
            3
        } else {
            2
        }
    }

    fn uniform_point(&self, seed: u64, index: u64) -> Vec3 {
        let mut s = Stream::new(seed, index);
        let k = ((s.uniform() * self.filled.len() as f64) as usize).min(self.filled.len() - 1);
        let i = self.filled[k];
        let (x, y) = ((i % self.width_px) as f64, (i / self.width_px) as f64);
        let q = self.top_left
            + DVec2::new(
                (x + s.uniform()) * self.pixel,
                -(y + s.uniform()) * self.pixel,
            );
        let z = if self.depth > 0.0 {
            (s.uniform() - 0.5) * self.depth
        } else {
            0.0
        };
        (self.center + q.extend(z)).as_vec3()
    }

    fn color_at(&self, p: Vec3) -> Option<Vec4> {
        let q = (p.as_dvec3() - self.center).truncate();
        // Clamp to the image so boundary points still get their pixel's colour.
        let fx = ((q.x - self.top_left.x) / self.pixel).clamp(0.0, self.width_px as f64 - 1.0);
        let fy = ((self.top_left.y - q.y) / self.pixel).clamp(0.0, self.height_px as f64 - 1.0);
        Some(self.colors[fy as usize * self.width_px as usize + fx as usize])
    }
}
