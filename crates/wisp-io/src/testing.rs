//! Test files shared by the crates' tests (not part of the API).

/// A small `.gltf` (JSON, about 1.4 KB for 34 levels) whose node `i` lists
/// node `i + 1` twice as its child, `levels` nodes deep, the last one with a
/// one-triangle mesh (zeros, in a `data:` URI): a walk that follows every path visits `2^levels`
/// nodes, a bounded one refuses it after `levels`.
pub fn doubling_nodes_gltf(levels: usize) -> Vec<u8> {
    let mut nodes: Vec<String> = (1..levels)
        .map(|i| format!(r#"{{"children":[{i},{i}]}}"#))
        .collect();
    nodes.push(r#"{"mesh":0}"#.into());
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[0,0,0]}}],
"bufferViews":[{{"buffer":0,"byteLength":36}}],
"buffers":[{{"byteLength":36,"uri":"data:application/octet-stream;base64,{}"}}]}}"#,
        nodes.join(","),
        "A".repeat(48)
    )
    .into_bytes()
}

/// The bytes of `tests/fuzz_regressions/NAME` (inputs the fuzz targets of
/// `fuzz/` found); panics naming the file when it cannot be read.
pub fn fuzz_input(name: &str) -> Vec<u8> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fuzz_regressions")
        .join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}
