//! Encoders onto any `Write`: PNG through `image`, animated GIF through
//! `gif` (the encoder `image` itself uses) with a palette per frame.

use std::io::Write;

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ImageEncoder, RgbaImage};

use crate::PreviewError;

/// Encodes `img` as an 8-bit RGBA PNG into `writer`.
///
/// # Errors
/// [`PreviewError::Png`] when encoding or writing fails.
pub fn write_png<W: Write>(img: &RgbaImage, writer: W) -> Result<(), PreviewError> {
    PngEncoder::new_with_quality(writer, CompressionType::Default, FilterType::Adaptive)
        .write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::Rgba8,
        )
        .map_err(PreviewError::Png)
}

/// An animated GIF written frame by frame: memory stays at one frame
/// whatever the length. Loops forever.
///
/// GIF delays are whole hundredths of a second; frame `i` lasts
/// `round((i+1)·100/fps) − round(i·100/fps)` of them, so the animation
/// keeps the true rate on average (24 fps alternates 4 and 5), and at least
/// 2, because browsers slow shorter delays down to 10.
pub struct GifWriter<W: Write> {
    encoder: gif::Encoder<W>,
    size: (u16, u16),
    fps: f64,
    frames: u64,
}

impl<W: Write> GifWriter<W> {
    /// Starts a `width` × `height` GIF playing at `fps` frames per second.
    ///
    /// # Errors
    /// [`PreviewError::InvalidOption`] when a dimension is 0 or above 65535
    /// or `fps` is not positive; [`PreviewError::Gif`] when writing the header fails.
    pub fn new(writer: W, width: u32, height: u32, fps: f32) -> Result<Self, PreviewError> {
        let (Ok(w), Ok(h)) = (u16::try_from(width), u16::try_from(height)) else {
            return Err(PreviewError::InvalidOption(format!(
                "GIF size {width}x{height}: at most 65535 pixels each way"
            )));
        };
        if w == 0 || h == 0 {
            return Err(PreviewError::InvalidOption(format!(
                "GIF size {width}x{height}"
            )));
        }
        if !(fps > 0.0 && fps.is_finite()) {
            return Err(PreviewError::InvalidOption(format!(
                "GIF frame rate must be positive, got {fps}"
            )));
        }
        let mut encoder = gif::Encoder::new(writer, w, h, &[]).map_err(PreviewError::Gif)?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(PreviewError::Gif)?;
        Ok(Self {
            encoder,
            size: (w, h),
            fps: f64::from(fps),
            frames: 0,
        })
    }

    /// Appends one frame (its alpha is ignored: GIF frames here are opaque).
    ///
    /// # Errors
    /// [`PreviewError::InvalidOption`] when the frame is not the GIF's size,
    /// [`PreviewError::Gif`] when writing fails.
    pub fn push(&mut self, img: &RgbaImage) -> Result<(), PreviewError> {
        if img.dimensions() != (u32::from(self.size.0), u32::from(self.size.1)) {
            return Err(PreviewError::InvalidOption(format!(
                "a {}x{} frame in a {}x{} GIF",
                img.width(),
                img.height(),
                self.size.0,
                self.size.1
            )));
        }
        let (indices, palette) = quantize(img.as_raw());
        let mut frame =
            gif::Frame::from_palette_pixels(self.size.0, self.size.1, indices, palette, None);
        let at = |i: u64| (i as f64 * 100.0 / self.fps).round();
        let delay = (at(self.frames + 1) - at(self.frames)).clamp(2.0, f64::from(u16::MAX));
        frame.delay = delay as u16;
        self.encoder
            .write_frame(&frame)
            .map_err(PreviewError::Gif)?;
        self.frames += 1;
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Writes the trailer and returns the writer.
    ///
    /// # Errors
    /// [`PreviewError::Gif`] when writing fails.
    pub fn finish(self) -> Result<W, PreviewError> {
        self.encoder.into_inner().map_err(PreviewError::Gif)
    }
}

/// Colours reserved exactly in a frame's palette: the most frequent ones
/// (the background, grid lines), so they neither shift nor flicker
/// between frames.
const RESERVED: usize = 16;

/// Palette indices and an RGB palette (≤ 256 entries) for opaque RGBA pixels:
/// exact when the frame has at most 256 colours; otherwise the frequent
/// colours exactly and NeuQuant for the rest.
fn quantize(rgba: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let pack = |p: &[u8]| u32::from(p[0]) << 16 | u32::from(p[1]) << 8 | u32::from(p[2]);
    let mut sorted: Vec<u32> = rgba.chunks_exact(4).map(pack).collect();
    let n = sorted.len();
    sorted.sort_unstable();
    // (count, colour), most frequent first, then by colour: deterministic.
    let mut runs: Vec<(usize, u32)> = Vec::new();
    for c in sorted {
        match runs.last_mut() {
            Some((k, last)) if *last == c => *k += 1,
            _ => runs.push((1, c)),
        }
    }
    let rgb = |c: u32| [(c >> 16) as u8, (c >> 8) as u8, c as u8];
    if runs.len() <= 256 {
        // `runs` is sorted by colour: binary search gives the index.
        let palette: Vec<u8> = runs.iter().flat_map(|&(_, c)| rgb(c)).collect();
        let indices = rgba
            .chunks_exact(4)
            .map(|p| runs.partition_point(|&(_, c)| c < pack(p)) as u8)
            .collect();
        return (indices, palette);
    }
    runs.sort_unstable_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    let reserved: Vec<u32> = runs
        .iter()
        .take(RESERVED)
        .take_while(|&&(k, _)| k * 200 >= n)
        .map(|&(_, c)| c)
        .collect();
    let rest: Vec<u8> = rgba
        .chunks_exact(4)
        .filter(|p| !reserved.contains(&pack(p)))
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect();
    // NeuQuant learns from every `samplefac`-th pixel: use all of them on
    // small frames, where sampling would leave it too few to learn from.
    let samplefac = (rest.len() / 4 / 50_000).clamp(1, 10) as i32;
    let nq = color_quant::NeuQuant::new(samplefac, 256 - reserved.len(), &rest);
    let mut palette: Vec<u8> = reserved.iter().flat_map(|&c| rgb(c)).collect();
    palette.extend(nq.color_map_rgb());
    let offset = reserved.len();
    let indices = rgba
        .chunks_exact(4)
        .map(|p| match reserved.iter().position(|&c| c == pack(p)) {
            Some(i) => i as u8,
            None => (offset + nq.index_of(&[p[0], p[1], p[2], 255])) as u8,
        })
        .collect();
    (indices, palette)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{AnimationDecoder, Rgba};

    fn gradient(w: u32, h: u32, shift: u32) -> RgbaImage {
        let mut img = RgbaImage::from_pixel(w, h, Rgba([14, 16, 22, 255]));
        for y in 0..h / 2 {
            for x in 0..w / 2 {
                img.put_pixel(x, y, Rgba([(x * 4 + shift) as u8, (y * 4) as u8, 200, 255]));
            }
        }
        img
    }

    #[test]
    fn png_round_trips() {
        let img = gradient(64, 48, 0);
        let mut bytes = Vec::new();
        write_png(&img, &mut bytes).expect("encode");
        let back = image::load_from_memory(&bytes).expect("decode").to_rgba8();
        assert_eq!(back, img);
    }

    #[test]
    fn gif_has_every_frame_with_exact_background_and_true_rate() {
        let (w, h) = (80, 60);
        let mut gif = GifWriter::new(Vec::new(), w, h, 24.0).expect("gif");
        for i in 0..6 {
            gif.push(&gradient(w, h, i * 7)).expect("frame");
        }
        assert!(gif.push(&gradient(10, 10, 0)).is_err());
        assert_eq!(gif.frames(), 6);
        let bytes = gif.finish().expect("finish");
        let decoder =
            image::codecs::gif::GifDecoder::new(std::io::Cursor::new(bytes)).expect("decoder");
        let frames = decoder.into_frames().collect_frames().expect("frames");
        assert_eq!(frames.len(), 6);
        let mut total_ms = 0;
        for (i, f) in frames.iter().enumerate() {
            let img = f.buffer();
            assert_eq!(img.dimensions(), (w, h));
            // The background, the most frequent colour, is exact.
            assert_eq!(
                img.get_pixel(w - 1, h - 1).0,
                [14, 16, 22, 255],
                "frame {i}"
            );
            // The quantised gradient stays close.
            let want = gradient(w, h, i as u32 * 7);
            let err = img
                .pixels()
                .zip(want.pixels())
                .map(|(a, b)| {
                    (0..3)
                        .map(|k| a[k].abs_diff(b[k]) as u32)
                        .max()
                        .unwrap_or(0)
                })
                .max()
                .unwrap_or(0);
            assert!(err <= 24, "frame {i}: off by {err}");
            let (num, den) = f.delay().numer_denom_ms();
            total_ms += num / den;
        }
        // 6 frames at 24 fps: 250 ms, in hundredths 4+4+5+4+4+4 → 25.
        assert_eq!(total_ms, 250);
    }

    #[test]
    fn few_colours_are_exact() {
        let mut img = RgbaImage::from_pixel(16, 16, Rgba([1, 2, 3, 255]));
        img.put_pixel(3, 3, Rgba([250, 10, 10, 255]));
        let (indices, palette) = quantize(img.as_raw());
        assert_eq!(palette, vec![1, 2, 3, 250, 10, 10]);
        assert_eq!(indices[3 * 16 + 3], 1);
        assert_eq!(indices[0], 0);
    }

    #[test]
    fn bad_gif_parameters_are_errors() {
        assert!(GifWriter::new(Vec::new(), 0, 10, 24.0).is_err());
        assert!(GifWriter::new(Vec::new(), 70_000, 10, 24.0).is_err());
        assert!(GifWriter::new(Vec::new(), 10, 10, 0.0).is_err());
        assert!(GifWriter::new(Vec::new(), 10, 10, f32::NAN).is_err());
    }
}
