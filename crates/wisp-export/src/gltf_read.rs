//! Reading glTF (.gltf and .glb) defensively: structure from the `gltf`
//! crate (which validates indices), accessor bytes read here with every
//! offset, stride and count checked, so hostile files give errors, not panics.

use std::path::Path;

use gltf::accessor::{DataType, Dimensions};
use gltf::{Accessor, Document};

use crate::ExportError;

/// A loaded glTF document with its buffers resolved.
pub(crate) struct Loaded {
    pub doc: Document,
    pub buffers: Vec<gltf::buffer::Data>,
}

/// Parses `bytes` (the content of `path`, a .glb or .gltf) and resolves its
/// buffers: the GLB `BIN` chunk, `data:` URIs and files next to `path`.
pub(crate) fn load(path: &Path, bytes: &[u8]) -> Result<Loaded, ExportError> {
    // Inputs the gltf crate panics on (a GLB length below its header, a
    // dangling POSITION accessor) are refused first.
    wisp_shapes::check_gltf_bytes(bytes).map_err(|m| ExportError::malformed(path, m))?;
    let gltf = gltf::Gltf::from_slice(bytes)
        .map_err(|e| ExportError::malformed(path, format!("not a valid glTF file: {e}")))?;
    let base = path.parent().map(|p| {
        if p.as_os_str().is_empty() {
            Path::new(".")
        } else {
            p
        }
    });
    let gltf::Gltf { document, blob } = gltf;
    // External buffers stay beside the file: a hostile file could otherwise
    // name `/dev/zero` (read forever) or files elsewhere on the machine.
    for b in document.buffers() {
        if let gltf::buffer::Source::Uri(uri) = b.source() {
            if !uri.starts_with("data:") && !is_local_reference(uri) {
                return Err(ExportError::malformed(
                    path,
                    format!(
                        "buffer {} refers to {uri:?}, outside the file's folder \
                         (external buffers must be relative paths beside the file)",
                        b.index()
                    ),
                ));
            }
        }
    }
    let buffers = gltf::import_buffers(&document, base, blob)
        .map_err(|e| ExportError::malformed(path, format!("cannot load its buffers: {e}")))?;
    Ok(Loaded {
        doc: document,
        buffers,
    })
}

/// A relative URI without a scheme whose `..` never climbs above its folder.
fn is_local_reference(uri: &str) -> bool {
    // `:` for schemes (and Windows drives); percent-encoded dots and slashes
    // because the URI is decoded before it is opened.
    let lower = uri.to_ascii_lowercase();
    if uri.contains(':')
        || uri.starts_with(['/', '\\'])
        || ["%2e", "%2f", "%5c"].iter().any(|e| lower.contains(e))
    {
        return false;
    }
    let mut depth = 0i64;
    for part in uri.split(['/', '\\']) {
        match part {
            "" | "." => {}
            ".." => {
                depth -= 1;
                if depth < 0 {
                    return false;
                }
            }
            _ => depth += 1,
        }
    }
    true
}

fn component_size(t: DataType) -> usize {
    match t {
        DataType::I8 | DataType::U8 => 1,
        DataType::I16 | DataType::U16 => 2,
        DataType::U32 | DataType::F32 => 4,
    }
}

fn dims_count(d: Dimensions) -> usize {
    match d {
        Dimensions::Scalar => 1,
        Dimensions::Vec2 => 2,
        Dimensions::Vec3 => 3,
        Dimensions::Vec4 => 4,
        Dimensions::Mat2 => 4,
        Dimensions::Mat3 => 9,
        Dimensions::Mat4 => 16,
    }
}

/// Human name of an accessor's element type, for error messages.
pub(crate) fn type_name(a: &Accessor<'_>) -> String {
    let c = match a.data_type() {
        DataType::I8 => "i8",
        DataType::U8 => "u8",
        DataType::I16 => "i16",
        DataType::U16 => "u16",
        DataType::U32 => "u32",
        DataType::F32 => "f32",
    };
    let d = dims_count(a.dimensions());
    if d == 1 {
        c.to_string()
    } else {
        format!("{c}x{d}")
    }
}

impl Loaded {
    /// The bytes of buffer view `view`, checked against its buffer.
    fn view_bytes(&self, path: &Path, view: &gltf::buffer::View<'_>) -> Result<&[u8], ExportError> {
        let data = self
            .buffers
            .get(view.buffer().index())
            .map(|d| &d.0[..])
            .ok_or_else(|| ExportError::malformed(path, "bufferView names a missing buffer"))?;
        view.offset()
            .checked_add(view.length())
            .and_then(|end| data.get(view.offset()..end))
            .ok_or_else(|| {
                ExportError::malformed(
                    path,
                    format!("bufferView {} lies outside its buffer", view.index()),
                )
            })
    }

    /// Copies `count` elements of `elem` bytes starting at `offset` of `view`
    /// (with the view's stride) into a tightly packed vector.
    fn gather(
        &self,
        path: &Path,
        what: &str,
        view: &gltf::buffer::View<'_>,
        offset: usize,
        count: usize,
        elem: usize,
    ) -> Result<Vec<u8>, ExportError> {
        let bytes = self.view_bytes(path, view)?;
        let stride = view.stride().unwrap_or(elem);
        if stride < elem {
            return Err(ExportError::malformed(
                path,
                format!("{what}: byteStride {stride} is smaller than its element ({elem} bytes)"),
            ));
        }
        if count == 0 {
            return Ok(Vec::new());
        }
        let end = stride
            .checked_mul(count - 1)
            .and_then(|s| s.checked_add(offset))
            .and_then(|s| s.checked_add(elem));
        let src = end.and_then(|end| bytes.get(offset..end)).ok_or_else(|| {
            ExportError::malformed(
                path,
                format!(
                    "{what}: {count} elements do not fit in bufferView {}",
                    view.index()
                ),
            )
        })?;
        if stride == elem {
            return Ok(src.to_vec());
        }
        let mut out = Vec::with_capacity(count * elem);
        for i in 0..count {
            out.extend_from_slice(&src[i * stride..i * stride + elem]);
        }
        Ok(out)
    }

    /// The elements of `accessor` as tightly packed little-endian bytes
    /// (`count × components × component size`), sparse substitution applied.
    pub fn accessor_bytes(&self, path: &Path, a: &Accessor<'_>) -> Result<Vec<u8>, ExportError> {
        let what = format!("accessor {}", a.index());
        let elem = component_size(a.data_type()) * dims_count(a.dimensions());
        let count = a.count();
        let mut out = match a.view() {
            Some(view) => self.gather(path, &what, &view, a.offset(), count, elem)?,
            None => {
                // Without a view the base values are zeros; refuse sizes the
                // file could not plausibly describe before allocating them.
                if a.sparse().is_none() {
                    return Err(ExportError::malformed(
                        path,
                        format!("{what} has neither a bufferView nor sparse values"),
                    ));
                }
                let total = count
                    .checked_mul(elem)
                    .filter(|&n| n <= 1 << 28)
                    .ok_or_else(|| {
                        ExportError::malformed(path, format!("{what}: count {count} is too large"))
                    })?;
                vec![0u8; total]
            }
        };
        if let Some(sparse) = a.sparse() {
            let n = sparse.count();
            let idx = sparse.indices();
            let isize = idx.index_type().size();
            let ibytes = self.gather(path, &what, &idx.view(), idx.offset(), n, isize)?;
            let vals = sparse.values();
            let vbytes = self.gather(path, &what, &vals.view(), vals.offset(), n, elem)?;
            for k in 0..n {
                let ib = &ibytes[k * isize..(k + 1) * isize];
                let i = match isize {
                    1 => ib[0] as usize,
                    2 => u16::from_le_bytes([ib[0], ib[1]]) as usize,
                    _ => u32::from_le_bytes([ib[0], ib[1], ib[2], ib[3]]) as usize,
                };
                let dst = out
                    .get_mut(i * elem..(i + 1) * elem)
                    .filter(|_| i < count)
                    .ok_or_else(|| {
                        ExportError::malformed(
                            path,
                            format!("{what}: sparse index {i} is out of range (count {count})"),
                        )
                    })?;
                dst.copy_from_slice(&vbytes[k * elem..(k + 1) * elem]);
            }
        }
        Ok(out)
    }

    /// The accessor's values as `f32`, checked to be `dims`-component floats.
    pub fn read_f32(
        &self,
        path: &Path,
        a: &Accessor<'_>,
        dims: Dimensions,
        what: &str,
    ) -> Result<Vec<f32>, ExportError> {
        if a.data_type() != DataType::F32 || a.dimensions() != dims {
            return Err(ExportError::malformed(
                path,
                format!(
                    "{what} (accessor {}) is {}, expected f32{}",
                    a.index(),
                    type_name(a),
                    match dims_count(dims) {
                        1 => String::new(),
                        d => format!("x{d}"),
                    }
                ),
            ));
        }
        let bytes = self.accessor_bytes(path, a)?;
        Ok(bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
}

/// The scene whose nodes count: the default one, else the first one.
pub(crate) fn main_scene<'a>(
    path: &Path,
    doc: &'a Document,
) -> Result<gltf::Scene<'a>, ExportError> {
    doc.default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| ExportError::malformed(path, "the glTF file has no scene"))
}

/// Calls `visit(node, world_matrix)` for every node under the scene's roots,
/// depth first in file order. A node reached through a path longer than the
/// number of nodes means the hierarchy has a cycle (invalid glTF): an error.
pub(crate) fn walk_scene(
    path: &Path,
    doc: &Document,
    scene: &gltf::Scene<'_>,
    visit: &mut dyn FnMut(&gltf::Node<'_>, glam::Mat4) -> Result<(), ExportError>,
) -> Result<(), ExportError> {
    let limit = doc.nodes().len();
    let mut stack: Vec<(gltf::Node<'_>, glam::Mat4, usize)> = scene
        .nodes()
        .map(|n| (n, glam::Mat4::IDENTITY, 0))
        .collect();
    stack.reverse();
    let mut visits = 0usize;
    while let Some((node, parent, depth)) = stack.pop() {
        visits += 1;
        // In a valid file every node has at most one parent, so no node is
        // reached twice; this also bounds the work on a hostile file.
        if depth >= limit || visits > limit {
            return Err(ExportError::malformed(
                path,
                "the node hierarchy is not a tree (a cycle, or a node with several parents)",
            ));
        }
        let world = parent * glam::Mat4::from_cols_array_2d(&node.transform().matrix());
        visit(&node, world)?;
        let children: Vec<_> = node.children().collect();
        for child in children.into_iter().rev() {
            stack.push((child, world, depth + 1));
        }
    }
    Ok(())
}
