//! The polygon triangulator (even-odd fill, self-intersections repaired, holes).
//! Coordinates are small integers scaled, plus raw f32 values, so both
//! degenerate layouts (collinear, repeated, crossing) and extreme values occur.
#![no_main]
use arbitrary::Arbitrary;
use glam::{Vec2, Vec3};
use libfuzzer_sys::fuzz_target;
use wisp_shapes::PlanarShape;

#[derive(Arbitrary, Debug)]
struct Input {
    scale: i8,
    outline: Vec<(i8, i8)>,
    holes: Vec<Vec<(i8, i8)>>,
    raw: Vec<(f32, f32)>,
    depth: bool,
}

fuzz_target!(|input: Input| {
    if input.outline.len() + input.raw.len() > 256 || input.holes.len() > 8 {
        return;
    }
    let s = 2f32.powi(input.scale as i32 / 4);
    let pt = |(x, y): (i8, i8)| Vec2::new(x as f32, y as f32) * s;
    let mut outline: Vec<Vec2> = input.outline.iter().copied().map(pt).collect();
    outline.extend(input.raw.iter().map(|&(x, y)| Vec2::new(x, y)));
    let holes: Vec<Vec<Vec2>> = input
        .holes
        .iter()
        .map(|h| h.iter().copied().take(64).map(pt).collect())
        .collect();
    let depth = if input.depth { s } else { 0.0 };
    if let Ok(shape) = PlanarShape::polygon(&outline, &holes, Vec3::ZERO, depth) {
        assert!(shape.area() >= 0.0, "negative area");
        wisp_fuzz::exercise_shape(&shape);
    }
});
