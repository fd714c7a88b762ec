//! Sets the rpath to the MuJoCo library that `scripts/fetch-mujoco.sh` installs, so that
//! `cargo run`, `cargo test` and the built binary find it without LD_LIBRARY_PATH
//! (cargo overrides that variable for the processes it starts).
use std::path::PathBuf;

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let lib_dir = manifest.join("vendor/mujoco/lib");
    if !lib_dir.join("libmujoco.so").exists() {
        panic!(
            "MuJoCo 3.17.0 is not installed at {}; run `scripts/fetch-mujoco.sh` (or `make test`, which runs it)",
            lib_dir.display()
        );
    }
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", lib_dir.display());
    // `make test` names a Python with numpy and safetensors in ZOO_PYTHON; the tests that need
    // it are ignored without it (and fail, never pass, when it is named but broken).
    println!("cargo::rustc-check-cfg=cfg(zoo_python)");
    println!("cargo::rerun-if-env-changed=ZOO_PYTHON");
    if std::env::var_os("ZOO_PYTHON").is_some() {
        println!("cargo::rustc-cfg=zoo_python");
    }
    // `zoo render` needs EGL at run time (it is loaded, not linked); its tests run where the
    // library is installed and are ignored elsewhere.
    println!("cargo::rustc-check-cfg=cfg(zoo_egl)");
    let egl = ["/usr/lib/x86_64-linux-gnu/libEGL.so.1", "/lib/x86_64-linux-gnu/libEGL.so.1", "/usr/lib64/libEGL.so.1"];
    if egl.iter().any(|p| std::path::Path::new(p).exists()) {
        println!("cargo::rustc-cfg=zoo_egl");
    }
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-changed=vendor/mujoco/lib/libmujoco.so");
}
