//! Contact sheets: several frames in a grid, each labelled with its number.

use image::{Rgba, RgbaImage};

use crate::font;
use crate::PreviewError;

/// Columns and rows of a contact sheet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SheetLayout {
    /// Cells across (≥ 1).
    pub cols: u32,
    /// Cells down (≥ 1).
    pub rows: u32,
}

impl SheetLayout {
    /// A layout for `count` cells of 4:3 pictures, about as wide as a 16:9
    /// screen: 12 → 4×3, 6 → 3×2, 2 → 2×1.
    pub fn for_count(count: u32) -> Self {
        let count = count.max(1);
        let cols = ((count as f64 * 4.0 / 3.0).sqrt().ceil() as u32).clamp(1, count);
        Self {
            cols,
            rows: count.div_ceil(cols),
        }
    }

    /// Number of cells.
    pub fn cells(&self) -> u32 {
        self.cols * self.rows
    }
}

/// `count` frame numbers spread evenly over `first ..= last`, both ends
/// included; every frame when the range holds no more than `count`.
pub fn evenly_spaced(first: u32, last: u32, count: u32) -> Vec<u32> {
    let (first, last) = (first.min(last), first.max(last));
    let span = u64::from(last - first);
    if count == 0 {
        return Vec::new();
    }
    if u64::from(count) > span {
        return (first..=last).collect();
    }
    if count == 1 {
        return vec![first];
    }
    let steps = u64::from(count - 1);
    (0..=steps)
        .map(|i| first + ((i * span * 2 + steps) / (steps * 2)) as u32)
        .collect()
}

/// Gap between cells and around them, pixels.
const GAP: u32 = 4;

/// A contact sheet being filled cell by cell.
#[derive(Debug, Clone)]
pub struct ContactSheet {
    image: RgbaImage,
    layout: SheetLayout,
    cell: (u32, u32),
}

impl ContactSheet {
    /// An empty sheet of `layout` cells of `cell_width` × `cell_height`
    /// pixels; the gaps take a darker shade of `background` (sRGB).
    ///
    /// # Errors
    /// [`PreviewError::InvalidOption`] when a dimension is 0 or the sheet
    /// would be wider or taller than 32768 pixels.
    pub fn new(
        layout: SheetLayout,
        cell_width: u32,
        cell_height: u32,
        background: [u8; 3],
    ) -> Result<Self, PreviewError> {
        let total = |n: u32, cell: u32| u64::from(n) * u64::from(cell + GAP) + u64::from(GAP);
        let (w, h) = (
            total(layout.cols, cell_width),
            total(layout.rows, cell_height),
        );
        if layout.cols == 0
            || layout.rows == 0
            || cell_width == 0
            || cell_height == 0
            || w > 32768
            || h > 32768
        {
            return Err(PreviewError::InvalidOption(format!(
                "contact sheet of {}x{} cells of {cell_width}x{cell_height} px: every count must be positive and the sheet at most 32768 px across",
                layout.cols, layout.rows
            )));
        }
        let shade = background.map(|c| (u16::from(c) * 3 / 5) as u8);
        Ok(Self {
            image: RgbaImage::from_pixel(
                w as u32,
                h as u32,
                Rgba([shade[0], shade[1], shade[2], 255]),
            ),
            layout,
            cell: (cell_width, cell_height),
        })
    }

    /// The layout.
    pub fn layout(&self) -> SheetLayout {
        self.layout
    }

    /// Top-left pixel of cell `index` (row-major).
    pub fn cell_origin(&self, index: u32) -> (u32, u32) {
        let (col, row) = (index % self.layout.cols, index / self.layout.cols);
        (
            GAP + col * (self.cell.0 + GAP),
            GAP + row * (self.cell.1 + GAP),
        )
    }

    /// Copies `picture` into cell `index` (row-major) and writes `label`
    /// (digits and `-.:/ `) in its bottom-left corner.
    ///
    /// # Errors
    /// [`PreviewError::InvalidOption`] when `index` is past the last cell or
    /// `picture` is not the cell size.
    pub fn place(
        &mut self,
        index: u32,
        picture: &RgbaImage,
        label: &str,
    ) -> Result<(), PreviewError> {
        if index >= self.layout.cells() {
            return Err(PreviewError::InvalidOption(format!(
                "cell {index} of a {}x{} sheet",
                self.layout.cols, self.layout.rows
            )));
        }
        if picture.dimensions() != self.cell {
            return Err(PreviewError::InvalidOption(format!(
                "a {}x{} picture in a {}x{} cell",
                picture.width(),
                picture.height(),
                self.cell.0,
                self.cell.1
            )));
        }
        let (x0, y0) = self.cell_origin(index);
        image::imageops::replace(&mut self.image, picture, i64::from(x0), i64::from(y0));
        label_picture(&mut self.image, (x0, y0), self.cell, label);
        Ok(())
    }

    /// The finished sheet.
    pub fn into_image(self) -> RgbaImage {
        self.image
    }
}

/// Writes `label` in the bottom-left corner of the `size` region at `origin`
/// of `img`, scaled to the region's height (2 px per font pixel at 240 px,
/// 3 at 600).
pub fn label_picture(img: &mut RgbaImage, origin: (u32, u32), size: (u32, u32), label: &str) {
    let scale = size.1.div_ceil(200).clamp(1, 8);
    let margin = 3 * scale;
    let y = (origin.1 + size.1).saturating_sub(font::text_height(scale) + margin);
    font::draw_text(img, origin.0 + margin, y, label, scale, [206, 210, 220]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_wide_and_hold_every_cell() {
        assert_eq!(SheetLayout::for_count(12), SheetLayout { cols: 4, rows: 3 });
        assert_eq!(SheetLayout::for_count(6), SheetLayout { cols: 3, rows: 2 });
        assert_eq!(SheetLayout::for_count(2), SheetLayout { cols: 2, rows: 1 });
        assert_eq!(SheetLayout::for_count(1), SheetLayout { cols: 1, rows: 1 });
        for n in 1..200 {
            let l = SheetLayout::for_count(n);
            assert!(l.cells() >= n && l.cells() - n < l.cols, "{n}: {l:?}");
        }
    }

    #[test]
    fn evenly_spaced_frames_include_both_ends() {
        assert_eq!(
            evenly_spaced(1, 145, 12)[..],
            [1, 14, 27, 40, 53, 66, 80, 93, 106, 119, 132, 145]
        );
        assert_eq!(evenly_spaced(1, 5, 12), vec![1, 2, 3, 4, 5]);
        assert_eq!(evenly_spaced(3, 3, 4), vec![3]);
        assert_eq!(evenly_spaced(10, 20, 2), vec![10, 20]);
        assert_eq!(evenly_spaced(10, 20, 1), vec![10]);
        assert!(evenly_spaced(1, 9, 0).is_empty());
        for n in 2..40 {
            let v = evenly_spaced(7, 300, n);
            assert_eq!(v.len(), n as usize);
            assert!(v.windows(2).all(|w| w[0] < w[1]));
        }
    }

    #[test]
    fn cells_land_in_place_with_their_labels() {
        let layout = SheetLayout { cols: 3, rows: 2 };
        let mut sheet = ContactSheet::new(layout, 40, 30, [20, 20, 20]).expect("sheet");
        let red = RgbaImage::from_pixel(40, 30, Rgba([255, 0, 0, 255]));
        sheet.place(4, &red, "5").expect("place");
        assert!(sheet.place(6, &red, "7").is_err());
        assert!(sheet.place(0, &RgbaImage::new(10, 10), "1").is_err());
        let (x0, y0) = sheet.cell_origin(4);
        assert_eq!((x0, y0), (4 + 44, 4 + 34));
        let img = sheet.into_image();
        assert_eq!(img.dimensions(), (3 * 44 + 4, 2 * 34 + 4));
        assert_eq!(img.get_pixel(x0 + 39, y0).0, [255, 0, 0, 255]);
        assert_eq!(img.get_pixel(x0 - 1, y0).0, [12, 12, 12, 255]);
        // The label's pixels are light.
        let lit = (y0..y0 + 30)
            .flat_map(|y| (x0..x0 + 20).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0[1] > 150)
            .count();
        assert!(lit >= 5, "{lit}");
        assert!(ContactSheet::new(layout, 0, 30, [0; 3]).is_err());
    }
}
