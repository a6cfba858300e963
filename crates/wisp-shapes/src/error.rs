//! The error type of every fallible constructor in this crate.

use thiserror::Error;

/// Why a shape could not be built. Every message is one line, names the
/// offending input (ring, point, character, file) and says what was expected.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ShapeError {
    /// A coordinate or parameter is NaN or infinite.
    #[error("{what} is not a finite number")]
    NotFinite {
        /// Which value, e.g. "polygon ring 0, point 3".
        what: String,
    },
    /// A coordinate or size is beyond [`crate::MAX_COORDINATE`] in magnitude.
    #[error("{what} reaches {value:e} m, beyond the ±1e12 m shapes can be computed with in f32")]
    TooLarge {
        /// Which value, e.g. "mesh vertices".
        what: String,
        /// Its magnitude, m.
        value: f64,
    },
    /// A parameter is out of its valid range.
    #[error("{what} must be {expected} (got {got})")]
    InvalidParameter {
        /// The parameter's name.
        what: &'static str,
        /// The valid range, in words.
        expected: &'static str,
        /// The value given.
        got: f64,
    },
    /// A polygon ring has fewer than three distinct points.
    #[error("polygon ring {ring} has {points} distinct point(s); at least 3 are needed")]
    TooFewPoints {
        /// Ring index: 0 is the outline, 1.. are the holes.
        ring: usize,
        /// Distinct points found.
        points: usize,
    },
    /// The filled region has no area (collinear points, holes cancelling the outline...).
    #[error("{what} encloses no area")]
    ZeroArea {
        /// What was being built.
        what: String,
    },
    /// The constrained triangulation failed on this input (coordinates out of
    /// the range spade accepts, or an internal failure of the triangulator).
    #[error("triangulation failed: {0}")]
    Triangulation(String),
    /// An empty text string (or one made only of whitespace).
    #[error("the text is empty (nothing to draw)")]
    EmptyText,
    /// The font has no glyph for a character of the text.
    #[error("the font has no glyph for {ch:?} (U+{code:04X})")]
    MissingGlyph {
        /// The character.
        ch: char,
        /// Its code point.
        code: u32,
    },
    /// The font bytes are not a usable TrueType/OpenType font.
    #[error("invalid font: {0}")]
    Font(String),
    /// The image bytes could not be decoded.
    #[error("invalid image: {0}")]
    Image(String),
    /// No pixel passes the threshold.
    #[error(
        "no pixel of the {width}x{height} image passes threshold {threshold} (invert: {invert})"
    )]
    EmptyImage {
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
        /// The threshold used.
        threshold: f32,
        /// Whether the test was inverted.
        invert: bool,
    },
    /// The mesh file could not be parsed, or a file it references is missing.
    #[error("invalid mesh: {0}")]
    Mesh(String),
    /// The mesh has no (non-degenerate) triangles.
    #[error("the mesh has no non-degenerate triangles")]
    EmptyMesh,
}
