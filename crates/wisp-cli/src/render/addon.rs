//! The Blender addon, embedded in the binary: `wisp render --engine
//! blender` writes it out and runs its `render.py`, so an installed `wisp`
//! needs no checkout.

/// The addon, embedded: (file name, contents).
pub(super) const ADDON: &[(&str, &str)] = &[
    (
        "__init__.py",
        include_str!("../../../../blender_addon/wisp_blender/__init__.py"),
    ),
    (
        "blender_manifest.toml",
        include_str!("../../../../blender_addon/wisp_blender/blender_manifest.toml"),
    ),
    (
        "build.py",
        include_str!("../../../../blender_addon/wisp_blender/build.py"),
    ),
    (
        "cache.py",
        include_str!("../../../../blender_addon/wisp_blender/cache.py"),
    ),
    (
        "forces.py",
        include_str!("../../../../blender_addon/wisp_blender/forces.py"),
    ),
    (
        "glb.py",
        include_str!("../../../../blender_addon/wisp_blender/glb.py"),
    ),
    (
        "handlers.py",
        include_str!("../../../../blender_addon/wisp_blender/handlers.py"),
    ),
    (
        "manifest.py",
        include_str!("../../../../blender_addon/wisp_blender/manifest.py"),
    ),
    (
        "operators.py",
        include_str!("../../../../blender_addon/wisp_blender/operators.py"),
    ),
    (
        "panel.py",
        include_str!("../../../../blender_addon/wisp_blender/panel.py"),
    ),
    (
        "props.py",
        include_str!("../../../../blender_addon/wisp_blender/props.py"),
    ),
    (
        "render.py",
        include_str!("../../../../blender_addon/wisp_blender/render.py"),
    ),
    (
        "runner.py",
        include_str!("../../../../blender_addon/wisp_blender/runner.py"),
    ),
    (
        "setup.py",
        include_str!("../../../../blender_addon/wisp_blender/setup.py"),
    ),
    (
        "shot_gather.py",
        include_str!("../../../../blender_addon/wisp_blender/shot_gather.py"),
    ),
    (
        "shot_ops.py",
        include_str!("../../../../blender_addon/wisp_blender/shot_ops.py"),
    ),
    (
        "shot_panel.py",
        include_str!("../../../../blender_addon/wisp_blender/shot_panel.py"),
    ),
    (
        "shot_props.py",
        include_str!("../../../../blender_addon/wisp_blender/shot_props.py"),
    ),
];

#[cfg(test)]
mod tests {
    /// `wisp render --engine blender` writes the embedded addon out: a file the
    /// addon gains must be embedded too, or the render fails on its import.
    #[test]
    fn every_addon_file_is_embedded() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../blender_addon/wisp_blender");
        let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
            .expect("the addon folder")
            .map(|e| {
                e.expect("an entry")
                    .file_name()
                    .to_string_lossy()
                    .into_owned()
            })
            .filter(|n| n.ends_with(".py") || n.ends_with(".toml"))
            .collect();
        on_disk.sort();
        let mut embedded: Vec<String> = super::ADDON.iter().map(|(n, _)| n.to_string()).collect();
        embedded.sort();
        assert_eq!(embedded, on_disk);
    }
}
