//! Fonts (TrueType / OpenType via ttf-parser): loading, layout, outlines,
//! triangulation of the text.
#![no_main]
use libfuzzer_sys::fuzz_target;
use wisp_shapes::{Font, PlanarShape, TextOptions};

fuzz_target!(|data: &[u8]| {
    let Ok(font) = Font::from_bytes(data.to_vec()) else {
        return;
    };
    for (text, depth) in [("Ag", 0.0), ("H\u{e9}!\n%", 0.1)] {
        let opts = TextOptions { size: 0.5, depth, ..TextOptions::default() };
        if let Ok(shape) = PlanarShape::text(text, &font, &opts) {
            wisp_fuzz::exercise_shape(&shape);
        }
    }
});
