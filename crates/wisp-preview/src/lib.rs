//! wisp-preview — quick pictures of particles without Blender.
//!
//! A splat renderer for the positions, linear RGBA colours and radii that
//! wisp's solver and cache readers hold, and the encoders that turn its
//! pictures into files people can look at. It does no file IO: encoders
//! write to any [`std::io::Write`].
//!
//! - [`render`]: soft round splats, one per particle, sized from the
//!   particle's projected radius (× [`RenderOptions::point_size`], never
//!   below about a pixel), sorted by depth and composited front to back in
//!   linear light over the background, then sRGB-encoded. Parallel over
//!   32-pixel tiles; **the bytes are identical for any thread count**.
//! - [`Camera`]: orthographic [`View`]s along the axes (front: from +Z,
//!   +Y up) and a perspective three-quarter view, framed automatically on
//!   a [`Bounds`] with [`Camera::fit`], or placed with [`Camera::look_at`].
//! - [`Grid`]: an optional faint ground grid with tinted axes behind the particles.
//! - [`ContactSheet`]: frames in a grid, each labelled with its number.
//! - [`write_png`] and [`GifWriter`] (animated, frame by frame, with exact
//!   background colours and the true frame rate on average).
//!
//! ```
//! use wisp_preview::{render, write_png, Camera, Points, RenderOptions, View};
//! use glam::{Vec3, Vec4};
//!
//! # fn main() -> Result<(), wisp_preview::PreviewError> {
//! let positions: Vec<Vec3> = (0..1000)
//!     .map(|i| { let a = i as f32 * 0.1; Vec3::new(a.cos(), i as f32 / 500.0, a.sin()) })
//!     .collect();
//! let colors = vec![Vec4::new(1.0, 0.55, 0.2, 1.0); positions.len()];
//! let radii = vec![0.02; positions.len()];
//! let points = Points::new(&positions, &colors, &radii)?;
//! let options = RenderOptions { width: 320, height: 240, ..RenderOptions::default() };
//! let bounds = points.bounds().expect("some points");
//! let camera = Camera::fit(View::Perspective, bounds, 320.0 / 240.0, 0.05);
//! let picture = render(&points, &camera, &options)?;
//! let mut png = Vec::new();
//! write_png(&picture, &mut png)?;
//! assert_eq!(picture.dimensions(), (320, 240));
//! # Ok(())
//! # }
//! ```

#![cfg_attr(test, allow(clippy::unwrap_used))]

mod camera;
mod color;
mod encode;
mod font;
mod grid;
mod render;
mod sheet;

pub use camera::{Bounds, Camera, Projected, Projection, View, DEFAULT_FOV_Y, DEFAULT_MARGIN};
pub use color::{linear_to_srgb8, srgb8_to_linear};
pub use encode::{write_png, GifWriter};
pub use font::{draw_text, text_height, text_width};
pub use grid::Grid;
/// The `image` crate, whose [`RgbaImage`] the renderer returns.
pub use image;
pub use image::RgbaImage;
pub use render::{render, Points, RenderOptions};
pub use sheet::{evenly_spaced, label_picture, ContactSheet, SheetLayout};

/// Everything that can go wrong drawing or encoding a preview.
#[derive(Debug, thiserror::Error)]
pub enum PreviewError {
    /// A per-particle slice whose length differs from the positions'.
    #[error("{len} {what} for {positions} positions")]
    LengthMismatch {
        /// Which slice (`"colours"` or `"radii"`).
        what: &'static str,
        /// Its length.
        len: usize,
        /// The number of positions.
        positions: usize,
    },
    /// An option out of range, named in the message.
    #[error("{0}")]
    InvalidOption(String),
    /// A camera that cannot see anything.
    #[error("camera: {0}")]
    InvalidCamera(String),
    /// PNG encoding or writing failed.
    #[error("writing PNG: {0}")]
    Png(#[source] image::ImageError),
    /// GIF encoding or writing failed.
    #[error("writing GIF: {0}")]
    Gif(#[source] gif::EncodingError),
}
