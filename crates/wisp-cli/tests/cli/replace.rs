//! What a run, merge or convert may replace (issue 22, item 3): only a
//! folder holding a wisp cache and nothing else wisp did not write, never
//! one of the command's own inputs; `wisp render` writes beside the cache.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{ok, refused, run_args, s, sample};
use std::path::Path;

/// `samples/letter_s.json` (0.1 s) into `out` as glb.
fn letter_s(out: &Path, extra: &[&str]) -> String {
    let scene = sample("letter_s");
    let mut args = run_args(&scene, out, &["--format", "glb", "-q"]);
    args.extend_from_slice(extra);
    ok(&args)
}

fn manifest_files(dir: &Path) -> Vec<String> {
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    serde_json::from_value(m["files"].clone()).unwrap()
}

#[test]
fn a_rerun_keeps_the_files_wisp_did_not_write() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    letter_s(&cache, &[]);
    let listed = manifest_files(&cache);
    assert_eq!(listed.len(), 97, "{listed:?}");
    assert!(listed.iter().all(|f| f.starts_with("frame_")), "{listed:?}");
    // A re-run replaces a cache holding only its own files.
    letter_s(&cache, &[]);
    // Renders and notes someone put into the cache are not deleted.
    std::fs::create_dir(cache.join("render")).unwrap();
    std::fs::write(cache.join("render/frame_0001.png"), b"a picture").unwrap();
    std::fs::write(cache.join("notes.txt"), b"keep me").unwrap();
    let scene = sample("letter_s");
    let err = refused(&run_args(&scene, &cache, &["-q"]));
    assert!(
        err.contains("holds files it did not write (\"notes.txt\" and 1 more)"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert_eq!(std::fs::read(cache.join("notes.txt")).unwrap(), b"keep me");
    assert!(cache.join("render/frame_0001.png").exists());
    assert!(
        cache.join("frame_0097.glb").exists(),
        "the old cache is intact"
    );
    // A folder holding a copied manifest keeps its other files too.
    let docs = tmp.path().join("docs");
    std::fs::create_dir(&docs).unwrap();
    std::fs::copy(cache.join("manifest.json"), docs.join("manifest.json")).unwrap();
    std::fs::write(docs.join("thesis.tex"), b"precious").unwrap();
    let err = refused(&run_args(&scene, &docs, &["-q"]));
    assert!(err.contains("\"thesis.tex\""), "{err}");
    assert_eq!(std::fs::read(docs.join("thesis.tex")).unwrap(), b"precious");
}

/// A cache of wisp before 0.2 has no `files`: what its formats' patterns
/// name is its own, anything else (a render folder) is not.
fn drop_file_list(cache: &Path) {
    let path = cache.join("manifest.json");
    let mut m: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    m.as_object_mut().unwrap().remove("files");
    m.as_object_mut().unwrap().remove("crc32");
    std::fs::write(&path, serde_json::to_vec(&m).unwrap()).unwrap();
}

#[test]
fn an_older_cache_or_one_behind_a_link_is_judged_truthfully() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("old");
    let scene = sample("letter_s");
    ok(&run_args(
        &scene,
        &cache,
        &["--format", "glb,ply,pov", "-q"],
    ));
    drop_file_list(&cache);
    // Only its own frames and scenes: replaced.
    letter_s(&cache, &[]);
    assert_eq!(manifest_files(&cache).len(), 97);
    drop_file_list(&cache);
    std::fs::create_dir(cache.join("render")).unwrap();
    let err = refused(&run_args(&scene, &cache, &["-q"]));
    assert!(err.contains("it did not write (\"render\")"), "{err}");
    assert!(cache.join("frame_0001.glb").exists());
    // A link to a cache folder: named as a link, not "not a folder".
    let link = tmp.path().join("link");
    std::os::unix::fs::symlink(&cache, &link).unwrap();
    let err = refused(&run_args(&scene, &link, &["-q"]));
    assert!(err.contains("is a symbolic link (to "), "{err}");
    assert!(!err.contains("not a folder"), "{err}");
}

#[test]
fn merge_and_convert_never_replace_their_inputs() {
    let tmp = tempfile::tempdir().unwrap();
    let d = |n: &str| tmp.path().join(n);
    let scene = sample("letter_s");
    for i in 0..2 {
        let shard = format!("{i}/2");
        let out = d(&format!("s{i}"));
        ok(&run_args(&scene, &out, &["--shard", &shard, "-q"]));
    }
    let before = common::files(&d("s1"));
    let err = refused(&["merge", s(&d("s0")), s(&d("s1")), "--out", s(&d("s1"))]);
    assert!(err.contains("an input of this command"), "{err}");
    assert_eq!(common::files(&d("s1")), before, "the shard is untouched");
    // The USD stage would overwrite the shard's own.
    let err = refused(&[
        "merge",
        "--format",
        "usd",
        s(&d("s0")),
        s(&d("s1")),
        "--out",
        s(&d("s0")),
    ]);
    assert!(err.contains("an input of this command"), "{err}");
    ok(&["merge", s(&d("s0")), s(&d("s1")), "--out", s(&d("m")), "-q"]);
    let m = d("m");
    let err = refused(&["convert", s(&m), "--format", "ply", "--out", s(&m)]);
    assert!(
        err.contains("is ") && err.contains("an input of this command"),
        "{err}"
    );
    // Nor a folder holding the input.
    let outer = d("outer");
    std::fs::create_dir(&outer).unwrap();
    std::fs::rename(&m, outer.join("m")).unwrap();
    let err = refused(&[
        "convert",
        s(&outer.join("m")),
        "--format",
        "ply",
        "--out",
        s(&outer),
    ]);
    assert!(err.contains("holds "), "{err}");
    assert!(outer.join("m/manifest.json").exists());
}

#[test]
fn render_writes_beside_the_cache_so_a_rerun_replaces_it() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("shot");
    letter_s(&cache, &[]);
    ok(&["render", s(&cache), "--frames", "1", "--size", "64x36"]);
    let png = tmp.path().join("shot.render/frame_0001.png");
    assert!(png.exists(), "no {}", png.display());
    assert!(!cache.join("render").exists());
    // The cache holds only what wisp wrote: the next run replaces it.
    letter_s(&cache, &[]);
    assert!(png.exists());
}

/// Every file of a cache has its CRC-32 in the manifest, also those no
/// encoder hashes while writing (pc2's growing file, patched at the end).
#[test]
fn every_file_of_a_cache_has_its_crc32() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let scene = sample("letter_s");
    ok(&run_args(&scene, &cache, &["--format", "glb,pc2", "-q"]));
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cache.join("manifest.json")).unwrap()).unwrap();
    let files = manifest_files(&cache);
    assert!(files.iter().any(|f| f.ends_with(".pc2")), "{files:?}");
    for f in &files {
        let want = m["crc32"][f]
            .as_u64()
            .unwrap_or_else(|| panic!("{f} has no crc32"));
        let got = crc32fast::hash(&std::fs::read(cache.join(f)).unwrap());
        assert_eq!(u64::from(got), want, "{f}");
    }
}
