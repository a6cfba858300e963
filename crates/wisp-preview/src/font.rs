//! A 3×5 bitmap font for frame numbers: digits and a little punctuation.

use image::{Rgba, RgbaImage};

/// Rows of a glyph, top first; bit 2 is the left column.
fn glyph(c: char) -> Option<[u8; 5]> {
    Some(match c {
        '0' => [0b111, 0b101, 0b101, 0b101, 0b111],
        '1' => [0b010, 0b110, 0b010, 0b010, 0b111],
        '2' => [0b111, 0b001, 0b111, 0b100, 0b111],
        '3' => [0b111, 0b001, 0b111, 0b001, 0b111],
        '4' => [0b101, 0b101, 0b111, 0b001, 0b001],
        '5' => [0b111, 0b100, 0b111, 0b001, 0b111],
        '6' => [0b111, 0b100, 0b111, 0b101, 0b111],
        '7' => [0b111, 0b001, 0b001, 0b010, 0b010],
        '8' => [0b111, 0b101, 0b111, 0b101, 0b111],
        '9' => [0b111, 0b101, 0b111, 0b001, 0b111],
        '-' => [0b000, 0b000, 0b111, 0b000, 0b000],
        '.' => [0b000, 0b000, 0b000, 0b000, 0b010],
        ':' => [0b000, 0b010, 0b000, 0b010, 0b000],
        '/' => [0b001, 0b001, 0b010, 0b100, 0b100],
        ' ' => [0; 5],
        _ => return None,
    })
}

/// Width in pixels of `text` drawn at `scale` (one blank column between glyphs).
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().filter(|&c| glyph(c).is_some()).count() as u32;
    (n * 4).saturating_sub(1) * scale
}

/// Height in pixels of a line drawn at `scale`.
pub fn text_height(scale: u32) -> u32 {
    5 * scale
}

/// Draws `text` with its top-left corner at (`x`, `y`), each font pixel a
/// `scale`² block of `color`, over a one-pixel dark shadow so it reads on
/// bright particles too. Characters the font lacks are skipped; whatever
/// falls outside the picture is clipped.
pub fn draw_text(img: &mut RgbaImage, x: u32, y: u32, text: &str, scale: u32, color: [u8; 3]) {
    let scale = scale.max(1);
    let shadow = [0u8, 0, 0];
    for (dx, dy, c) in [(1, 1, shadow), (0, 0, color)] {
        let mut cx = x;
        for ch in text.chars() {
            let Some(rows) = glyph(ch) else { continue };
            for (r, bits) in rows.iter().enumerate() {
                for col in 0..3u32 {
                    if bits & (0b100 >> col) == 0 {
                        continue;
                    }
                    for sy in 0..scale {
                        for sx in 0..scale {
                            let px = cx + col * scale + sx + dx;
                            let py = y + r as u32 * scale + sy + dy;
                            if px < img.width() && py < img.height() {
                                img.put_pixel(px, py, Rgba([c[0], c[1], c[2], 255]));
                            }
                        }
                    }
                }
            }
            cx += 4 * scale;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digits_draw_their_pattern() {
        let mut img = RgbaImage::from_pixel(20, 10, Rgba([9, 9, 9, 255]));
        draw_text(&mut img, 1, 1, "10", 1, [255, 255, 255]);
        let white = |x, y| img.get_pixel(x, y).0 == [255, 255, 255, 255];
        // "1": middle column lit on every row, top-left dark.
        assert!((1..6).all(|y| white(2, y)));
        assert!(!white(1, 1));
        // "0" starts 4 px later: hollow in the middle.
        assert!(white(5, 1) && white(7, 3) && !white(6, 3));
        assert_eq!(text_width("10", 1), 7);
        assert_eq!(text_width("10", 3), 21);
        assert_eq!(text_height(2), 10);
    }

    #[test]
    fn text_past_the_edge_is_clipped() {
        let mut img = RgbaImage::new(4, 4);
        draw_text(&mut img, 2, 2, "888", 4, [255, 0, 0]);
        assert_eq!(img.get_pixel(3, 3).0, [255, 0, 0, 255]);
    }
}
