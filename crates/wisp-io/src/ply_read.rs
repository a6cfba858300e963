//! A small, defensive PLY parser: ascii, binary little and big endian, any
//! elements and properties (lists included), read row by row.
//!
//! It never trusts the header: counts are checked against the bytes that are
//! really there before anything is allocated, so a hostile or truncated file
//! gives an error, not a panic or an out-of-memory abort.

use std::path::Path;

use crate::IoError;

/// How the body after `end_header` is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// `format ascii 1.0`.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLe,
    /// `format binary_big_endian 1.0`.
    BinaryBe,
}

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    /// `char` / `int8`.
    I8,
    /// `uchar` / `uint8`.
    U8,
    /// `short` / `int16`.
    I16,
    /// `ushort` / `uint16`.
    U16,
    /// `int` / `int32`.
    I32,
    /// `uint` / `uint32`.
    U32,
    /// `float` / `float32`.
    F32,
    /// `double` / `float64`.
    F64,
}

impl Scalar {
    fn parse(word: &str) -> Option<Self> {
        Some(match word {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    /// Size in bytes in binary bodies.
    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    /// Decodes one value from exactly `self.size()` bytes.
    fn decode(self, b: &[u8], big_endian: bool) -> f64 {
        macro_rules! num {
            ($t:ty, $n:literal) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big_endian {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self {
            Self::I8 => num!(i8, 1),
            Self::U8 => num!(u8, 1),
            Self::I16 => num!(i16, 2),
            Self::U16 => num!(u16, 2),
            Self::I32 => num!(i32, 4),
            Self::U32 => num!(u32, 4),
            Self::F32 => num!(f32, 4),
            Self::F64 => num!(f64, 8),
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }
}

/// A property of an element.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Kind {
    /// One number per row.
    Scalar(Scalar),
    /// A count, then that many items, per row.
    List {
        /// The count's type.
        count: Scalar,
        /// The items' type.
        item: Scalar,
    },
}

/// One `property` line.
#[derive(Debug, Clone)]
pub struct Property {
    /// The property's name.
    pub name: String,
    /// Its type.
    pub kind: Kind,
}

/// One `element` line and its properties.
#[derive(Debug, Clone)]
pub struct Element {
    /// The element's name (`vertex`, `face`, ...).
    pub name: String,
    /// Its row count, as declared.
    pub count: usize,
    /// Its properties, in order.
    pub props: Vec<Property>,
}

impl Element {
    /// Index of the scalar property `name` among this element's scalar
    /// properties (the positions in the `row` slices handed to callbacks).
    pub fn scalar_index(&self, name: &str) -> Option<usize> {
        self.props
            .iter()
            .filter(|p| matches!(p.kind, Kind::Scalar(_)))
            .position(|p| p.name == name)
    }

    /// The property `name`, if the element has one.
    pub fn property(&self, name: &str) -> Option<&Property> {
        self.props.iter().find(|p| p.name == name)
    }

    fn scalar_count(&self) -> usize {
        self.props
            .iter()
            .filter(|p| matches!(p.kind, Kind::Scalar(_)))
            .count()
    }

    /// Row size in bytes when the element has no list property.
    fn fixed_row_size(&self) -> Option<usize> {
        self.props
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => Some(s.size()),
                Kind::List { .. } => None,
            })
            .sum()
    }

    /// The smallest number of body bytes one row can take (binary), used to
    /// reject impossible counts before allocating.
    fn min_row_size(&self) -> usize {
        self.props
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => s.size(),
                Kind::List { count, .. } => count.size(),
            })
            .sum()
    }
}

/// A parsed header.
#[derive(Debug, Clone)]
pub struct Header {
    /// How the body is stored.
    pub encoding: Encoding,
    /// The elements, in file order.
    pub elements: Vec<Element>,
    /// The text of the `comment` lines, in order.
    pub comments: Vec<String>,
    /// Byte offset of the body.
    pub body: usize,
}

impl Header {
    /// The index and description of the element `name`, if any.
    pub fn element(&self, name: &str) -> Option<(usize, &Element)> {
        self.elements
            .iter()
            .enumerate()
            .find(|(_, e)| e.name == name)
    }
}

/// Parses the header of `bytes`, a whole PLY file read from `path`.
pub fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header, IoError> {
    let bad = |m: String| IoError::malformed(path, m);
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut comments = Vec::new();
    loop {
        if pos >= bytes.len() {
            return Err(bad(if line_no == 0 {
                "empty file, not a PLY file".into()
            } else {
                "header has no `end_header` line (truncated file?)".into()
            }));
        }
        let rest = &bytes[pos..];
        let (raw, next) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (&rest[..i], pos + i + 1),
            None => (rest, bytes.len()),
        };
        line_no += 1;
        pos = next;
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        if line_no == 1 {
            if raw != b"ply" {
                return Err(bad("not a PLY file (the first line is not `ply`)".into()));
            }
            continue;
        }
        let line = std::str::from_utf8(raw)
            .map_err(|_| bad(format!("header line {line_no} is not text")))?;
        let mut words = line.split_ascii_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        let words: Vec<&str> = words.collect();
        match keyword {
            "comment" => comments.push(line.trim_start()["comment".len()..].trim().to_string()),
            "obj_info" => {}
            "format" => encoding = Some(parse_format(&words, line_no).map_err(bad)?),
            "element" => elements.push(parse_element(&words, line_no).map_err(bad)?),
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(bad(format!(
                        "header line {line_no}: property before any element"
                    )));
                };
                element
                    .props
                    .push(parse_property(&words, line_no).map_err(bad)?);
            }
            "end_header" => break,
            other => {
                return Err(bad(format!(
                    "header line {line_no}: unknown keyword `{other}`"
                )))
            }
        }
    }
    let encoding = encoding.ok_or_else(|| bad("header has no `format` line".into()))?;
    Ok(Header {
        encoding,
        elements,
        comments,
        body: pos,
    })
}

/// The encoding of a `format` line's words (after the keyword).
fn parse_format(words: &[&str], line_no: usize) -> Result<Encoding, String> {
    let enc = match words.first().copied() {
        Some("ascii") => Encoding::Ascii,
        Some("binary_little_endian") => Encoding::BinaryLe,
        Some("binary_big_endian") => Encoding::BinaryBe,
        other => {
            return Err(format!(
                "header line {line_no}: unknown format `{}`",
                other.unwrap_or("")
            ))
        }
    };
    if words.get(1).is_some_and(|v| *v != "1.0") {
        return Err(format!(
            "header line {line_no}: PLY version `{}` is not supported (only 1.0)",
            words[1]
        ));
    }
    Ok(enc)
}

/// The element of an `element NAME COUNT` line's words, without properties.
fn parse_element(words: &[&str], line_no: usize) -> Result<Element, String> {
    let (Some(name), Some(count)) = (words.first(), words.get(1)) else {
        return Err(format!(
            "header line {line_no}: expected `element NAME COUNT`"
        ));
    };
    let count: usize = count.parse().map_err(|_| {
        format!("header line {line_no}: element count `{count}` is not a non-negative integer")
    })?;
    Ok(Element {
        name: (*name).to_string(),
        count,
        props: Vec::new(),
    })
}

/// The property of a `property TYPE NAME` or `property list COUNT ITEM NAME`
/// line's words.
fn parse_property(words: &[&str], line_no: usize) -> Result<Property, String> {
    let ty = |w: Option<&&str>| -> Result<Scalar, String> {
        let w = w.copied().unwrap_or("");
        Scalar::parse(w)
            .ok_or_else(|| format!("header line {line_no}: unknown property type `{w}`"))
    };
    let (kind, name) = if words.first() == Some(&"list") {
        let count = ty(words.get(1))?;
        if !count.is_integer() {
            return Err(format!(
                "header line {line_no}: list count type must be an integer type"
            ));
        }
        (
            Kind::List {
                count,
                item: ty(words.get(2))?,
            },
            words.get(3),
        )
    } else {
        (Kind::Scalar(ty(words.first())?), words.get(1))
    };
    let Some(name) = name else {
        return Err(format!("header line {line_no}: property has no name"));
    };
    Ok(Property {
        name: (*name).to_string(),
        kind,
    })
}

/// Walks the body of every element in order and calls `row(values)` for each
/// row of element `wanted`, with the values of its scalar properties in header
/// order (list properties are skipped). Other elements are skipped.
///
/// `row(i, values)` is called with the row index `i`; the element's count in
/// the header has been checked against the file size before the first call,
/// so a caller may reserve that many rows at `i == 0`.
pub fn read_rows(
    path: &Path,
    bytes: &[u8],
    header: &Header,
    wanted: usize,
    mut row: impl FnMut(usize, &[f64]) -> Result<(), IoError>,
) -> Result<(), IoError> {
    read_rows_with_list(path, bytes, header, wanted, None, |i, values, _| {
        row(i, values)
    })
}

/// [`read_rows`], also handing each row's items of the list property
/// `list` (its index in the element's `props`, e.g. a face's
/// `vertex_indices`) as the third argument: `row(i, scalars, items)`.
/// Items are whatever numbers the file holds (a caller checks that indices
/// are integers in range); their count was checked against the bytes left.
pub fn read_rows_with_list(
    path: &Path,
    bytes: &[u8],
    header: &Header,
    wanted: usize,
    list: Option<usize>,
    mut row: impl FnMut(usize, &[f64], &[f64]) -> Result<(), IoError>,
) -> Result<(), IoError> {
    let body = bytes.get(header.body..).unwrap_or(&[]);
    let want = Wanted {
        element: wanted,
        list,
    };
    match header.encoding {
        Encoding::Ascii => read_ascii(path, body, header, want, &mut row),
        Encoding::BinaryLe | Encoding::BinaryBe => read_binary(
            path,
            body,
            header,
            want,
            header.encoding == Encoding::BinaryBe,
            &mut row,
        ),
    }
}

/// Which element's rows go to the callback, and which of its list
/// properties (by index in `props`) is read rather than skipped.
#[derive(Debug, Clone, Copy)]
struct Wanted {
    element: usize,
    list: Option<usize>,
}

/// The per-row callback of [`read_rows_with_list`].
type RowFn<'a> = dyn FnMut(usize, &[f64], &[f64]) -> Result<(), IoError> + 'a;

fn truncated(path: &Path, el: &Element, i: usize) -> IoError {
    IoError::malformed(
        path,
        format!(
            "truncated file: it ends in {} {} of {} declared by the header",
            el.name,
            i + 1,
            el.count
        ),
    )
}

fn read_binary(
    path: &Path,
    body: &[u8],
    header: &Header,
    want: Wanted,
    big: bool,
    row: &mut RowFn<'_>,
) -> Result<(), IoError> {
    let wanted = want.element;
    let mut items: Vec<f64> = Vec::new();
    let mut pos = 0usize;
    for (ei, el) in header.elements.iter().enumerate() {
        let remaining = body.len() - pos;
        // A row takes at least min_row_size bytes: reject impossible counts
        // before looping (or allocating) over them.
        let min = el.min_row_size();
        if min > 0 && el.count > remaining / min {
            let whole = remaining / min;
            return Err(truncated(path, el, whole.min(el.count)));
        }
        let mut values = vec![0f64; el.scalar_count()];
        if ei != wanted {
            if let Some(size) = el.fixed_row_size() {
                // Checked above: count * size <= remaining.
                pos += el.count * size;
                continue;
            }
        }
        for i in 0..el.count {
            let mut vi = 0;
            items.clear();
            for (pi, p) in el.props.iter().enumerate() {
                match p.kind {
                    Kind::Scalar(s) => {
                        let b = body
                            .get(pos..pos + s.size())
                            .ok_or_else(|| truncated(path, el, i))?;
                        values[vi] = s.decode(b, big);
                        vi += 1;
                        pos += s.size();
                    }
                    Kind::List { count, item } => {
                        let (row_at, keep) = (
                            (el, i, p.name.as_str()),
                            ei == wanted && want.list == Some(pi),
                        );
                        let items = keep.then_some(&mut items);
                        pos = binary_list(path, body, pos, (count, item, big), row_at, items)?;
                    }
                }
            }
            if ei == wanted {
                row(i, &values, &items)?;
            }
        }
    }
    Ok(())
}

/// Reads (into `items`, when given) or skips the binary list at `pos` of
/// property `name` in row `i` of `el`; returns the position after it.
fn binary_list(
    path: &Path,
    body: &[u8],
    mut pos: usize,
    (count, item, big): (Scalar, Scalar, bool),
    (el, i, name): (&Element, usize, &str),
    items: Option<&mut Vec<f64>>,
) -> Result<usize, IoError> {
    let b = body
        .get(pos..pos + count.size())
        .ok_or_else(|| truncated(path, el, i))?;
    let n = count.decode(b, big);
    pos += count.size();
    if n < 0.0 {
        return Err(IoError::malformed(
            path,
            format!("{} {}: list `{name}` has a negative length", el.name, i + 1),
        ));
    }
    // n came from an integer of at most 32 bits: exact.
    let skip = (n as usize).saturating_mul(item.size());
    if skip > body.len() - pos {
        return Err(truncated(path, el, i));
    }
    if let Some(items) = items {
        // Checked above: the items are all there.
        items.extend(
            body[pos..pos + skip]
                .chunks_exact(item.size())
                .map(|b| item.decode(b, big)),
        );
    }
    Ok(pos + skip)
}

fn read_ascii(
    path: &Path,
    body: &[u8],
    header: &Header,
    want: Wanted,
    row: &mut RowFn<'_>,
) -> Result<(), IoError> {
    let mut items: Vec<f64> = Vec::new();
    let mut tokens = body
        .split(|b| b.is_ascii_whitespace())
        .filter(|t| !t.is_empty());
    for (ei, el) in header.elements.iter().enumerate() {
        // Every value takes at least two bytes (a digit and a separator).
        let min_values = el.props.len().max(1);
        if el.count > (body.len() / 2 + 1) / min_values {
            return Err(truncated(
                path,
                el,
                ((body.len() / 2 + 1) / min_values).min(el.count),
            ));
        }
        let mut values = vec![0f64; el.scalar_count()];
        let list = if ei == want.element { want.list } else { None };
        for i in 0..el.count {
            items.clear();
            ascii_row(path, el, i, &mut tokens, &mut values, (list, &mut items))?;
            if ei == want.element {
                row(i, &values, &items)?;
            }
        }
    }
    if tokens.next().is_some() {
        let summary: Vec<String> = header
            .elements
            .iter()
            .map(|e| format!("{} {}", e.count, e.name))
            .collect();
        return Err(IoError::malformed(
            path,
            format!(
                "count mismatch: the header declares {} but more values follow",
                summary.join(", ")
            ),
        ));
    }
    Ok(())
}

/// Reads row `i` of `el` from `tokens`: its scalars into `values`, its lists
/// checked and skipped, except the list `keep.0` (an index in `props`) whose
/// items go to `keep.1`.
fn ascii_row<'t>(
    path: &Path,
    el: &Element,
    i: usize,
    tokens: &mut impl Iterator<Item = &'t [u8]>,
    values: &mut [f64],
    keep: (Option<usize>, &mut Vec<f64>),
) -> Result<(), IoError> {
    let (list, items) = keep;
    let mut vi = 0;
    for (pi, p) in el.props.iter().enumerate() {
        let t = tokens.next().ok_or_else(|| truncated(path, el, i))?;
        let v = parse_number(t).ok_or_else(|| not_a_number(path, el, i, t))?;
        match p.kind {
            Kind::Scalar(_) => {
                values[vi] = v;
                vi += 1;
            }
            Kind::List { .. } => {
                if v < 0.0 || v.fract() != 0.0 {
                    return Err(IoError::malformed(
                        path,
                        format!(
                            "{} {}: list `{}` length `{}` is not a count",
                            el.name,
                            i + 1,
                            p.name,
                            String::from_utf8_lossy(t)
                        ),
                    ));
                }
                for _ in 0..(v as u64) {
                    let t = tokens.next().ok_or_else(|| truncated(path, el, i))?;
                    let x = parse_number(t).ok_or_else(|| not_a_number(path, el, i, t))?;
                    if list == Some(pi) {
                        items.push(x);
                    }
                }
            }
        }
    }
    Ok(())
}

/// The error for a token `t` of row `i` of `el` that is not a number.
fn not_a_number(path: &Path, el: &Element, i: usize, t: &[u8]) -> IoError {
    IoError::malformed(
        path,
        format!(
            "{} {}: `{}` is not a number",
            el.name,
            i + 1,
            String::from_utf8_lossy(t)
        ),
    )
}

fn parse_number(t: &[u8]) -> Option<f64> {
    std::str::from_utf8(t).ok()?.parse::<f64>().ok()
}
