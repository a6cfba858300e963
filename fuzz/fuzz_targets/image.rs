//! Image shapes (PNG, JPEG, GIF): decoding, thresholding, the pixel shape.
#![no_main]
use libfuzzer_sys::fuzz_target;
use wisp_shapes::{ImageOptions, ImageShape};

fuzz_target!(|data: &[u8]| {
    let opts = ImageOptions { threshold: 0.3, ..ImageOptions::default() };
    if let Ok(shape) = ImageShape::from_bytes(data, &opts) {
        wisp_fuzz::exercise_shape(&shape);
        let _ = shape.pixel_points();
    }
});
