//! sRGB transfer functions. Compositing happens in linear light; only the
//! final bytes are sRGB.

use std::sync::OnceLock;

/// Entries of the encoding table: fine enough that every 8-bit code
/// survives decode → encode unchanged (tested), and that the steep dark end
/// (12.92 × 255 codes per unit) stays well under a code per step.
const LUT_SIZE: usize = 1 << 16;

/// The sRGB code (0..=255) of a linear value, exact to the formula.
pub fn encode_exact(linear: f32) -> u8 {
    let v = linear.clamp(0.0, 1.0);
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5).clamp(0.0, 255.0) as u8
}

fn table() -> &'static [u8] {
    static TABLE: OnceLock<Vec<u8>> = OnceLock::new();
    TABLE.get_or_init(|| {
        (0..LUT_SIZE)
            .map(|i| encode_exact(i as f32 / (LUT_SIZE - 1) as f32))
            .collect()
    })
}

/// The sRGB code of a linear value, clamped to [0, 1] (NaN gives 0), by table.
pub fn linear_to_srgb8(linear: f32) -> u8 {
    // Not `clamp`: `max` first turns NaN into 0.
    #[allow(clippy::manual_clamp)]
    let v = linear.max(0.0).min(1.0);
    table()[(v * (LUT_SIZE - 1) as f32 + 0.5) as usize]
}

/// The linear value of an sRGB code.
pub fn srgb8_to_linear(code: u8) -> f32 {
    let s = f32::from(code) / 255.0;
    if s <= 0.040_45 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_round_trips() {
        for c in 0..=255u8 {
            assert_eq!(linear_to_srgb8(srgb8_to_linear(c)), c);
        }
    }

    #[test]
    fn table_matches_the_formula_closely() {
        for i in 0..=10_000 {
            let v = i as f32 / 10_000.0;
            let (a, b) = (linear_to_srgb8(v), encode_exact(v));
            assert!(a.abs_diff(b) <= 1, "{v}: {a} vs {b}");
        }
        assert_eq!(linear_to_srgb8(0.5), 188);
        assert_eq!(linear_to_srgb8(f32::NAN), 0);
        assert_eq!(linear_to_srgb8(7.0), 255);
    }
}
