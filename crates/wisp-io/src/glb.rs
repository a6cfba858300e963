//! The GLB container (glTF 2.0 binary): a 12-byte header (`glTF`, version 2,
//! total length), a JSON chunk padded with spaces to 4 bytes and an optional
//! BIN chunk padded with zeros to 4 bytes. Every length is a `u32`, so a
//! file is at most 4 GiB; lengths are checked, never truncated.
//!
//! [`write_head`] frames a file whose BIN payload the caller writes itself
//! (wisp-export's glb frames write it straight from the frame's own arrays,
//! without a copy); [`glb_bytes`] builds a whole file in memory.

/// The fixed GLB header: magic, version and total length.
pub const HEADER_LEN: usize = 12;
/// A chunk's header: its length and type.
pub const CHUNK_HEADER_LEN: usize = 8;

/// A GLB file would be over glTF's 4 GiB limit (its lengths are `u32`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("a {bytes}-byte glb is over glTF's 4 GiB limit")]
pub struct GlbTooLarge {
    /// The file's length, bytes.
    pub bytes: usize,
}

/// Zero bytes of BIN chunk padding, to append after a payload that is not a
/// multiple of 4 bytes long (`&PADDING[..padding(len)]`).
pub const PADDING: [u8; 3] = [0; 3];

/// The bytes that round `len` up to a multiple of 4.
pub const fn padding(len: usize) -> usize {
    (4 - len % 4) % 4
}

/// The length of a GLB file with a `json_len`-byte JSON text (before its
/// padding) and, when `bin_len` is `Some`, a BIN chunk of that payload
/// (before padding).
pub fn file_len(json_len: usize, bin_len: Option<usize>) -> Result<u32, GlbTooLarge> {
    let chunk = |len: usize| len.checked_add(padding(len) + CHUNK_HEADER_LEN);
    let bin = bin_len.map_or(Some(0), chunk);
    let total = chunk(json_len)
        .zip(bin)
        .and_then(|(json, bin)| (HEADER_LEN + json).checked_add(bin));
    let bytes = total.unwrap_or(usize::MAX);
    u32::try_from(bytes).map_err(|_| GlbTooLarge { bytes })
}

/// Appends to `out` everything of a GLB file before its BIN payload: the
/// header, the JSON chunk (`json` padded with spaces) and, when `bin_len` is
/// `Some`, the BIN chunk's header for that payload length rounded up to 4.
/// The caller then appends the payload and `&PADDING[..padding(bin_len)]`.
///
/// # Errors
/// [`GlbTooLarge`] when the file would be 4 GiB or more; `out` is unchanged.
pub fn write_head(
    out: &mut Vec<u8>,
    json: &[u8],
    bin_len: Option<usize>,
) -> Result<(), GlbTooLarge> {
    let total = file_len(json.len(), bin_len)?;
    let json_pad = padding(json.len());
    // Both lengths are below `total`, which fits.
    let json_chunk = (json.len() + json_pad) as u32;
    out.reserve(HEADER_LEN + 2 * CHUNK_HEADER_LEN + json.len() + json_pad);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&total.to_le_bytes());
    out.extend_from_slice(&json_chunk.to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(json);
    out.extend_from_slice(&b"   "[..json_pad]);
    if let Some(bin) = bin_len {
        let bin_chunk = (bin + padding(bin)) as u32;
        out.extend_from_slice(&bin_chunk.to_le_bytes());
        out.extend_from_slice(b"BIN\0");
    }
    Ok(())
}

/// A whole GLB file: the JSON chunk and, when `bin` is `Some`, a BIN chunk
/// holding it (both padded).
///
/// # Errors
/// [`GlbTooLarge`] when the file would be 4 GiB or more.
pub fn glb_bytes(json: &[u8], bin: Option<&[u8]>) -> Result<Vec<u8>, GlbTooLarge> {
    let total = file_len(json.len(), bin.map(<[u8]>::len))? as usize;
    let mut out = Vec::with_capacity(total);
    write_head(&mut out, json, bin.map(<[u8]>::len))?;
    if let Some(bin) = bin {
        out.extend_from_slice(bin);
        out.extend_from_slice(&PADDING[..padding(bin.len())]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_are_padded_and_checked() {
        assert_eq!([0, 1, 2, 3, 4, 5].map(padding), [0, 3, 2, 1, 0, 3]);
        assert_eq!(file_len(5, None), Ok(12 + 8 + 8));
        assert_eq!(file_len(8, Some(6)), Ok(12 + 8 + 8 + 8 + 8));
        assert_eq!(file_len(8, Some(0)), Ok(12 + 8 + 8 + 8));
        // 12 + 8 + 0 + 8 + bin: the largest file that fits, and one 4 bytes over.
        let largest = u32::MAX as usize - 3 - 28;
        assert_eq!(file_len(0, Some(largest)), Ok(u32::MAX - 3));
        assert_eq!(
            file_len(0, Some(largest + 1)),
            Err(GlbTooLarge { bytes: 1 << 32 })
        );
        assert!(file_len(usize::MAX - 2, None).is_err());
        let e = file_len(0, Some(usize::MAX - 1)).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("a {}-byte glb is over glTF's 4 GiB limit", usize::MAX)
        );
        let mut out = vec![7];
        assert!(write_head(&mut out, b"{}", Some(usize::MAX - 1)).is_err());
        assert_eq!(out, [7]);
    }

    #[test]
    fn the_framing_is_byte_exact() {
        let glb = glb_bytes(br#"{"a":1}"#, Some(&[1, 2, 3, 4, 5])).unwrap();
        let mut want = b"glTF".to_vec();
        want.extend_from_slice(&2u32.to_le_bytes());
        want.extend_from_slice(&44u32.to_le_bytes());
        want.extend_from_slice(&8u32.to_le_bytes());
        want.extend_from_slice(b"JSON{\"a\":1} ");
        want.extend_from_slice(&8u32.to_le_bytes());
        want.extend_from_slice(b"BIN\0");
        want.extend_from_slice(&[1, 2, 3, 4, 5, 0, 0, 0]);
        assert_eq!(glb, want);
        let head_only = glb_bytes(b"{}", None).unwrap();
        assert_eq!(head_only.len(), 24);
        assert_eq!(&head_only[20..], b"{}  ");
    }

    /// A file framed here reads back through the gltf crate: the JSON, the
    /// BIN chunk and an accessor over it.
    #[test]
    fn written_files_round_trip_through_the_gltf_crate() {
        let points: [f32; 9] = [0.0, 1.0, 2.0, -1.0, 0.5, 0.25, 3.0, 3.0, 3.0];
        let mut bin: Vec<u8> = points.iter().flat_map(|f| f.to_le_bytes()).collect();
        bin.extend_from_slice(&[7, 8]); // an odd tail: padded with zeros
        let json = serde_json::json!({
            "asset": { "version": "2.0" },
            "scene": 0,
            "scenes": [ { "nodes": [0] } ],
            "nodes": [ { "mesh": 0, "name": "n" } ],
            "meshes": [ { "primitives": [ { "attributes": { "POSITION": 0 }, "mode": 0 } ] } ],
            "accessors": [ { "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                             "min": [-1.0, 0.5, 0.25], "max": [3.0, 3.0, 3.0] } ],
            "bufferViews": [ { "buffer": 0, "byteLength": 36 } ],
            "buffers": [ { "byteLength": bin.len() } ]
        });
        let text = serde_json::to_vec(&json).unwrap();
        let bytes = glb_bytes(&text, Some(&bin)).unwrap();
        assert_eq!(bytes.len() % 4, 0);
        let glb = gltf::binary::Glb::from_slice(&bytes).unwrap();
        assert_eq!(glb.header.length as usize, bytes.len());
        assert_eq!(glb.json.len() % 4, 0);
        let blob = glb.bin.unwrap();
        assert_eq!(&blob[..bin.len()], &bin[..]);
        assert_eq!(&blob[bin.len()..], [0, 0]);
        let g = gltf::Gltf::from_slice(&bytes).unwrap();
        let prim = g.meshes().next().unwrap().primitives().next().unwrap();
        let reader = prim.reader(|_| g.blob.as_deref());
        let read: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
        assert_eq!(read, [[0.0, 1.0, 2.0], [-1.0, 0.5, 0.25], [3.0, 3.0, 3.0]]);
        assert_eq!(g.nodes().next().unwrap().name(), Some("n"));
    }
}
