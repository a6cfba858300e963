//! Finding a JSON path in the scene's text, for the line and column of
//! validation errors.
//!
//! Validation works on the typed [`crate::Scene`], which has no spans; on error
//! this small scanner walks the (already parsed, so valid) text along the path
//! and returns where the value starts. It runs only when there is an error, so
//! it favours simplicity over speed.

/// One step of a JSON path.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Segment {
    Key(String),
    Index(usize),
}

/// Split `groups[1].emit.sphere` into segments. `serde_path_to_error` writes
/// the root as `.` and unknown steps as `?`; an unknown step ends the path.
fn segments(path: &str) -> Vec<Segment> {
    let mut out = Vec::new();
    let mut key = String::new();
    let mut chars = path.chars().peekable();
    let flush = |key: &mut String, out: &mut Vec<Segment>| {
        if !key.is_empty() {
            out.push(Segment::Key(std::mem::take(key)));
        }
    };
    while let Some(c) = chars.next() {
        match c {
            '.' => flush(&mut key, &mut out),
            '?' => {
                flush(&mut key, &mut out);
                return out;
            }
            '[' => {
                flush(&mut key, &mut out);
                let mut digits = String::new();
                for d in chars.by_ref() {
                    if d == ']' {
                        break;
                    }
                    digits.push(d);
                }
                match digits.parse() {
                    Ok(i) => out.push(Segment::Index(i)),
                    Err(_) => return out,
                }
            }
            c => key.push(c),
        }
    }
    flush(&mut key, &mut out);
    out
}

struct Scanner<'a> {
    b: &'a [u8],
    i: usize,
}

impl Scanner<'_> {
    fn peek(&self) -> Option<u8> {
        self.b.get(self.i).copied()
    }

    fn ws(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t' | b'\n' | b'\r')) {
            self.i += 1;
        }
    }

    fn eat(&mut self, c: u8) -> Option<()> {
        self.ws();
        if self.peek() == Some(c) {
            self.i += 1;
            Some(())
        } else {
            None
        }
    }

    /// A string token, decoded; the scanner is on its opening quote.
    fn string(&mut self) -> Option<String> {
        if self.peek() != Some(b'"') {
            return None;
        }
        self.i += 1;
        let mut out = Vec::new();
        loop {
            match self.peek()? {
                b'"' => {
                    self.i += 1;
                    return String::from_utf8(out).ok();
                }
                b'\\' => {
                    self.i += 1;
                    let e = self.peek()?;
                    self.i += 1;
                    match e {
                        b'n' => out.push(b'\n'),
                        b't' => out.push(b'\t'),
                        b'r' => out.push(b'\r'),
                        b'b' => out.push(8),
                        b'f' => out.push(12),
                        b'u' => {
                            let hex = self.b.get(self.i..self.i + 4)?;
                            self.i += 4;
                            let code =
                                u32::from_str_radix(std::str::from_utf8(hex).ok()?, 16).ok()?;
                            // Surrogate pairs never occur in scene keys; a lone
                            // one decodes to U+FFFD and simply will not match.
                            let ch = char::from_u32(code).unwrap_or('\u{fffd}');
                            let mut buf = [0u8; 4];
                            out.extend_from_slice(ch.encode_utf8(&mut buf).as_bytes());
                        }
                        other => out.push(other),
                    }
                }
                c => {
                    out.push(c);
                    self.i += 1;
                }
            }
        }
    }

    /// Skip one value of any kind.
    fn skip_value(&mut self) -> Option<()> {
        self.ws();
        match self.peek()? {
            b'"' => self.string().map(|_| ()),
            open @ (b'{' | b'[') => {
                let close = if open == b'{' { b'}' } else { b']' };
                self.i += 1;
                self.ws();
                if self.peek() == Some(close) {
                    self.i += 1;
                    return Some(());
                }
                loop {
                    if open == b'{' {
                        self.ws();
                        self.string()?;
                        self.eat(b':')?;
                    }
                    self.skip_value()?;
                    self.ws();
                    match self.peek()? {
                        b',' => self.i += 1,
                        c if c == close => {
                            self.i += 1;
                            return Some(());
                        }
                        _ => return None,
                    }
                }
            }
            _ => {
                // Number or literal: up to the next delimiter.
                while let Some(c) = self.peek() {
                    if matches!(c, b',' | b'}' | b']' | b' ' | b'\t' | b'\n' | b'\r') {
                        break;
                    }
                    self.i += 1;
                }
                Some(())
            }
        }
    }

    /// With the scanner on an object, move to the value of `key`.
    fn enter_key(&mut self, key: &str) -> Option<()> {
        self.eat(b'{')?;
        loop {
            self.ws();
            if self.peek() == Some(b'}') {
                return None;
            }
            let k = self.string()?;
            self.eat(b':')?;
            self.ws();
            if k == key {
                return Some(());
            }
            self.skip_value()?;
            self.eat(b',')?;
        }
    }

    /// With the scanner on an array, move to element `n`.
    fn enter_index(&mut self, n: usize) -> Option<()> {
        self.eat(b'[')?;
        for _ in 0..n {
            self.skip_value()?;
            self.eat(b',')?;
        }
        self.ws();
        if self.peek() == Some(b']') {
            return None;
        }
        Some(())
    }
}

/// Byte offset where the value at `path` starts. When the path goes deeper
/// than the text (a field left to its default), the offset of the deepest
/// value that exists.
pub(crate) fn offset_of_path(text: &str, path: &str) -> usize {
    let mut s = Scanner {
        b: text.as_bytes(),
        i: 0,
    };
    s.ws();
    let mut found = s.i;
    for seg in segments(path) {
        let ok = match &seg {
            Segment::Key(k) => s.enter_key(k),
            Segment::Index(n) => s.enter_index(*n),
        };
        if ok.is_none() {
            break;
        }
        s.ws();
        found = s.i;
    }
    found
}

/// 1-based line and column (in characters) of a byte offset.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.bytes().filter(|&b| b == b'\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let col = before[line_start..].chars().count() + 1;
    (line, col)
}

/// Line and column of the value at `path` (see [`offset_of_path`]).
pub(crate) fn line_col_of_path(text: &str, path: &str) -> Option<(usize, usize)> {
    if text.is_empty() {
        return None;
    }
    Some(line_col(text, offset_of_path(text, path)))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "{\n  \"a\": [1, {\"b\": \"x\\\"y\"}, [2, 3]],\n  \"c\": { \"d\": true }\n}";

    #[test]
    fn paths_split_into_keys_and_indices() {
        assert_eq!(
            segments("keyframes[2].boundary.end"),
            vec![
                Segment::Key("keyframes".into()),
                Segment::Index(2),
                Segment::Key("boundary".into()),
                Segment::Key("end".into())
            ]
        );
        assert_eq!(segments("."), vec![]);
        assert_eq!(segments("a.?.b"), vec![Segment::Key("a".into())]);
    }

    #[test]
    fn finds_nested_values() {
        assert_eq!(line_col_of_path(TEXT, "a[1].b"), Some((2, 18)));
        assert_eq!(line_col_of_path(TEXT, "a[2][1]"), Some((2, 31)));
        assert_eq!(line_col_of_path(TEXT, "c.d"), Some((3, 15)));
        assert_eq!(line_col_of_path(TEXT, ""), Some((1, 1)));
    }

    #[test]
    fn missing_steps_fall_back_to_the_deepest_value() {
        // `c.e` does not exist: the object `c` is reported.
        assert_eq!(line_col_of_path(TEXT, "c.e"), Some((3, 8)));
        assert_eq!(line_col_of_path(TEXT, "a[7]"), Some((2, 8)));
    }

    use proptest::prelude::*;
    use serde_json::Value;

    fn json() -> impl Strategy<Value = Value> {
        let leaf = prop_oneof![
            Just(Value::Null),
            any::<bool>().prop_map(Value::Bool),
            any::<i32>().prop_map(Value::from),
            // Eighths print and parse back exactly (serde_json's default float
            // parsing is not always round-trip exact).
            (-1e6f64..1e6).prop_map(|x| Value::from((x * 8.0).round() / 8.0)),
            "[a-z\"\\\\é\n ]{0,6}".prop_map(Value::String),
        ];
        leaf.prop_recursive(4, 40, 5, |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..5).prop_map(Value::Array),
                prop::collection::btree_map("[a-z_]{1,6}", inner, 0..5)
                    .prop_map(|m| Value::Object(m.into_iter().collect())),
            ]
        })
    }

    /// Every value's path and the value itself.
    fn paths(v: &Value, at: String, out: &mut Vec<(String, Value)>) {
        out.push((at.clone(), v.clone()));
        match v {
            Value::Array(items) => {
                for (i, x) in items.iter().enumerate() {
                    paths(x, format!("{at}[{i}]"), out);
                }
            }
            Value::Object(map) => {
                for (k, x) in map {
                    let p = if at.is_empty() {
                        k.clone()
                    } else {
                        format!("{at}.{k}")
                    };
                    paths(x, p, out);
                }
            }
            _ => {}
        }
    }

    proptest! {
        /// The offset found for any path is where that very value starts, in
        /// compact and in pretty-printed text.
        #[test]
        fn every_path_leads_to_its_value(v in json(), pretty in any::<bool>()) {
            let text = if pretty { serde_json::to_string_pretty(&v) } else { serde_json::to_string(&v) }
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
            let mut all = Vec::new();
            paths(&v, String::new(), &mut all);
            for (path, expected) in all {
                let o = offset_of_path(&text, &path);
                let mut values = serde_json::Deserializer::from_str(&text[o..]).into_iter::<Value>();
                let found = values.next().and_then(Result::ok);
                prop_assert_eq!(found.as_ref(), Some(&expected), "path {} in {}", path, text);
            }
        }
    }

    #[test]
    fn columns_count_characters() {
        let t = "{\"é\": 1, \"k\": 2}";
        assert_eq!(line_col_of_path(t, "k"), Some((1, 15)));
    }
}
