//! The process's allocator: mimalloc, linked with its `override` feature, so that it serves
//! every `malloc` and `free` in the process, libtorch's CPU tensors included, not only Rust's.
//!
//! A training step allocates and frees the same large activation buffers every step. glibc
//! serves blocks over its mmap threshold (at most 32 MiB) with fresh `mmap`s, which the kernel
//! zero-fills page by page on every step; mimalloc keeps freed memory in its arenas and hands
//! it out again. Its default purges freed memory after a delay (madvise, then the same page
//! faults), so skelfuse turns purging off ([`keep_freed_memory`]): the resident set stays at the
//! process's peak, which a training or streaming process reaches again on every step anyway.
//! BENCHMARKS.md ("Graph models' training step") has the measurement.

use libmimalloc_sys as mi;
use serde::Serialize;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// `mi_option_purge_delay` in mimalloc 3's `mimalloc.h` (libmimalloc-sys 0.1.49 does not name
/// it). `tests/cli.rs` checks the index against the `MIMALLOC_PURGE_DELAY` variable, which sets
/// the same option by name.
const PURGE_DELAY: mi::mi_option_t = 15;

/// Turns mimalloc's purging of freed memory off, unless `MIMALLOC_PURGE_DELAY` (or its old name
/// `MIMALLOC_RESET_DELAY`) sets it: call first thing in `main`.
pub fn keep_freed_memory() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() && std::env::var_os("MIMALLOC_RESET_DELAY").is_none() {
        // SAFETY: sets one of mimalloc's integer options; any value is valid (-1: never purge).
        unsafe { mi::mi_option_set(PURGE_DELAY, -1) }
    }
}

/// The allocator as the benchmarks report it.
#[derive(Debug, Serialize)]
pub struct Allocator {
    pub name: &'static str,
    /// mimalloc's version, major * 10000 + minor * 100 + patch.
    pub version: i32,
    /// Milliseconds before freed memory goes back to the system; -1: never.
    pub purge_delay_ms: std::ffi::c_long,
    /// Whether a CPU tensor's storage, which libtorch allocates with its own `posix_memalign`
    /// call, lies in mimalloc's heap (absent without libtorch).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub serves_libtorch: Option<bool>,
}

pub fn allocator() -> Allocator {
    // SAFETY: reads mimalloc's version and one of its integer options.
    let (version, purge_delay_ms) = unsafe { (mi::mi_version(), mi::mi_option_get(PURGE_DELAY)) };
    Allocator { name: "mimalloc", version, purge_delay_ms, serves_libtorch: serves_libtorch() }
}

#[cfg(feature = "torch")]
fn serves_libtorch() -> Option<bool> {
    let t = tch::Tensor::zeros([1 << 20], (tch::Kind::Uint8, tch::Device::Cpu));
    // SAFETY: asks mimalloc whether an address lies in its heap; the tensor outlives the call.
    Some(unsafe { mi::mi_is_in_heap_region(t.data_ptr()) })
}

#[cfg(not(feature = "torch"))]
fn serves_libtorch() -> Option<bool> {
    None
}

/// A benchmark's JSON object with `"allocator"` and `"peak_rss_mb"` (the process's peak
/// resident memory so far, MiB) added.
#[cfg(feature = "torch")]
pub fn with_allocator(timing: &impl Serialize) -> serde_json::Result<serde_json::Value> {
    let mut v = serde_json::to_value(timing)?;
    if let Some(o) = v.as_object_mut() {
        o.insert("allocator".into(), serde_json::to_value(allocator())?);
        o.insert("peak_rss_mb".into(), serde_json::to_value(peak_rss_mb())?);
    }
    Ok(v)
}

/// The process's peak resident memory so far, MiB (`getrusage`'s `ru_maxrss`).
pub fn peak_rss_mb() -> f64 {
    // SAFETY: getrusage fills the zeroed struct it is given.
    let ru = unsafe {
        let mut ru: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut ru);
        ru
    };
    ru.ru_maxrss as f64 / 1024.0
}
