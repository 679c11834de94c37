//! Build script: compiles the OpenVDB C++ shim and generates its bindings when the
//! `openvdb` feature is on; without it, nothing is built and no system library is needed.
//!
//! OpenVDB has no pkg-config file on Debian, so the headers and libraries are looked for in
//! `OPENVDB_INCLUDE_DIR` / `OPENVDB_LIB_DIR` (each overrides the search), then
//! `$OPENVDB_DIR/{include,lib,lib64}`, then /usr and /usr/local. bindgen runs on the shim's
//! own C header (src/ffi/vdb_shim.h) only. We link `openvdb`, `tbb` and `Imath` explicitly;
//! blosc, zlib and boost_iostreams come in through libopenvdb.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "openvdb")]
    vdb::build();
}

#[cfg(feature = "openvdb")]
mod vdb {
    use std::env;
    use std::path::{Path, PathBuf};

    const HELP: &str = "install the packages with\n\
        \n    sudo apt-get install libopenvdb-dev libboost-dev libclang-dev\n\n\
        or point OPENVDB_DIR (or OPENVDB_INCLUDE_DIR and OPENVDB_LIB_DIR) at an OpenVDB \
        installation, or build without the feature: `cargo build` (the `openvdb` feature is \
        off by default; only .vdb support needs it).";

    /// Stops the build with one message that says what is missing and what to do.
    fn fail(what: &str) -> ! {
        eprintln!("\nerror: volbatch's `openvdb` feature: {what}\n{HELP}\n");
        std::process::exit(1);
    }

    fn var(name: &str) -> Option<PathBuf> {
        println!("cargo:rerun-if-env-changed={name}");
        env::var_os(name)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    }

    fn find_include() -> PathBuf {
        let mut candidates = Vec::new();
        if let Some(d) = var("OPENVDB_INCLUDE_DIR") {
            candidates.push(d);
        } else {
            if let Some(d) = var("OPENVDB_DIR") {
                candidates.push(d.join("include"));
            }
            candidates.push("/usr/include".into());
            candidates.push("/usr/local/include".into());
        }
        candidates
            .iter()
            .find(|d| d.join("openvdb/openvdb.h").is_file())
            .cloned()
            .unwrap_or_else(|| {
                fail(&format!(
                    "the OpenVDB headers (openvdb/openvdb.h) are not in {}",
                    list(&candidates)
                ))
            })
    }

    fn find_lib() -> PathBuf {
        let mut candidates = Vec::new();
        if let Some(d) = var("OPENVDB_LIB_DIR") {
            candidates.push(d);
        } else {
            if let Some(d) = var("OPENVDB_DIR") {
                candidates.push(d.join("lib"));
                candidates.push(d.join("lib64"));
            }
            for prefix in ["/usr", "/usr/local"] {
                candidates.push(format!("{prefix}/lib/x86_64-linux-gnu").into());
                candidates.push(format!("{prefix}/lib/aarch64-linux-gnu").into());
                candidates.push(format!("{prefix}/lib64").into());
                candidates.push(format!("{prefix}/lib").into());
            }
        }
        candidates
            .iter()
            .find(|d| d.join("libopenvdb.so").exists() || d.join("libopenvdb.a").exists())
            .cloned()
            .unwrap_or_else(|| {
                fail(&format!(
                    "the OpenVDB library (libopenvdb.so) is not in {}",
                    list(&candidates)
                ))
            })
    }

    fn list(dirs: &[PathBuf]) -> String {
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// OpenVDB's headers include Boost's; without them the shim cannot compile.
    fn check_boost(include: &Path) {
        let dirs = [
            include.to_path_buf(),
            "/usr/include".into(),
            "/usr/local/include".into(),
        ];
        if !dirs.iter().any(|d| d.join("boost/version.hpp").is_file()) {
            fail(&format!(
                "the Boost headers (boost/version.hpp) are not in {}",
                list(&dirs)
            ));
        }
    }

    /// bindgen loads libclang at run time; say so clearly instead of panicking inside it.
    fn check_libclang() {
        if var("LIBCLANG_PATH").is_some() {
            return;
        }
        let mut dirs: Vec<PathBuf> = [
            "/usr/lib/x86_64-linux-gnu",
            "/usr/lib/aarch64-linux-gnu",
            "/usr/lib64",
            "/usr/lib",
            "/usr/local/lib",
        ]
        .iter()
        .map(PathBuf::from)
        .collect();
        if let Ok(entries) = std::fs::read_dir("/usr/lib") {
            dirs.extend(
                entries
                    .flatten()
                    .map(|e| e.path())
                    .filter(|p| {
                        p.file_name()
                            .is_some_and(|n| n.to_string_lossy().starts_with("llvm"))
                    })
                    .map(|p| p.join("lib")),
            );
        }
        let found = dirs.iter().any(|d| {
            std::fs::read_dir(d).is_ok_and(|entries| {
                entries.flatten().any(|e| {
                    e.file_name().to_string_lossy().starts_with("libclang")
                        && e.file_name().to_string_lossy().contains(".so")
                })
            })
        });
        if !found {
            fail("libclang (needed by bindgen) was not found; set LIBCLANG_PATH if it is installed elsewhere");
        }
    }

    pub fn build() {
        let include = find_include();
        let lib = find_lib();
        check_boost(&include);
        check_libclang();
        let manifest = PathBuf::from(
            env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"),
        );
        let ffi = manifest.join("src/ffi");
        for f in ["vdb_shim.h", "vdb_shim.cpp"] {
            println!("cargo:rerun-if-changed={}", ffi.join(f).display());
        }

        let mut build = cc::Build::new();
        build
            .cpp(true)
            .std("c++17")
            .file(ffi.join("vdb_shim.cpp"))
            .include(&ffi)
            .include(&include)
            .warnings(false)
            .flag_if_supported("-Wno-deprecated-declarations");
        if let Err(e) = build.try_compile("volbatch_vdb_shim") {
            fail(&format!(
                "compiling src/ffi/vdb_shim.cpp against {} failed:\n{e}",
                include.display()
            ));
        }

        println!("cargo:rustc-link-search=native={}", lib.display());
        for l in ["openvdb", "tbb", "Imath"] {
            println!("cargo:rustc-link-lib=dylib={l}");
        }
        if !lib.starts_with("/usr/lib") && !lib.starts_with("/lib") {
            println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
        }

        let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
        let header = ffi.join("vdb_shim.h");
        let generated = std::panic::catch_unwind(|| {
            bindgen::Builder::default()
                .header(header.to_string_lossy())
                .allowlist_function("vdb_.*")
                .allowlist_type("vdb_.*")
                .allowlist_var("VDB_.*")
                .layout_tests(false)
                .generate()
        });
        match generated {
            Ok(Ok(b)) => b
                .write_to_file(out.join("vdb_bindings.rs"))
                .unwrap_or_else(|e| fail(&format!("writing the bindings failed: {e}"))),
            Ok(Err(e)) => fail(&format!("bindgen failed on src/ffi/vdb_shim.h: {e}")),
            Err(_) => fail("bindgen panicked (is libclang installed?)"),
        }
    }
}
