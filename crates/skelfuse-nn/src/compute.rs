//! How a run computes, beyond the device: the numeric precision of the forward pass
//! ([`Precision`]: float32, or bfloat16 autocast as `torch.autocast(dtype=torch.bfloat16)`), the
//! memory format of images and convolution weights ([`MemoryFormat`]), and page-locked host
//! batches for asynchronous copies to a GPU. tch binds none of these; `csrc/compute.cpp` calls
//! libtorch for them.
//!
//! [`check`] refuses a combination the device cannot run before any work starts. Under bf16
//! autocast, the model's weights stay float32 (as do the optimizer and its state); matrix
//! products and convolutions run in bfloat16 and the loss in float32, which is why bf16 needs
//! no loss scaling.

use crate::error::{NnError, Result};
pub use crate::models::settings::{MemoryFormat, Precision};
use std::os::raw::{c_char, c_int};
use tch::{Device, Tensor};

extern "C" {
    fn skelfuse_autocast_enter(cuda: c_int) -> c_int;
    fn skelfuse_autocast_exit(cuda: c_int, prev: c_int);
    fn skelfuse_bf16_native(cuda: c_int) -> c_int;
    fn skelfuse_channels_last(t: *const torch_sys::C_tensor, err: *mut c_char, errlen: c_int) -> *mut torch_sys::C_tensor;
    fn skelfuse_empty_pinned(sizes: *const i64, n: c_int, err: *mut c_char, errlen: c_int) -> *mut torch_sys::C_tensor;
}

fn cuda_flag(device: Device) -> c_int {
    c_int::from(device.is_cuda())
}

/// Whether `device` computes in bfloat16 natively: a CUDA GPU of compute capability 8.0 or
/// later (Ampere, Hopper, ...), or a CPU with AVX512-BF16 or AMX-BF16.
pub fn bf16_native(device: Device) -> bool {
    unsafe { skelfuse_bf16_native(cuda_flag(device)) != 0 }
}

/// Loads libtorch's CUDA half (`libtorch_cuda.so`, beside `libtorch_cpu.so`), once, so that
/// libtorch sees GPUs; true where it is loaded. The binaries link `libtorch_cpu.so` alone (the
/// linker's `--as-needed` drops the CUDA libraries, whose symbols nothing calls), which keeps
/// every command's start free of the CUDA libraries (about 0.2 s): only a command that asks
/// for a device ([`crate::run::config::DeviceChoice::resolve`]) loads them, and a libtorch without
/// CUDA (a CPU wheel) simply has no such file. Looked up by name, so the dynamic loader
/// searches as it did for `libtorch_cpu.so` (`LD_LIBRARY_PATH`, then the run path) and finds
/// the CUDA half of the same libtorch.
pub fn load_cuda() -> bool {
    static LOADED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    // Kept loaded for the life of the process (never dlclose'd): its static initializers
    // register libtorch's CUDA hooks.
    *LOADED.get_or_init(|| !unsafe { libc::dlopen(c"libtorch_cuda.so".as_ptr(), libc::RTLD_NOW | libc::RTLD_GLOBAL) }.is_null())
}

/// Refuses what `device` cannot run: bf16 where the device has no native bfloat16 (emulated
/// bfloat16 would run slower than float32 and say nothing about the GPU run it stands for), and
/// any setting on a device other than the CPU or CUDA.
pub fn check(device: Device, precision: Precision, format: MemoryFormat) -> Result<()> {
    let known = matches!(device, Device::Cpu | Device::Cuda(_));
    if !known && (precision != Precision::Fp32 || format != MemoryFormat::Contiguous) {
        return Err(NnError::Config(format!("precision {precision} and memory format {format} are supported on the CPU and CUDA only, not on {device:?}")));
    }
    if precision == Precision::Bf16 && !bf16_native(device) {
        let what = if device.is_cuda() {
            "this GPU has no native bfloat16 (compute capability 8.0 or later, e.g. A100, H100, RTX 30xx, is needed)"
        } else {
            "this CPU has neither AVX512-BF16 nor AMX-BF16"
        };
        return Err(NnError::Config(format!("precision bf16 on {}: {what}; use precision = \"fp32\"", if device.is_cuda() { "cuda" } else { "cpu" })));
    }
    Ok(())
}

/// Runs `f` under bfloat16 autocast on `device`'s type where `precision` is bf16, else as is.
/// Autocast is per thread: `f` runs on this thread, and the previous state is restored after.
pub fn autocast<T>(device: Device, precision: Precision, f: impl FnOnce() -> T) -> T {
    if precision == Precision::Fp32 {
        return f();
    }
    struct Exit(c_int, c_int);
    impl Drop for Exit {
        fn drop(&mut self) {
            unsafe { skelfuse_autocast_exit(self.0, self.1) }
        }
    }
    let cuda = cuda_flag(device);
    let _exit = Exit(cuda, unsafe { skelfuse_autocast_enter(cuda) });
    f()
}

fn tensor_or_error(ptr: *mut torch_sys::C_tensor, err: &[c_char], what: &str) -> Result<Tensor> {
    if ptr.is_null() {
        let msg = unsafe { std::ffi::CStr::from_ptr(err.as_ptr()) }.to_string_lossy().into_owned();
        return Err(NnError::Config(format!("{what}: {msg}")));
    }
    // SAFETY: the shim returns a new tensor handle the caller owns.
    Ok(unsafe { Tensor::from_ptr(ptr) })
}

/// `t` in `format` (4-D tensors only; others are returned as they are).
pub fn in_format(t: &Tensor, format: MemoryFormat) -> Result<Tensor> {
    if format == MemoryFormat::Contiguous || t.dim() != 4 {
        return Ok(t.shallow_clone());
    }
    let mut err = [0 as c_char; 512];
    let ptr = unsafe { skelfuse_channels_last(t.as_ptr(), err.as_mut_ptr(), err.len() as c_int) };
    tensor_or_error(ptr, &err, "channels-last")
}

/// Puts every 4-D variable of `vs` into `format`, in place (the variables keep their identity,
/// so optimizer state and checkpoints keep naming them).
pub fn apply_format(vs: &tch::nn::VarStore, format: MemoryFormat) -> Result<()> {
    if format == MemoryFormat::Contiguous {
        return Ok(());
    }
    for (_, mut var) in vs.variables() {
        if var.dim() == 4 {
            let cl = in_format(&var, format)?;
            tch::no_grad(|| var.set_data(&cl));
        }
    }
    Ok(())
}

/// An uninitialized float32 host tensor of `sizes` in page-locked memory (for copies to a GPU
/// that do not block the host); an error where libtorch has no CUDA.
pub fn empty_pinned(sizes: &[i64]) -> Result<Tensor> {
    let mut err = [0 as c_char; 512];
    let ptr = unsafe { skelfuse_empty_pinned(sizes.as_ptr(), sizes.len() as c_int, err.as_mut_ptr(), err.len() as c_int) };
    tensor_or_error(ptr, &err, "pinned host memory")
}

/// `t` (on the host) on `device`: from pinned memory the copy is queued on the GPU's stream and
/// the host goes on; otherwise an ordinary copy.
pub fn to_device(t: &Tensor, device: Device) -> Tensor {
    if device == Device::Cpu {
        return t.shallow_clone();
    }
    t.to_device_(device, t.kind(), t.is_pinned(device), false)
}

#[cfg(test)]
mod tests {
    use crate::run::config::DeviceChoice;

    /// The binaries link libtorch_cpu alone; asking for a device loads libtorch's CUDA half, so
    /// that a GPU is seen where there is one (and the CPU is the answer where there is none).
    #[test]
    fn asking_for_a_device_loads_libtorch_cuda() {
        // Beside the libtorch_cpu.so this process runs on.
        let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
        let cpu = maps.lines().filter_map(|l| l.split_whitespace().nth(5)).find(|p| p.ends_with("/libtorch_cpu.so")).expect("libtorch_cpu.so is mapped");
        let lib = std::path::Path::new(cpu).with_file_name("libtorch_cuda.so");
        if !lib.exists() {
            skelfuse_core::testing::skip(&format!("{} is not there (a libtorch without CUDA)", lib.display()));
            return;
        }
        let device = DeviceChoice::Auto.resolve().unwrap();
        let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
        assert!(maps.contains(&*lib.to_string_lossy()), "{} is not mapped after resolving auto", lib.display());
        assert_eq!(device.is_cuda(), tch::Cuda::is_available());
        assert!(super::load_cuda());
    }
}
