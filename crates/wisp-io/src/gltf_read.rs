//! Reading glTF (.gltf and .glb) defensively: a guard against inputs the
//! `gltf` crate panics on ([`check_gltf_bytes`]), structure from the `gltf`
//! crate (which validates indices), accessor bytes read here with every
//! offset, stride and count checked, and one node walk bounded by the number
//! of nodes ([`walk_nodes`]), so hostile files give errors, not panics,
//! endless loops or exhausted memory.

use std::path::Path;

use gltf::accessor::{DataType, Dimensions};
use gltf::{Accessor, Document};

use crate::IoError;

/// A loaded glTF document with its buffers resolved.
pub struct Loaded {
    /// The document's structure.
    pub doc: Document,
    /// Its buffers' bytes, by buffer index.
    pub buffers: Vec<gltf::buffer::Data>,
}

/// Parses `bytes` (the content of `path`, a .glb or .gltf) and resolves its
/// buffers: the GLB `BIN` chunk, `data:` URIs and files next to `path`.
pub fn load(path: &Path, bytes: &[u8]) -> Result<Loaded, IoError> {
    // Inputs the gltf crate panics on (a GLB length below its header, a
    // dangling POSITION accessor) are refused first.
    check_gltf_bytes(bytes).map_err(|m| IoError::malformed(path, m))?;
    let gltf = gltf::Gltf::from_slice(bytes)
        .map_err(|e| IoError::malformed(path, format!("not a valid glTF file: {e}")))?;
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
                return Err(IoError::malformed(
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
        .map_err(|e| IoError::malformed(path, format!("cannot load its buffers: {e}")))?;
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
pub fn type_name(a: &Accessor<'_>) -> String {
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
    fn view_bytes(&self, path: &Path, view: &gltf::buffer::View<'_>) -> Result<&[u8], IoError> {
        let data = self
            .buffers
            .get(view.buffer().index())
            .map(|d| &d.0[..])
            .ok_or_else(|| IoError::malformed(path, "bufferView names a missing buffer"))?;
        view.offset()
            .checked_add(view.length())
            .and_then(|end| data.get(view.offset()..end))
            .ok_or_else(|| {
                IoError::malformed(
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
    ) -> Result<Vec<u8>, IoError> {
        let bytes = self.view_bytes(path, view)?;
        let stride = view.stride().unwrap_or(elem);
        if stride < elem {
            return Err(IoError::malformed(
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
            IoError::malformed(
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
    pub fn accessor_bytes(&self, path: &Path, a: &Accessor<'_>) -> Result<Vec<u8>, IoError> {
        let what = format!("accessor {}", a.index());
        let elem = component_size(a.data_type()) * dims_count(a.dimensions());
        let count = a.count();
        let mut out = match a.view() {
            Some(view) => self.gather(path, &what, &view, a.offset(), count, elem)?,
            None => {
                // Without a view the base values are zeros; refuse sizes the
                // file could not plausibly describe before allocating them.
                if a.sparse().is_none() {
                    return Err(IoError::malformed(
                        path,
                        format!("{what} has neither a bufferView nor sparse values"),
                    ));
                }
                let total = count
                    .checked_mul(elem)
                    .filter(|&n| n <= 1 << 28)
                    .ok_or_else(|| {
                        IoError::malformed(path, format!("{what}: count {count} is too large"))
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
                        IoError::malformed(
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
    ) -> Result<Vec<f32>, IoError> {
        if a.data_type() != DataType::F32 || a.dimensions() != dims {
            return Err(IoError::malformed(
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
pub fn main_scene<'a>(path: &Path, doc: &'a Document) -> Result<gltf::Scene<'a>, IoError> {
    doc.default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| IoError::malformed(path, "the glTF file has no scene"))
}

/// The order in which [`walk_nodes`] visits siblings (always depth first,
/// a node before its children).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    /// Roots and children in file order.
    File,
    /// The last root and the last child first: the mesh reader's order,
    /// which fixes its triangle order (and so its samples).
    LastFirst,
}

/// Why [`walk_nodes`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WalkError {
    /// A node was reached more often than the file has nodes: a cycle, or a
    /// node listed as the child of several nodes (both invalid glTF). The
    /// walk stops there, so a small file whose nodes each list the next one
    /// twice cannot make it visit 2^depth paths.
    #[error("the node hierarchy is not a tree (a cycle, or a node with several parents)")]
    NotATree,
    /// A node deeper than the `max_depth` asked for.
    #[error("the node hierarchy is deeper than {0}")]
    TooDeep(usize),
}

/// Every node under `roots`, depth first in `order`, each with the value
/// `step(node, parent's value)` (the roots' parent value is `root`): a
/// world transform, say, in whatever precision the caller composes it.
///
/// The walk visits at most `node_count` nodes (a valid file's hierarchy is
/// a set of disjoint trees, so none is reached twice) and, with `max_depth`,
/// no node deeper than that (roots are at depth 0).
///
/// # Errors
/// [`WalkError`] on the first visit past either bound.
pub fn walk_nodes<'a, T: Copy>(
    roots: impl Iterator<Item = gltf::Node<'a>>,
    node_count: usize,
    order: Order,
    max_depth: Option<usize>,
    root: T,
    mut step: impl FnMut(&gltf::Node<'a>, T) -> T,
) -> Result<Vec<(gltf::Node<'a>, T)>, WalkError> {
    // Popped from the end: file order pushes siblings reversed.
    let mut stack: Vec<(gltf::Node<'a>, T, usize)> = roots.map(|n| (n, root, 0)).collect();
    if order == Order::File {
        stack.reverse();
    }
    let mut out = Vec::new();
    while let Some((node, parent, depth)) = stack.pop() {
        if out.len() >= node_count {
            return Err(WalkError::NotATree);
        }
        if max_depth.is_some_and(|m| depth > m) {
            return Err(WalkError::TooDeep(max_depth.unwrap_or(depth)));
        }
        let value = step(&node, parent);
        let first = stack.len();
        stack.extend(node.children().map(|c| (c, value, depth + 1)));
        if order == Order::File {
            stack[first..].reverse();
        }
        out.push((node, value));
    }
    Ok(out)
}

/// The nodes of `scene` (see [`main_scene`]) in file order with their world
/// transforms (f32), bounded by the file's node count.
///
/// # Errors
/// [`IoError::Malformed`] naming `path` when the hierarchy is not a tree.
pub fn scene_nodes<'a>(
    path: &Path,
    doc: &'a Document,
    scene: &gltf::Scene<'a>,
) -> Result<Vec<(gltf::Node<'a>, glam::Mat4)>, IoError> {
    walk_nodes(
        scene.nodes(),
        doc.nodes().len(),
        Order::File,
        None,
        glam::Mat4::IDENTITY,
        |node, parent| parent * glam::Mat4::from_cols_array_2d(&node.transform().matrix()),
    )
    .map_err(|e| IoError::malformed(path, e.to_string()))
}

/// Checks on glTF / GLB bytes before the gltf crate parses them, for inputs
/// it panics on (both found by the fuzz targets):
/// - a GLB header declaring a total length shorter than the 12-byte header
///   (it subtracts 12 unchecked: an overflow panic with overflow checks on);
/// - a primitive whose `POSITION` names an accessor that does not exist (its
///   validation indexes the accessor list before checking the index).
pub fn check_gltf_bytes(bytes: &[u8]) -> Result<(), String> {
    let json: &[u8] = if let Some(rest) = bytes.strip_prefix(b"glTF") {
        let len = rest
            .get(4..8)
            .and_then(|b| <[u8; 4]>::try_from(b).ok())
            .map(u32::from_le_bytes);
        if let Some(len) = len.filter(|len| *len < 12) {
            return Err(format!(
                "the GLB header declares a length of {len} bytes, less than the 12-byte header"
            ));
        }
        // Anything else wrong with the container is the parser's to report.
        match gltf::binary::Glb::from_slice(bytes) {
            Ok(glb) => return check_position_indices(&glb.json),
            Err(_) => return Ok(()),
        }
    } else {
        bytes
    };
    check_position_indices(json)
}

/// Every primitive's `POSITION` must name an existing accessor.
fn check_position_indices(json: &[u8]) -> Result<(), String> {
    // Lossy: the gltf parser skips unknown keys without checking their UTF-8
    // (the fuzz targets found a key with a stray byte), so this must too.
    let text = String::from_utf8_lossy(json);
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return Ok(()); // the parser reports the syntax error
    };
    let accessors = v
        .get("accessors")
        .and_then(|a| a.as_array())
        .map_or(0, Vec::len);
    let meshes = v.get("meshes").and_then(|m| m.as_array());
    for (mi, mesh) in meshes.into_iter().flatten().enumerate() {
        let prims = mesh.get("primitives").and_then(|p| p.as_array());
        for (pi, prim) in prims.into_iter().flatten().enumerate() {
            let pos = prim.get("attributes").and_then(|a| a.get("POSITION"));
            if let Some(i) = pos.and_then(|i| i.as_u64()) {
                if i >= accessors as u64 {
                    return Err(format!(
                        "mesh {mi} primitive {pi}: POSITION refers to accessor {i}, \
                         but the file has {accessors} accessor(s)"
                    ));
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Node 0 has children 1 and 2, node 2 has child 3; scene roots 0 and 4.
    const TREE: &str = r#"{"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0,4]}],
        "nodes":[{"children":[1,2]},{},{"children":[3]},{},{"translation":[1,0,0]}]}"#;

    fn order(doc: &Document, order: Order) -> Vec<(usize, usize)> {
        let scene = doc.scenes().next().unwrap();
        walk_nodes(scene.nodes(), doc.nodes().len(), order, None, 0, |_, d| {
            d + 1
        })
        .unwrap()
        .into_iter()
        .map(|(n, depth)| (n.index(), depth))
        .collect()
    }

    #[test]
    fn the_walk_is_depth_first_in_either_order() {
        let doc = gltf::Gltf::from_slice(TREE.as_bytes()).unwrap().document;
        assert_eq!(
            order(&doc, Order::File),
            [(0, 1), (1, 2), (2, 2), (3, 3), (4, 1)]
        );
        assert_eq!(
            order(&doc, Order::LastFirst),
            [(4, 1), (0, 1), (2, 2), (3, 3), (1, 2)]
        );
        let scene = doc.scenes().next().unwrap();
        let deep = walk_nodes(scene.nodes(), 5, Order::File, Some(1), (), |_, ()| ());
        assert_eq!(deep.unwrap_err(), WalkError::TooDeep(1));
        let path = Path::new("t.gltf");
        let world = scene_nodes(path, &doc, &scene).unwrap();
        assert_eq!(world[4].1.w_axis.x, 1.0);
    }

    /// 34 levels of nodes that each list the next twice: 2^34 paths, refused
    /// after 34 visits (the mesh reader used to take 6 GB on it).
    #[test]
    fn a_node_listed_twice_stops_the_walk_at_once() {
        let bytes = crate::testing::doubling_nodes_gltf(34);
        assert!(bytes.len() < 1500, "{} bytes", bytes.len());
        check_gltf_bytes(&bytes).unwrap();
        let doc = gltf::Gltf::from_slice(&bytes).unwrap().document;
        let scene = doc.scenes().next().unwrap();
        for o in [Order::File, Order::LastFirst] {
            let walk = walk_nodes(
                scene.nodes(),
                doc.nodes().len(),
                o,
                Some(256),
                (),
                |_, ()| (),
            );
            assert_eq!(walk.unwrap_err(), WalkError::NotATree);
        }
        let path = Path::new("dir/x.gltf");
        let e = scene_nodes(path, &doc, &scene).unwrap_err().to_string();
        assert_eq!(
            e,
            "dir/x.gltf: the node hierarchy is not a tree (a cycle, or a node with several parents)"
        );
        let e = crate::read_points(&std::env::temp_dir().join("no-such-wisp-file.gltf"));
        assert!(matches!(e, Err(IoError::Io { .. })));
    }
}
