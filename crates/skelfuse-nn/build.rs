//! Builds the libtorch shims (csrc/fused_adam.cpp: fused Adam; csrc/compute.cpp: autocast,
//! channels-last, pinned memory) against the libtorch torch-sys links,
//! whose library folder torch-sys passes on as DEP_TCH_LIBTORCH_LIB.

use std::path::PathBuf;

fn main() {
    // Without libtorch (the `torch` feature off) there is nothing to build.
    if std::env::var_os("CARGO_FEATURE_TORCH").is_none() {
        return;
    }
    println!("cargo:rerun-if-changed=csrc/fused_adam.cpp");
    println!("cargo:rerun-if-changed=csrc/compute.cpp");
    println!("cargo:rerun-if-env-changed=LIBTORCH_CXX11_ABI");
    let lib = PathBuf::from(std::env::var("DEP_TCH_LIBTORCH_LIB").expect("torch-sys passes its libtorch folder (DEP_TCH_LIBTORCH_LIB)"));
    let root = lib.parent().expect("libtorch lib folder has a parent").to_path_buf();
    // Every PyTorch wheel since 2.6 and every libtorch download use the C++11 ABI.
    let abi = std::env::var("LIBTORCH_CXX11_ABI").unwrap_or_else(|_| "1".into());
    cc::Build::new()
        .cpp(true)
        .pic(true)
        .warnings(false)
        .include(root.join("include"))
        .flag("-std=c++17")
        .flag(format!("-D_GLIBCXX_USE_CXX11_ABI={abi}"))
        .flag("-DGLOG_USE_GLOG_EXPORT")
        .file("csrc/fused_adam.cpp")
        .file("csrc/compute.cpp")
        .compile("skelfuse_shim");
}
