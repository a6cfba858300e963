//! The files the page is made of, compiled into the binary so that `wisp
//! view` needs no network and no npm: the page itself and three.js 0.187.0
//! from npm, vendored unchanged under `crates/wisp-cli/vendor/three/` (MIT,
//! its LICENSE beside it; a test holds the copy equal to the npm package
//! that `scripts/install-test-tools.sh` installs).

/// A file served at a fixed URL path.
pub struct Asset {
    /// The URL path, from the root.
    pub path: &'static str,
    /// Its `Content-Type`.
    pub mime: &'static str,
    /// Its bytes.
    pub bytes: &'static [u8],
}

const HTML: &str = "text/html; charset=utf-8";
const JS: &str = "text/javascript; charset=utf-8";

macro_rules! three {
    ($path:literal) => {
        Asset {
            path: concat!("/three/", $path),
            mime: JS,
            bytes: include_bytes!(concat!("../../vendor/three/", $path)),
        }
    };
}

/// Every file the server serves besides the API: nothing else is reachable.
pub const ASSETS: &[Asset] = &[
    Asset {
        path: "/",
        mime: HTML,
        bytes: include_bytes!("page/index.html"),
    },
    Asset {
        path: "/viewer.js",
        mime: JS,
        bytes: include_bytes!("page/viewer.js"),
    },
    three!("build/three.module.js"),
    three!("build/three.core.js"),
    three!("examples/jsm/controls/OrbitControls.js"),
    three!("examples/jsm/loaders/GLTFLoader.js"),
    three!("examples/jsm/utils/BufferGeometryUtils.js"),
    three!("examples/jsm/utils/SkeletonUtils.js"),
];

/// The asset at URL path `path` (exact match: no decoding, no folders).
pub fn find(path: &str) -> Option<&'static Asset> {
    ASSETS.iter().find(|a| a.path == path)
}
