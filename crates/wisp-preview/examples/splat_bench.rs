//! Times `render` on a synthetic cloud: `cargo run --release -p wisp-preview
//! --example splat_bench -- [particles] [WxH]` (default 1000000 800x600).

use std::time::Instant;

use glam::{Vec3, Vec4};
use wisp_preview::{render, Camera, Grid, Points, RenderOptions, View};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(Ok(1_000_000), |s| s.parse())?;
    let (w, h) = match args.next() {
        Some(s) => {
            let (a, b) = s.split_once('x').ok_or("size is WxH")?;
            (a.parse()?, b.parse()?)
        }
        None => (800u32, 600u32),
    };
    // A lumpy ball: a hash per particle, no RNG dependency.
    let hash = |i: u64, k: u64| {
        let mut x = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ k.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        x ^= x >> 31;
        x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x ^= x >> 29;
        (x >> 40) as f32 / (1u64 << 24) as f32
    };
    let positions: Vec<Vec3> = (0..n as u64)
        .map(|i| {
            let d = Vec3::new(hash(i, 1) - 0.5, hash(i, 2) - 0.5, hash(i, 3) - 0.5);
            d.normalize_or_zero() * hash(i, 4).cbrt() * 0.5 + Vec3::Y
        })
        .collect();
    let colors: Vec<Vec4> = (0..n as u64)
        .map(|i| Vec4::new(0.8, 0.5 + 0.3 * hash(i, 5), 0.3, 0.6))
        .collect();
    let radii = vec![0.004f32; n];
    let points = Points::new(&positions, &colors, &radii)?;
    let bounds = points.bounds().ok_or("no points")?;
    println!(
        "{n} particles, {w}x{h}, {} threads",
        rayon::current_num_threads()
    );
    for view in [View::Front, View::Perspective] {
        let options = RenderOptions {
            width: w,
            height: h,
            grid: Some(Grid::for_bounds(bounds)),
            ..RenderOptions::default()
        };
        let camera = Camera::fit(view, bounds, w as f32 / h as f32, 0.05);
        let mut best = f64::MAX;
        for _ in 0..5 {
            let t = Instant::now();
            let img = render(&points, &camera, &options)?;
            best = best.min(t.elapsed().as_secs_f64());
            std::hint::black_box(img);
        }
        println!("{view:>6}: {:.1} ms (best of 5)", best * 1e3);
    }
    Ok(())
}
