//! Text as a flat shape: glyph outlines from a TrueType/OpenType font.
//!
//! Outlines come from `ttf-parser`; quadratic and cubic Béziers are flattened
//! so that no chord strays more than `tolerance × size` from the curve. Holes
//! (the counters of "B", "8", "@") are found by the even-odd rule, never by
//! winding direction, which fonts do not agree on. Glyphs are placed with
//! their advance widths and pair kerning (GPOS `kern` pair adjustments, else
//! the legacy `kern` table), lines are split at `\n` and spaced by the font's
//! ascender − descender + line gap, every line is centred horizontally, and the
//! block is centred vertically on its cap height (first line's cap top to the
//! last line's baseline), so a single line's capitals span
//! `center.y ± size / 2`.

use crate::planar::{clean_ring, triangulate_even_odd, PlanarShape, Region};
use crate::{finite, finite3, ShapeError};
use glam::{DVec2, Vec2, Vec3};
use rayon::prelude::*;
use std::sync::Arc;
use ttf_parser::{gpos::PairAdjustment, gpos::PositioningSubtable, Face, GlyphId, Tag};

/// DejaVu Sans (Bitstream Vera licence, see `assets/DejaVuSans-LICENSE.txt`),
/// embedded so that text works with no font file.
static EMBEDDED_FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// A parsed font: the file's bytes, checked to be a usable font.
#[derive(Clone)]
pub struct Font {
    data: Arc<[u8]>,
    index: u32,
}

impl std::fmt::Debug for Font {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Font({} bytes, face {})", self.data.len(), self.index)
    }
}

/// How text is laid out and turned into a shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TextOptions {
    /// Cap height (height of "H"), m. Default 0.5.
    pub size: f32,
    /// Where the text block is centred, m. Default origin.
    pub center: Vec3,
    /// Extrusion thickness, m; 0 keeps the text flat. Default 0.
    pub depth: f32,
    /// Largest distance between a curve and its flattened chords, as a
    /// fraction of `size`. Default 0.001.
    pub tolerance: f32,
    /// Multiplier on the font's line spacing. Default 1.
    pub line_spacing: f32,
}

impl Default for TextOptions {
    fn default() -> Self {
        TextOptions {
            size: 0.5,
            center: Vec3::ZERO,
            depth: 0.0,
            tolerance: 1e-3,
            line_spacing: 1.0,
        }
    }
}

/// Glyph outlines of a laid-out text, in metres relative to the text centre.
#[derive(Debug, Clone, PartialEq)]
pub struct TextOutline {
    /// For each glyph with an outline, its closed rings (even-odd).
    pub glyphs: Vec<Vec<Vec<Vec2>>>,
    /// Pen position (x, baseline y) of every drawn character and tab (not of
    /// line breaks or other control characters), m, relative to the text centre.
    pub origins: Vec<Vec2>,
}

/// A glyph and its pen position (x, baseline y) in font units.
type PlacedGlyph = (GlyphId, DVec2);

/// Collects flattened contours in font units.
struct Flattener {
    tol: f64,
    rings: Vec<Vec<DVec2>>,
    cur: Vec<DVec2>,
}

impl Flattener {
    fn finish(&mut self) {
        let ring = clean_ring(&std::mem::take(&mut self.cur));
        // Fonts carry stray one- or two-point contours (anchors); they enclose nothing.
        if ring.len() >= 3 {
            self.rings.push(ring);
        }
    }
    fn last(&self) -> DVec2 {
        self.cur.last().copied().unwrap_or(DVec2::ZERO)
    }
}

impl ttf_parser::OutlineBuilder for Flattener {
    fn move_to(&mut self, x: f32, y: f32) {
        self.finish();
        self.cur.push(DVec2::new(x as f64, y as f64));
    }
    fn line_to(&mut self, x: f32, y: f32) {
        self.cur.push(DVec2::new(x as f64, y as f64));
    }
    fn quad_to(&mut self, x1: f32, y1: f32, x: f32, y: f32) {
        let (p0, p1, p2) = (
            self.last(),
            DVec2::new(x1 as f64, y1 as f64),
            DVec2::new(x as f64, y as f64),
        );
        // Chord error of n uniform pieces is |p0 - 2p1 + p2| / (4 n²).
        let dd = (p0 - 2.0 * p1 + p2).length();
        let n = ((dd / (4.0 * self.tol)).sqrt().ceil() as usize).clamp(1, 256);
        for i in 1..=n {
            let t = i as f64 / n as f64;
            let s = 1.0 - t;
            self.cur
                .push(p0 * (s * s) + p1 * (2.0 * s * t) + p2 * (t * t));
        }
    }
    fn curve_to(&mut self, x1: f32, y1: f32, x2: f32, y2: f32, x: f32, y: f32) {
        let p0 = self.last();
        let (p1, p2, p3) = (
            DVec2::new(x1 as f64, y1 as f64),
            DVec2::new(x2 as f64, y2 as f64),
            DVec2::new(x as f64, y as f64),
        );
        // |B''| ≤ 6 max(|p0 - 2p1 + p2|, |p1 - 2p2 + p3|); chord error ≤ |B''| / (8 n²).
        let m = (p0 - 2.0 * p1 + p2)
            .length()
            .max((p1 - 2.0 * p2 + p3).length());
        let n = ((6.0 * m / (8.0 * self.tol)).sqrt().ceil() as usize).clamp(1, 256);
        for i in 1..=n {
            let t = i as f64 / n as f64;
            let s = 1.0 - t;
            self.cur.push(
                p0 * (s * s * s)
                    + p1 * (3.0 * s * s * t)
                    + p2 * (3.0 * s * t * t)
                    + p3 * (t * t * t),
            );
        }
    }
    fn close(&mut self) {
        self.finish();
    }
}

impl Font {
    /// The embedded DejaVu Sans.
    pub fn embedded() -> Font {
        Font {
            data: Arc::from(EMBEDDED_FONT),
            index: 0,
        }
    }

    /// A font from the bytes of a .ttf/.otf file (face 0 of a collection).
    pub fn from_bytes(bytes: Vec<u8>) -> Result<Font, ShapeError> {
        let font = Font {
            data: Arc::from(bytes),
            index: 0,
        };
        let face = font.face()?;
        if face.units_per_em() == 0 || face.number_of_glyphs() == 0 {
            return Err(ShapeError::Font("no glyphs or zero units per em".into()));
        }
        Ok(font)
    }

    fn face(&self) -> Result<Face<'_>, ShapeError> {
        Face::parse(&self.data, self.index).map_err(|e| ShapeError::Font(e.to_string()))
    }

    fn glyph(face: &Face<'_>, ch: char) -> Result<GlyphId, ShapeError> {
        // Glyph 0 is .notdef (the "tofu" box): some cmaps map characters to it,
        // which still means the font has no glyph for them.
        face.glyph_index(ch)
            .filter(|g| g.0 != 0)
            .ok_or(ShapeError::MissingGlyph {
                ch,
                code: ch as u32,
            })
    }

    /// Cap height in font units: OS/2's, else the height of "H", else 70 % of the ascender.
    fn cap_height(face: &Face<'_>) -> f64 {
        if let Some(c) = face.capital_height().filter(|c| *c > 0) {
            return c as f64;
        }
        if let Some(r) = face
            .glyph_index('H')
            .and_then(|g| face.glyph_bounding_box(g))
            .filter(|r| r.y_max > 0)
        {
            return r.y_max as f64;
        }
        (face.ascender().max(1) as f64) * 0.7
    }

    /// Metres per font unit for a cap height of `size` m.
    pub fn scale(&self, size: f32) -> Result<f32, ShapeError> {
        let face = self.face()?;
        Ok((size as f64 / Self::cap_height(&face)) as f32)
    }

    /// Pair kerning in font units: GPOS `kern` pair adjustment, else the `kern` table.
    fn kerning_units(face: &Face<'_>, left: GlyphId, right: GlyphId) -> i32 {
        if let Some(gpos) = face.tables().gpos {
            // Every `kern` feature (one per script/language system), each lookup once.
            let mut lookups: Vec<u16> = gpos
                .features
                .into_iter()
                .filter(|f| f.tag == Tag::from_bytes(b"kern"))
                .flat_map(|f| f.lookup_indices)
                .collect();
            if !lookups.is_empty() {
                lookups.sort_unstable();
                lookups.dedup();
                for li in lookups {
                    let Some(lookup) = gpos.lookups.get(li) else {
                        continue;
                    };
                    for sub in lookup.subtables.into_iter::<PositioningSubtable>() {
                        let PositioningSubtable::Pair(pair) = sub else {
                            continue;
                        };
                        let adj = match pair {
                            PairAdjustment::Format1 { coverage, sets } => coverage
                                .get(left)
                                .and_then(|i| sets.get(i))
                                .and_then(|set| set.get(right))
                                .map(|(a, _)| a.x_advance),
                            PairAdjustment::Format2 {
                                coverage,
                                classes,
                                matrix,
                            } => {
                                if coverage.contains(left) {
                                    matrix
                                        .get((classes.0.get(left), classes.1.get(right)))
                                        .map(|(a, _)| a.x_advance)
                                } else {
                                    None
                                }
                            }
                        };
                        // The first subtable covering the pair decides, as in OpenType.
                        if let Some(a) = adj {
                            return a as i32;
                        }
                    }
                }
                return 0;
            }
        }
        if let Some(kern) = face.tables().kern {
            for sub in kern.subtables {
                if sub.horizontal && !sub.variable && !sub.has_cross_stream {
                    if let Some(k) = sub.glyphs_kerning(left, right) {
                        return k as i32;
                    }
                }
            }
        }
        0
    }

    /// Kerning between two characters, m, at cap height `size` (negative pulls them together).
    pub fn kerning(&self, left: char, right: char, size: f32) -> Result<f32, ShapeError> {
        let face = self.face()?;
        let (l, r) = (Self::glyph(&face, left)?, Self::glyph(&face, right)?);
        Ok(Self::kerning_units(&face, l, r) as f32 * self.scale(size)?)
    }

    /// Advance width of a character, m, at cap height `size`.
    pub fn advance(&self, ch: char, size: f32) -> Result<f32, ShapeError> {
        let face = self.face()?;
        let g = Self::glyph(&face, ch)?;
        Ok(face.glyph_hor_advance(g).unwrap_or(0) as f32 * self.scale(size)?)
    }

    /// Lay out `text` and return its glyph outlines (relative to the text centre).
    pub fn layout(&self, text: &str, opts: &TextOptions) -> Result<TextOutline, ShapeError> {
        check_layout_options(text, opts)?;
        let face = self.face()?;
        let cap = Self::cap_height(&face);
        let scale = opts.size as f64 / cap;
        let tol_units = opts.tolerance as f64 * cap;
        let line_height = (face.ascender() as f64 - face.descender() as f64
            + face.line_gap() as f64)
            * opts.line_spacing as f64;
        let lines: Vec<&str> = text.split('\n').map(|l| l.trim_end_matches('\r')).collect();

        let (placed, origins) = Self::place_glyphs(&face, &lines, line_height)?;
        // Centre the block between the first cap top and the last baseline.
        let mid = (cap - (lines.len() as f64 - 1.0) * line_height) * 0.5;
        let to_local = |p: DVec2| (p - DVec2::new(0.0, mid)) * scale;

        let glyphs = Self::outline_glyphs(&face, &placed, tol_units, &to_local);
        Ok(TextOutline {
            glyphs,
            origins: origins.into_iter().map(|o| to_local(o).as_vec2()).collect(),
        })
    }

    /// Glyph ids and pen positions in font units, line by line, each line
    /// centred on its advance width; also the pen position of every drawn
    /// character and tab (the `origins` of [`TextOutline`], not yet centred
    /// on the block).
    fn place_glyphs(
        face: &Face<'_>,
        lines: &[&str],
        line_height: f64,
    ) -> Result<(Vec<PlacedGlyph>, Vec<DVec2>), ShapeError> {
        let space = face.glyph_index(' ');
        let mut placed: Vec<PlacedGlyph> = Vec::new();
        let mut origins: Vec<DVec2> = Vec::new();
        for (li, line) in lines.iter().enumerate() {
            let baseline = -(li as f64) * line_height;
            let mut pen = 0.0f64;
            let mut prev: Option<GlyphId> = None;
            let first = placed.len();
            let first_origin = origins.len();
            for ch in line.chars() {
                if ch == '\t' {
                    let adv = space.and_then(|g| face.glyph_hor_advance(g)).unwrap_or(0) as f64;
                    origins.push(DVec2::new(pen, baseline));
                    pen += 4.0 * adv;
                    prev = None;
                    continue;
                }
                if ch.is_control() {
                    continue;
                }
                let g = Self::glyph(face, ch)?;
                if let Some(p) = prev {
                    pen += Self::kerning_units(face, p, g) as f64;
                }
                origins.push(DVec2::new(pen, baseline));
                placed.push((g, DVec2::new(pen, baseline)));
                pen += face.glyph_hor_advance(g).unwrap_or(0) as f64;
                prev = Some(g);
            }
            // Centre the line on its advance width.
            let shift = DVec2::new(-pen * 0.5, 0.0);
            placed[first..].iter_mut().for_each(|(_, o)| *o += shift);
            origins[first_origin..].iter_mut().for_each(|o| *o += shift);
        }
        Ok((placed, origins))
    }

    /// The flattened rings of every placed glyph that has an outline, moved
    /// to its pen position and mapped to metres by `to_local`.
    fn outline_glyphs(
        face: &Face<'_>,
        placed: &[PlacedGlyph],
        tol_units: f64,
        to_local: &impl Fn(DVec2) -> DVec2,
    ) -> Vec<Vec<Vec<Vec2>>> {
        let mut glyphs = Vec::new();
        for (g, origin) in placed {
            let mut fl = Flattener {
                tol: tol_units,
                rings: Vec::new(),
                cur: Vec::new(),
            };
            if face.outline_glyph(*g, &mut fl).is_none() {
                continue; // no outline (space)
            }
            fl.finish();
            if fl.rings.is_empty() {
                continue;
            }
            let rings: Vec<Vec<Vec2>> = fl
                .rings
                .iter()
                .map(|r| r.iter().map(|p| to_local(*p + *origin).as_vec2()).collect())
                .collect();
            glyphs.push(rings);
        }
        glyphs
    }
}

/// Rejects what [`Font::layout`] cannot lay out before the font is parsed:
/// non-finite or non-positive size and tolerance, and blank text.
fn check_layout_options(text: &str, opts: &TextOptions) -> Result<(), ShapeError> {
    finite("text size", opts.size)?;
    finite("text tolerance", opts.tolerance)?;
    finite("text line_spacing", opts.line_spacing)?;
    if opts.size <= 0.0 {
        return Err(ShapeError::InvalidParameter {
            what: "text size",
            expected: "> 0",
            got: opts.size as f64,
        });
    }
    if opts.tolerance <= 0.0 {
        return Err(ShapeError::InvalidParameter {
            what: "text tolerance",
            expected: "> 0",
            got: opts.tolerance as f64,
        });
    }
    if text.trim().is_empty() {
        return Err(ShapeError::EmptyText);
    }
    Ok(())
}

impl PlanarShape {
    /// The shape of `text` set in `font` (see the module docs of the layout).
    /// Each glyph is filled by the even-odd rule; the shape is their union.
    ///
    /// Errors: empty text, a character the font lacks (named), a corrupt font,
    /// non-positive or non-finite size.
    pub fn text(text: &str, font: &Font, opts: &TextOptions) -> Result<PlanarShape, ShapeError> {
        finite3("text center", opts.center)?;
        let outline = font.layout(text, opts)?;
        let regions: Vec<Region> = outline
            .glyphs
            .par_iter()
            .map(|rings| {
                let rings: Vec<Vec<DVec2>> = rings
                    .iter()
                    .map(|r| r.iter().map(|p| p.as_dvec2()).collect())
                    .collect();
                triangulate_even_odd(&rings)
            })
            .collect::<Result<_, _>>()?;
        PlanarShape::from_regions(regions, opts.center, opts.depth, "the text")
    }
}
