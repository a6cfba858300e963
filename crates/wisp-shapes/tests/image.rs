//! Integration tests: image shapes.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report
use glam::{Vec3, Vec4};
use wisp_shapes::{ImageOptions, ImageShape, Sampling, Shape, ShapeError};

/// A 4×2 RGBA PNG: top row white, red, transparent white, black; bottom row grey 128, white, white, black.
fn png() -> Vec<u8> {
    let px: [[u8; 4]; 8] = [
        [255, 255, 255, 255],
        [255, 0, 0, 255],
        [255, 255, 255, 0],
        [0, 0, 0, 255],
        [128, 128, 128, 255],
        [255, 255, 255, 255],
        [255, 255, 255, 255],
        [0, 0, 0, 255],
    ];
    let img = image::RgbaImage::from_raw(4, 2, px.iter().flatten().copied().collect()).unwrap();
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

fn opts(threshold: f32, invert: bool) -> ImageOptions {
    ImageOptions {
        width: 4.0,
        center: Vec3::new(10.0, 0.0, 1.0),
        threshold,
        invert,
        depth: 0.0,
    }
}

fn on_pixels(s: &ImageShape) -> Vec<(u32, u32)> {
    s.pixel_points().iter().map(|p| (p.x, p.y)).collect()
}

#[test]
fn threshold_and_invert_pick_the_right_pixels() {
    let bytes = png();
    // luma: white 1, red 0.2126, grey 128 ≈ 0.502, black 0; the transparent pixel has alpha 0.
    let s = ImageShape::from_bytes(&bytes, &opts(0.5, false)).unwrap();
    assert_eq!(on_pixels(&s), vec![(0, 0), (0, 1), (1, 1), (2, 1)]);
    let s = ImageShape::from_bytes(&bytes, &opts(0.1, false)).unwrap();
    assert_eq!(on_pixels(&s), vec![(0, 0), (1, 0), (0, 1), (1, 1), (2, 1)]);
    let s = ImageShape::from_bytes(&bytes, &opts(0.5, true)).unwrap();
    assert_eq!(
        on_pixels(&s),
        vec![(1, 0), (3, 0), (3, 1)],
        "dark opaque pixels; not the transparent one"
    );
    assert_eq!(s.pixel_count(), 3);
    assert!(matches!(
        ImageShape::from_bytes(&bytes, &opts(1.0, false)),
        Err(ShapeError::EmptyImage {
            width: 4,
            height: 2,
            ..
        })
    ));
}

#[test]
fn geometry_colours_and_pixel_points() {
    let s = ImageShape::from_bytes(&png(), &opts(0.1, false)).unwrap();
    // 4 m wide, 1 m pixels, centred at (10, 0, 1): pixel (0,0) covers x 8..9, y 0..1.
    let pts = s.pixel_points();
    assert_eq!(pts[0].position, Vec3::new(8.5, 0.5, 1.0));
    assert_eq!(pts[0].color, Vec4::ONE);
    assert_eq!(pts[1].position, Vec3::new(9.5, 0.5, 1.0));
    assert_eq!(pts[1].color, Vec4::new(1.0, 0.0, 0.0, 1.0));
    // sRGB 128 decodes to linear ≈ 0.2159.
    assert!((pts[2].color.x - 0.2159).abs() < 1e-3, "{}", pts[2].color);
    assert_eq!(s.measure(), 5.0);
    assert_eq!(s.dimension(), 2);
    assert_eq!(
        s.bounds(),
        (Vec3::new(8.0, -1.0, 1.0), Vec3::new(11.0, 1.0, 1.0))
    );
    assert!(s.contains(Vec3::new(8.5, 0.5, 1.0)));
    assert!(!s.contains(Vec3::new(10.5, 0.5, 1.0)), "transparent pixel");
    assert!(!s.contains(Vec3::new(8.5, 0.5, 1.1)), "off the plane");
    // Exact distances to the union of squares.
    assert!((s.signed_distance(Vec3::new(8.5, 0.5, 1.0)) + 0.5).abs() < 1e-6);
    assert!(
        (s.signed_distance(Vec3::new(10.5, 0.75, 1.0)) - 0.5).abs() < 1e-6,
        "to the red pixel beside it"
    );
    assert!(
        (s.signed_distance(Vec3::new(10.8, 0.2, 1.0)) - 0.2).abs() < 1e-6,
        "to the white pixel below"
    );
    assert!((s.signed_distance(Vec3::new(12.0, -0.5, 1.0)) - 1.0).abs() < 1e-6);
    assert!((s.signed_distance(Vec3::new(8.5, 0.5, 2.0)) - 1.0).abs() < 1e-6);
    // Samples are inside and carry their pixel's colour.
    let samples = s.sample_with_colors(5000, 3, Sampling::Uniform);
    let colors = samples.colors.expect("images carry colours");
    let mut red = 0;
    for (p, c) in samples.points.iter().zip(&colors) {
        assert!(s.contains(*p));
        let expected = if p.y > 0.0 && p.x >= 9.0 && p.x < 10.0 {
            Vec4::new(1.0, 0.0, 0.0, 1.0)
        } else {
            *c
        };
        assert_eq!(*c, expected);
        if *c == Vec4::new(1.0, 0.0, 0.0, 1.0) {
            red += 1;
        }
    }
    // One of five equal pixels: a fifth of the samples.
    assert!((red as f32 / 5000.0 - 0.2).abs() < 0.03, "{red}");
    let blue = s.sample(2000, 3, Sampling::BlueNoise);
    assert!(blue.iter().all(|p| s.contains(*p)));
}

#[test]
fn bad_images_are_errors() {
    assert!(matches!(
        ImageShape::from_bytes(b"not an image", &opts(0.5, false)),
        Err(ShapeError::Image(_))
    ));
    let mut truncated = png();
    truncated.truncate(truncated.len() / 2);
    assert!(matches!(
        ImageShape::from_bytes(&truncated, &opts(0.5, false)),
        Err(ShapeError::Image(_))
    ));
    let bad = ImageOptions {
        width: 0.0,
        ..opts(0.5, false)
    };
    assert!(matches!(
        ImageShape::from_bytes(&png(), &bad),
        Err(ShapeError::InvalidParameter { .. })
    ));
    let bad = ImageOptions {
        threshold: 1.5,
        ..opts(0.5, false)
    };
    assert!(matches!(
        ImageShape::from_bytes(&png(), &bad),
        Err(ShapeError::InvalidParameter { .. })
    ));
    let bad = ImageOptions {
        center: Vec3::NAN,
        ..opts(0.5, false)
    };
    assert!(matches!(
        ImageShape::from_bytes(&png(), &bad),
        Err(ShapeError::NotFinite { .. })
    ));
}

#[test]
fn jpeg_decodes() {
    let img = image::RgbImage::from_fn(16, 8, |x, _| {
        if x < 8 {
            image::Rgb([250, 250, 250])
        } else {
            image::Rgb([5, 5, 5])
        }
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Jpeg).unwrap();
    let s = ImageShape::from_bytes(
        &out.into_inner(),
        &ImageOptions {
            width: 2.0,
            ..ImageOptions::default()
        },
    )
    .unwrap();
    // The bright left half: 64 of 128 pixels (JPEG ringing stays far from the 0.5 threshold).
    assert_eq!(s.pixel_count(), 64);
    assert!(s.contains(Vec3::new(-0.5, 0.0, 0.0)) && !s.contains(Vec3::new(0.5, 0.0, 0.0)));
}

/// CRC-32 (PNG's chunk checksum), bitwise.
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A small file whose header claims 100 000 × 100 000 pixels is refused from
/// the header, before decoding would allocate 16 B per pixel.
#[test]
fn huge_dimensions_are_refused_before_decoding() {
    let mut bytes = png();
    // IHDR data (width, height) follows the 8-byte signature, 4-byte length and "IHDR".
    bytes[16..20].copy_from_slice(&100_000u32.to_be_bytes());
    bytes[20..24].copy_from_slice(&100_000u32.to_be_bytes());
    let crc = crc32(&bytes[12..29]);
    bytes[29..33].copy_from_slice(&crc.to_be_bytes());
    let opts = ImageOptions {
        width: 1.0,
        ..ImageOptions::default()
    };
    let e = ImageShape::from_bytes(&bytes, &opts).expect_err("refused");
    assert!(matches!(e, ShapeError::Image(_)), "{e}");
    assert!(e.to_string().contains("100000x100000 pixels"), "{e}");
    // The untouched file still decodes.
    assert!(ImageShape::from_bytes(&png(), &opts).is_ok());
}
