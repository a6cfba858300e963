//! Builds the C++ shim over the system OpenVDB and generates its Rust bindings.
//!
//! Finds OpenVDB through `WISP_OPENVDB_INCLUDE_DIR` / `WISP_OPENVDB_LIB_DIR`,
//! then pkg-config, then the Debian/Ubuntu locations, and stops with a message
//! naming the packages to install when something is missing.

use std::env;
use std::path::{Path, PathBuf};

const DEBIAN_PACKAGES: &str = "libopenvdb-dev libboost-dev libtbb-dev libclang-dev";

fn fail(what: &str) -> ! {
    eprintln!(
        "error: wisp-vdb-sys: {what}.\n\
         On Debian/Ubuntu install the OpenVDB build dependencies with\n    \
         sudo apt-get install {DEBIAN_PACKAGES}\n\
         (or run scripts/install-vdb-deps.sh), or point WISP_OPENVDB_INCLUDE_DIR and\n\
         WISP_OPENVDB_LIB_DIR at another OpenVDB 10 installation."
    );
    std::process::exit(1);
}

fn find_file(dirs: &[PathBuf], rel: &str) -> Option<PathBuf> {
    dirs.iter().find(|d| d.join(rel).is_file()).cloned()
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=shim/wisp_vdb.h");
    println!("cargo:rerun-if-changed=shim/wisp_vdb.cpp");
    println!("cargo:rerun-if-env-changed=WISP_OPENVDB_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=WISP_OPENVDB_LIB_DIR");

    let (include_dirs, lib_dirs) = search_dirs();
    let (vdb_include, vdb_lib) = locate_openvdb(&include_dirs, &lib_dirs);

    let manifest_dir = PathBuf::from(env::var("CARGO_MANIFEST_DIR").unwrap_or_default());
    let shim = manifest_dir.join("shim");

    compile_shim(&shim, &vdb_include);
    link_openvdb(&vdb_lib);
    generate_bindings(&shim);
}

/// The include and library directories to search, most specific first: the
/// `WISP_OPENVDB_*` overrides, then pkg-config, then the usual system places.
fn search_dirs() -> (Vec<PathBuf>, Vec<PathBuf>) {
    let arch = env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_else(|_| "x86_64".into());
    let mut include_dirs: Vec<PathBuf> = Vec::new();
    let mut lib_dirs: Vec<PathBuf> = Vec::new();
    if let Some(dir) = env::var_os("WISP_OPENVDB_INCLUDE_DIR") {
        include_dirs.push(dir.into());
    }
    if let Some(dir) = env::var_os("WISP_OPENVDB_LIB_DIR") {
        lib_dirs.push(dir.into());
    }
    // Some distributions ship an OpenVDB .pc file; Debian does not.
    if let Ok(lib) = pkg_config::Config::new()
        .cargo_metadata(false)
        .probe("OpenVDB")
    {
        include_dirs.extend(lib.include_paths);
        lib_dirs.extend(lib.link_paths);
    }
    include_dirs.extend(["/usr/include", "/usr/local/include"].map(PathBuf::from));
    lib_dirs.extend(
        [
            format!("/usr/lib/{arch}-linux-gnu"),
            "/usr/lib64".into(),
            "/usr/lib".into(),
            "/usr/local/lib".into(),
        ]
        .map(PathBuf::from),
    );
    (include_dirs, lib_dirs)
}

/// Checks every header and library the shim needs, so a missing package is
/// named up front instead of surfacing as a compiler or linker error; returns
/// the directories holding the OpenVDB headers and `libopenvdb.so`.
fn locate_openvdb(include_dirs: &[PathBuf], lib_dirs: &[PathBuf]) -> (PathBuf, PathBuf) {
    let Some(vdb_include) = find_file(include_dirs, "openvdb/openvdb.h") else {
        fail("OpenVDB headers (openvdb/openvdb.h) not found");
    };
    if find_file(include_dirs, "boost/version.hpp").is_none() {
        fail("Boost headers (boost/version.hpp, needed by the OpenVDB headers) not found");
    }
    if find_file(include_dirs, "tbb/tbb.h").is_none() {
        fail("oneTBB headers (tbb/tbb.h) not found");
    }
    if find_file(include_dirs, "Imath/half.h").is_none() {
        fail("Imath headers (Imath/half.h) not found");
    }
    let Some(vdb_lib) = find_file(lib_dirs, "libopenvdb.so") else {
        fail("the OpenVDB library (libopenvdb.so) not found");
    };
    for (lib, file) in [("tbb", "libtbb.so"), ("Imath-3_1", "libImath-3_1.so")] {
        if find_file(lib_dirs, file).is_none() {
            fail(&format!("the {lib} library ({file}) not found"));
        }
    }
    (vdb_include, vdb_lib)
}

/// Compiles `shim/wisp_vdb.cpp` against the OpenVDB headers.
fn compile_shim(shim: &Path, vdb_include: &Path) {
    // The OpenVDB headers are heavy templates: an unoptimised shim would make
    // every debug-profile test crawl, so it is always built with -O2.
    cc::Build::new()
        .cpp(true)
        .std("c++17")
        .file(shim.join("wisp_vdb.cpp"))
        .include(shim)
        .include(vdb_include)
        .opt_level(2)
        .debug(false)
        .flag_if_supported("-fvisibility-inlines-hidden")
        .compile("wisp_vdb_shim");
}

/// Tells cargo to link the shim with OpenVDB and the libraries its headers pull in.
fn link_openvdb(vdb_lib: &Path) {
    println!("cargo:rustc-link-search=native={}", vdb_lib.display());
    println!("cargo:rustc-link-lib=dylib=openvdb");
    println!("cargo:rustc-link-lib=dylib=tbb");
    // Without Imath the link fails on `imath_half_to_float_table`.
    println!("cargo:rustc-link-lib=dylib=Imath-3_1");
}

/// Generates `$OUT_DIR/bindings.rs` from `shim/wisp_vdb.h`.
fn generate_bindings(shim: &Path) {
    let header = shim.join("wisp_vdb.h");
    let bindings = bindgen::Builder::default()
        .header(path_str(&header))
        .allowlist_function("wisp_vdb_.*")
        .allowlist_type("WispVdb.*")
        .allowlist_var("WISP_VDB_.*")
        .use_core()
        .generate()
        .unwrap_or_else(|e| {
            fail(&format!(
                "bindgen could not process shim/wisp_vdb.h ({e}); is libclang-dev installed?"
            ))
        });
    let out = PathBuf::from(env::var("OUT_DIR").unwrap_or_default()).join("bindings.rs");
    if let Err(e) = bindings.write_to_file(&out) {
        fail(&format!("cannot write {}: {e}", out.display()));
    }
}

fn path_str(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}
