//! The ground grid and axes drawn behind the particles: a hint of scale and
//! orientation, faint enough not to compete with them.

use glam::Vec3;

use crate::camera::{Bounds, Camera, Projection};
use crate::color::srgb8_to_linear;

/// A square grid with lines every `spacing` metres, and the three world axes
/// tinted as in Blender (X red, Y green, Z blue).
///
/// Orthographic views draw it in the coordinate plane facing the camera
/// (XY for front, YZ for side, XZ for top) over the whole picture; the
/// perspective view draws it on the ground plane `y = ground_y` over
/// `min_xz .. max_xz`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Distance between lines, metres (> 0).
    pub spacing: f32,
    /// Height of the ground plane in perspective, metres.
    pub ground_y: f32,
    /// Smallest x and z of the ground grid in perspective, metres.
    pub min_xz: [f32; 2],
    /// Largest x and z of the ground grid in perspective, metres.
    pub max_xz: [f32; 2],
}

/// The "nice" number (1, 2 or 5 × 10ⁿ) nearest above `x`.
fn nice_step(x: f32) -> f32 {
    if !(x > 0.0 && x.is_finite()) {
        return 1.0;
    }
    let p = 10f32.powf(x.log10().floor());
    let m = x / p;
    let m = if m <= 1.0 {
        1.0
    } else if m <= 2.0 {
        2.0
    } else if m <= 5.0 {
        5.0
    } else {
        10.0
    };
    m * p
}

impl Grid {
    /// A grid for a scene occupying `bounds`: about eight lines across its
    /// largest side, at a round spacing, on the ground `y = 0` when the scene
    /// stands on it (its bottom within a tenth of its size of 0, or up to half
    /// its size above) and under the scene's bottom otherwise.
    pub fn for_bounds(bounds: Bounds) -> Self {
        let size = bounds.size().max_element().max(1e-3);
        let spacing = nice_step(size / 8.0);
        let bottom = bounds.min.y;
        let ground_y = if bottom >= -0.1 * size && bottom <= 0.5 * size {
            0.0
        } else {
            bottom
        };
        let snap_lo = |v: f32| ((v / spacing).floor() - 1.0) * spacing;
        let snap_hi = |v: f32| ((v / spacing).ceil() + 1.0) * spacing;
        Self {
            spacing,
            ground_y,
            min_xz: [snap_lo(bounds.min.x), snap_lo(bounds.min.z)],
            max_xz: [snap_hi(bounds.max.x), snap_hi(bounds.max.z)],
        }
    }
}

/// The background with the grid drawn in, linear RGB per pixel.
pub(crate) struct Layer {
    pixels: Vec<[f32; 3]>,
}

impl Layer {
    pub(crate) fn at(&self, x: u32, y: u32, width: u32) -> [f32; 3] {
        self.pixels[(y * width + x) as usize]
    }
}

/// Line colours, sRGB: minor lines, then the X, Y and Z axes.
const MINOR: [u8; 3] = [40, 44, 54];
const AXES: [[u8; 3]; 3] = [[120, 52, 56], [64, 112, 60], [56, 76, 132]];

/// How many lines a grid may draw per direction; past this, spacing doubles.
const MAX_LINES: i64 = 400;

/// The background layer (`background` over `size` pixels with `grid` drawn
/// in), or `None` when there is no grid (the flat background colour is used
/// directly).
pub(crate) fn background_layer(
    grid: Option<Grid>,
    size: (u32, u32),
    background: [u8; 3],
    camera: &Camera,
) -> Option<Layer> {
    let grid = grid?;
    if !(grid.spacing > 0.0 && grid.spacing.is_finite()) {
        return None;
    }
    let (w, h) = size;
    let bg = background.map(srgb8_to_linear);
    let mut layer = Layer {
        pixels: vec![bg; (w * h) as usize],
    };
    let plane = grid_plane(&grid, camera, size);
    let mut spacing = grid.spacing;
    let lines = |s: f32, (a, b): (f32, f32)| ((b - a) / s) as i64;
    while lines(spacing, plane.ranges[0]).max(lines(spacing, plane.ranges[1])) > MAX_LINES {
        spacing *= 2.0;
    }
    draw_lines(&mut layer, camera, size, &plane, spacing);
    Some(layer)
}

/// The plane a grid is drawn in: the axis it is perpendicular to, its
/// offset along that axis, and the ranges of its two in-plane axes (in the
/// order of [`in_plane`]).
struct GridPlane {
    normal: usize,
    offset: f32,
    ranges: [(f32, f32); 2],
}

/// The ground plane of the grid in perspective; in orthographic views the
/// coordinate plane facing the camera, over the part the picture shows.
fn grid_plane(grid: &Grid, camera: &Camera, (w, h): (u32, u32)) -> GridPlane {
    match camera.projection() {
        Projection::Perspective { .. } => GridPlane {
            normal: 1,
            offset: grid.ground_y,
            ranges: [
                (grid.min_xz[0], grid.max_xz[0]),
                (grid.min_xz[1], grid.max_xz[1]),
            ],
        },
        Projection::Orthographic { half_height } => {
            let f = camera.forward().abs();
            let normal = if f.x >= f.y && f.x >= f.z {
                0
            } else if f.y >= f.z {
                1
            } else {
                2
            };
            let half_width = half_height * w as f32 / h as f32;
            // The picture's corners on the plane through the origin.
            let centre = camera.eye() - camera.forward() * camera.eye().dot(camera.forward());
            let mut lo = [f32::MAX; 3];
            let mut hi = [f32::MIN; 3];
            for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                let c =
                    centre + camera.right() * (sx * half_width) + camera.up() * (sy * half_height);
                for k in 0..3 {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            let axes = in_plane(normal);
            GridPlane {
                normal,
                offset: 0.0,
                ranges: [(lo[axes[0]], hi[axes[0]]), (lo[axes[1]], hi[axes[1]])],
            }
        }
    }
}

/// Draws the lines of `plane` every `spacing` metres: minor lines first,
/// the axes over them.
fn draw_lines(
    layer: &mut Layer,
    camera: &Camera,
    size: (u32, u32),
    plane: &GridPlane,
    spacing: f32,
) {
    let GridPlane {
        normal,
        offset,
        ranges,
    } = *plane;
    let axes = in_plane(normal);
    let minor = MINOR.map(srgb8_to_linear);
    for pass in [false, true] {
        for (i, &along) in axes.iter().enumerate() {
            // Lines running along `along`, at multiples of `spacing` of the other axis.
            let across = axes[1 - i];
            let (lo, hi) = ranges[1 - i];
            let (from, to) = ranges[i];
            let k0 = (lo / spacing).ceil() as i64;
            let k1 = (hi / spacing).floor() as i64;
            for k in k0..=k1 {
                let is_axis = k == 0;
                if is_axis != pass {
                    continue;
                }
                let v = k as f32 * spacing;
                let mut a = Vec3::ZERO;
                let mut b = Vec3::ZERO;
                a[normal] = offset;
                b[normal] = offset;
                a[across] = v;
                b[across] = v;
                a[along] = from;
                b[along] = to;
                // The axis line on the ground is a world axis only when the ground is at 0.
                let color = if is_axis && offset == 0.0 {
                    AXES[along].map(srgb8_to_linear)
                } else {
                    minor
                };
                draw_segment(layer, camera, size, a, b, color);
            }
        }
    }
}

/// The two axes spanning the plane perpendicular to `normal`.
fn in_plane(normal: usize) -> [usize; 2] {
    match normal {
        0 => [1, 2],
        1 => [0, 2],
        _ => [0, 1],
    }
}

/// An antialiased one-pixel line from `a` to `b` (world), clipped to the
/// near plane and the picture.
fn draw_segment(
    layer: &mut Layer,
    camera: &Camera,
    (w, h): (u32, u32),
    a: Vec3,
    b: Vec3,
    color: [f32; 3],
) {
    let (mut ca, mut cb) = (camera.to_camera(a), camera.to_camera(b));
    if let Projection::Perspective { near, .. } = camera.projection() {
        let near = near * 1.001;
        if ca.z < near && cb.z < near {
            return;
        }
        let t_at = |p: Vec3, q: Vec3| (near - p.z) / (q.z - p.z);
        if ca.z < near {
            ca = ca + (cb - ca) * t_at(ca, cb);
        } else if cb.z < near {
            cb = cb + (ca - cb) * t_at(cb, ca);
        }
    }
    let (wf, hf) = (w as f32, h as f32);
    let (Some(pa), Some(pb)) = (
        camera.project_camera(ca, wf, hf),
        camera.project_camera(cb, wf, hf),
    ) else {
        return;
    };
    let (mut x0, mut y0, mut x1, mut y1) = (pa.x, pa.y, pb.x, pb.y);
    let steep = (y1 - y0).abs() > (x1 - x0).abs();
    if steep {
        std::mem::swap(&mut x0, &mut y0);
        std::mem::swap(&mut x1, &mut y1);
    }
    if x0 > x1 {
        std::mem::swap(&mut x0, &mut x1);
        std::mem::swap(&mut y0, &mut y1);
    }
    // Major axis extent of the picture after the swap.
    let (major, minor) = if steep { (hf, wf) } else { (wf, hf) };
    let slope = if x1 > x0 { (y1 - y0) / (x1 - x0) } else { 0.0 };
    let start = x0.max(0.0).floor() as i64;
    let end = x1.min(major).ceil() as i64;
    for i in start..end {
        let c = i as f32 + 0.5;
        if c < x0 || c > x1 {
            continue;
        }
        let y = y0 + slope * (c - x0) - 0.5;
        let j = y.floor();
        let frac = y - j;
        for (row, cover) in [(j, 1.0 - frac), (j + 1.0, frac)] {
            if row < 0.0 || row >= minor || cover <= 0.0 {
                continue;
            }
            let (px, py) = if steep {
                (row as u32, i as u32)
            } else {
                (i as u32, row as u32)
            };
            let p = &mut layer.pixels[(py * w + px) as usize];
            for k in 0..3 {
                p[k] += (color[k] - p[k]) * cover;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::View;
    use crate::color::linear_to_srgb8;

    /// The default background of `RenderOptions`.
    const BACKGROUND: [u8; 3] = [14, 16, 22];

    #[test]
    fn nice_steps_are_round() {
        assert_eq!(nice_step(0.3), 0.5);
        assert_eq!(nice_step(1.0), 1.0);
        assert_eq!(nice_step(1.7), 2.0);
        assert!((nice_step(0.031) - 0.05).abs() < 1e-6);
        assert_eq!(nice_step(7.0), 10.0);
    }

    #[test]
    fn front_view_draws_the_ground_line_at_y_zero() {
        let bounds = Bounds {
            min: Vec3::new(-1.0, 0.0, -1.0),
            max: Vec3::new(1.0, 2.0, 1.0),
        };
        let cam = Camera::fit(View::Front, bounds, 1.0, 0.1);
        let layer = background_layer(Some(Grid::for_bounds(bounds)), (100, 100), BACKGROUND, &cam)
            .expect("grid");
        let p = cam
            .project(Vec3::new(0.5, 0.0, 0.0), 100, 100)
            .expect("visible");
        let row = p.y.floor() as u32;
        let col = 80;
        let code = |x, y| layer.at(x, y, 100).map(linear_to_srgb8);
        // The X axis (red) crosses the picture at the ground's row.
        let on = code(col, row);
        assert!(on[0] > on[1] && on[0] > BACKGROUND[0] + 20, "{on:?}");
        // Halfway between grid lines is plain background.
        let spacing_px = Grid::for_bounds(bounds).spacing * p.pixels_per_metre;
        let off = code(col, (p.y - spacing_px * 0.5) as u32);
        assert_eq!(off, BACKGROUND);
    }

    #[test]
    fn perspective_grid_lies_on_the_ground_under_the_scene() {
        let bounds = Bounds {
            min: Vec3::new(-1.0, 0.5, -1.0),
            max: Vec3::new(1.0, 2.0, 1.0),
        };
        let g = Grid::for_bounds(bounds);
        assert_eq!(g.ground_y, 0.0);
        assert!(g.min_xz[0] < -1.0 && g.max_xz[1] > 1.0);
        let high = Bounds {
            min: Vec3::new(-1.0, 50.0, -1.0),
            max: Vec3::new(1.0, 52.0, 1.0),
        };
        assert_eq!(Grid::for_bounds(high).ground_y, 50.0);
        let cam = Camera::fit(View::Perspective, bounds, 1.0, 0.1);
        let layer = background_layer(Some(g), (120, 120), BACKGROUND, &cam).expect("grid");
        let lit = layer
            .pixels
            .iter()
            .filter(|p| p.map(linear_to_srgb8) != BACKGROUND)
            .count();
        assert!(lit > 300, "{lit} grid pixels");
    }
}
