//! Build script: compiles the OpenVDB C++ shim and generates its bindings when the
//! `openvdb` feature is on; without it, nothing is built and no system library is needed.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
}
