//! Where the binary finds its libraries without any environment (an installed `skelfuse` run
//! from any folder with nothing set):
//! - libtorch: a run path to the directory torch-sys linked against (its `DEP_TCH_LIBTORCH_LIB`,
//!   the venv's `torch/lib` with scripts/dev); where that directory is gone, the dynamic loader
//!   says that it cannot open `libtorch_cpu.so` (README: set the venv up again and reinstall);
//!   the program knows the directory as `SKELFUSE_TORCH_LIB` (`export --format onnx` runs the
//!   Python of its venv);
//! - ONNX Runtime: the library named at build time by `SKELFUSE_ORT_LIB` (scripts/dev sets it to
//!   the venv's `libonnxruntime.so`) or else `ORT_DYLIB_PATH`, known as `SKELFUSE_ORT_LIB`: the
//!   program's default where `ORT_DYLIB_PATH` is not set when it runs.
fn main() {
    println!("cargo:rerun-if-env-changed=SKELFUSE_ORT_LIB");
    println!("cargo:rerun-if-env-changed=ORT_DYLIB_PATH");
    let torch = std::env::var("DEP_TCH_LIBTORCH_LIB").unwrap_or_default();
    if !torch.is_empty() {
        println!("cargo:rustc-link-arg-bin=skelfuse=-Wl,-rpath,{torch}");
    }
    println!("cargo:rustc-env=SKELFUSE_TORCH_LIB={torch}");
    let ort = std::env::var("SKELFUSE_ORT_LIB").ok().filter(|s| !s.is_empty()).or_else(|| std::env::var("ORT_DYLIB_PATH").ok()).unwrap_or_default();
    println!("cargo:rustc-env=SKELFUSE_ORT_LIB={ort}");
}
