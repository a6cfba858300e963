//! Integration tests: text shapes.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report
mod common;

use common::{edge_distance, even_odd, even_odd_area};
use glam::{Vec2, Vec3};
use wisp_shapes::{Font, PlanarShape, Sampling, Shape, ShapeError, TextOptions};

fn opts(size: f32) -> TextOptions {
    TextOptions {
        size,
        ..TextOptions::default()
    }
}

/// All rings of a laid-out text, flattened.
fn rings(font: &Font, text: &str, o: &TextOptions) -> Vec<Vec<Vec2>> {
    font.layout(text, o)
        .unwrap()
        .glyphs
        .into_iter()
        .flatten()
        .collect()
}

fn check_glyph_areas(font: &Font, name: &str) {
    for ch in ["B", "8", "%", "@", "g", "O", "i"] {
        let o = opts(1.0);
        let shape = PlanarShape::text(ch, font, &o).unwrap();
        let reference = even_odd_area(&rings(font, ch, &o));
        let rel = (shape.area() - reference).abs() / reference;
        println!("{name} {ch:?}: triangulated {:.6} m², shoelace even-odd {reference:.6} m², rel. diff {rel:.2e}", shape.area());
        assert!(reference > 0.01, "{ch}: outline area {reference}");
        assert!(rel < 0.01, "{name} {ch}: {} vs {reference}", shape.area());
        // Flattening error: a 100× finer tolerance changes the area by under 0.5 %.
        let fine = PlanarShape::text(
            ch,
            font,
            &TextOptions {
                tolerance: 1e-5,
                ..o
            },
        )
        .unwrap();
        let flat = (fine.area() - shape.area()).abs() / fine.area();
        println!("  flattening at tolerance 1e-3 vs 1e-5: rel. area diff {flat:.2e}");
        assert!(flat < 5e-3, "{ch}: flattening {flat}");
    }
}

#[test]
fn glyph_areas_match_the_outline_embedded_font() {
    check_glyph_areas(&Font::embedded(), "DejaVuSans(embedded)");
}

#[test]
fn glyph_areas_match_the_outline_second_font() {
    let path = "/usr/share/fonts/truetype/dejavu/DejaVuSerif.ttf";
    match std::fs::read(path) {
        Ok(bytes) => check_glyph_areas(&Font::from_bytes(bytes).unwrap(), "DejaVuSerif"),
        Err(e) => println!("note: skipping the second-font test, {path} is not readable ({e})"),
    }
}

#[test]
fn counters_are_holes() {
    let font = Font::embedded();
    let shape = PlanarShape::text("B", &font, &opts(1.0)).unwrap();
    let o = font.layout("B", &opts(1.0)).unwrap();
    assert_eq!(o.glyphs.len(), 1);
    assert_eq!(o.glyphs[0].len(), 3, "B: outline and two counters");
    // Each counter's centroid is outside the shape; the stem is inside.
    for counter in o.glyphs[0]
        .iter()
        .skip(1)
        .filter(|r| common::shoelace(r).abs() < 0.3)
    {
        let c = counter.iter().copied().sum::<Vec2>() / counter.len() as f32;
        assert!(
            !shape.contains(c.extend(0.0)),
            "counter centre {c} must be a hole"
        );
    }
    let (lo, _) = shape.bounds();
    assert!(shape.contains(Vec3::new(lo.x + 0.05, 0.0, 0.0)), "stem");
}

#[test]
fn text_is_centred_on_its_cap_height() {
    let font = Font::embedded();
    let center = Vec3::new(1.0, 2.0, -3.0);
    let shape = PlanarShape::text(
        "HH",
        &font,
        &TextOptions {
            size: 0.5,
            center,
            ..TextOptions::default()
        },
    )
    .unwrap();
    let (lo, hi) = shape.bounds();
    // "H" spans exactly baseline to cap height: the box is centre ± size/2 vertically.
    assert!(
        (lo.y - 1.75).abs() < 1e-4 && (hi.y - 2.25).abs() < 1e-4,
        "{lo} {hi}"
    );
    assert!(
        ((lo.x + hi.x) * 0.5 - 1.0).abs() < 0.02,
        "horizontally centred: {lo} {hi}"
    );
    assert_eq!((lo.z, hi.z), (-3.0, -3.0));
}

#[test]
fn text_samples_are_inside_the_outline() {
    let font = Font::embedded();
    let o = TextOptions {
        size: 0.5,
        center: Vec3::new(0.0, 1.2, 0.0),
        ..TextOptions::default()
    };
    let text = "Howdy @%8g";
    let shape = PlanarShape::text(text, &font, &o).unwrap();
    let r = rings(&font, text, &o);
    for sampling in [Sampling::Uniform, Sampling::BlueNoise] {
        let pts = shape.sample(20_000, 11, sampling);
        let outside = pts
            .iter()
            .filter(|p| {
                let q = Vec2::new(p.x, p.y - 1.2);
                !even_odd(&r, q) && edge_distance(&r, q) > 1e-5
            })
            .count();
        assert_eq!(outside, 0, "{sampling:?}");
        assert!(pts.iter().all(|p| shape.contains(*p) && p.z == 0.0));
    }
}

#[test]
fn multi_line_text_stacks_lines_by_the_font_line_height() {
    let font = Font::embedded();
    let o = opts(1.0);
    let one = font.layout("H", &o).unwrap();
    let two = font.layout("H\nH", &o).unwrap();
    let three = font.layout("H\n\nH", &o).unwrap();
    assert_eq!(two.origins.len(), 2);
    let gap = two.origins[0].y - two.origins[1].y;
    // DejaVu Sans: ascender 1901, descender -483, line gap 0, cap height 1493 (font units).
    let expected = (1901.0 + 483.0) / 1493.0;
    assert!(
        (gap - expected).abs() < 1e-4,
        "line gap {gap} vs {expected}"
    );
    assert!(
        ((three.origins[0].y - three.origins[1].y) - 2.0 * expected).abs() < 1e-4,
        "blank line"
    );
    // The block is centred on its cap height: one line's baseline is at -size/2, and
    // two lines put the first baseline half a line higher.
    assert!((one.origins[0].y - (-0.5)).abs() < 1e-5);
    assert!(
        (two.origins[0].y - (0.5 * expected - 0.5)).abs() < 1e-4,
        "first baseline {}",
        two.origins[0].y
    );
    // Lines are centred horizontally on their own widths.
    let wide = font.layout("HHHH\nH", &o).unwrap();
    let w1 = font.advance('H', 1.0).unwrap();
    assert!((wide.origins[0].x + 2.0 * w1).abs() < 1e-4);
    assert!((wide.origins[4].x + 0.5 * w1).abs() < 1e-4);
    let shape = PlanarShape::text("Howdy\nthere", &font, &o).unwrap();
    let single = PlanarShape::text("Howdy", &font, &o).unwrap();
    let there = PlanarShape::text("there", &font, &o).unwrap();
    assert!((shape.area() - single.area() - there.area()).abs() < 1e-6);
}

#[test]
fn kerning_changes_the_advance_of_av() {
    let font = Font::embedded();
    let size = 1.0;
    let kern = font.kerning('A', 'V', size).unwrap();
    println!("DejaVu Sans kerning A-V: {kern} m at cap height 1 m");
    assert!(kern < -0.01, "DejaVu Sans kerns A-V together, got {kern}");
    let o = font.layout("AV", &opts(size)).unwrap();
    let advance = o.origins[1].x - o.origins[0].x;
    let plain = font.advance('A', size).unwrap();
    assert!(
        (advance - (plain + kern)).abs() < 1e-5,
        "{advance} vs {plain} + {kern}"
    );
    // A pair without kerning advances by the plain width.
    let o = font.layout("HH", &opts(size)).unwrap();
    assert!((o.origins[1].x - o.origins[0].x - font.advance('H', size).unwrap()).abs() < 1e-5);
    assert_eq!(font.kerning('H', 'H', size).unwrap(), 0.0);
}

#[test]
fn text_errors() {
    let font = Font::embedded();
    assert_eq!(
        PlanarShape::text("", &font, &opts(1.0)).unwrap_err(),
        ShapeError::EmptyText
    );
    assert_eq!(
        PlanarShape::text(" \n\t", &font, &opts(1.0)).unwrap_err(),
        ShapeError::EmptyText
    );
    let e = PlanarShape::text("Hi\u{E000}", &font, &opts(1.0)).unwrap_err();
    assert_eq!(
        e,
        ShapeError::MissingGlyph {
            ch: '\u{E000}',
            code: 0xE000
        }
    );
    assert!(e.to_string().contains("U+E000"), "{e}");
    // DejaVu's cmap maps U+FFFF to glyph 0 (.notdef): that is a missing glyph too.
    assert!(matches!(
        PlanarShape::text("\u{FFFF}", &font, &opts(1.0)),
        Err(ShapeError::MissingGlyph { code: 0xFFFF, .. })
    ));
    assert!(matches!(
        Font::from_bytes(b"definitely not a font".to_vec()),
        Err(ShapeError::Font(_))
    ));
    let mut truncated = include_bytes!("../assets/DejaVuSans.ttf")[..2000].to_vec();
    truncated.extend_from_slice(&[0; 64]);
    match Font::from_bytes(truncated) {
        Err(ShapeError::Font(_)) => {}
        Ok(f) => assert!(
            PlanarShape::text("H", &f, &opts(1.0)).is_err(),
            "a truncated font must not yield glyphs"
        ),
        Err(e) => panic!("unexpected {e}"),
    }
    assert!(matches!(
        PlanarShape::text("H", &font, &opts(0.0)),
        Err(ShapeError::InvalidParameter { .. })
    ));
    assert!(matches!(
        PlanarShape::text("H", &font, &opts(f32::NAN)),
        Err(ShapeError::NotFinite { .. })
    ));
}

#[test]
fn extruded_text_is_solid() {
    let font = Font::embedded();
    let o = TextOptions {
        size: 0.5,
        depth: 0.1,
        ..TextOptions::default()
    };
    let shape = PlanarShape::text("Hi", &font, &o).unwrap();
    assert_eq!(shape.dimension(), 3);
    assert!((shape.measure() as f64 - shape.area() * 0.1).abs() < 1e-6);
    let pts = shape.sample(5000, 1, Sampling::BlueNoise);
    assert!(pts.iter().all(|p| shape.contains(*p) && p.z.abs() <= 0.05));
    assert!(pts.iter().any(|p| p.z > 0.03) && pts.iter().any(|p| p.z < -0.03));
}
