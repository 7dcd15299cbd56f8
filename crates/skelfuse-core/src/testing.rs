//! For the test suites of every crate: a test whose dependency (shared recordings, PyTorch,
//! Chromium, ffmpeg, hand models, ONNX Runtime) is missing skips with a message outside CI
//! and fails under CI, so that a green CI run means every test ran. The helpers every test
//! suite needs (the shared recordings, scratch folders, deterministic noise, reference scripts
//! run at test time) are written here once.

use std::path::{Path, PathBuf};

/// Whether this process runs under CI (`CI` set to anything but empty, `0` or `false`).
pub fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !matches!(v.trim(), "" | "0" | "false"))
}

/// Reports a missing test dependency: panics under CI, else prints `skipping: {what}` so the
/// caller can return.
#[track_caller]
pub fn skip(what: &str) {
    assert!(!under_ci(), "CI: {what} (under CI a missing test dependency fails the test)");
    eprintln!("skipping: {what}");
}

/// `sub` inside the real recordings, `../shared/data` beside the checkout (`""` for the folder
/// itself), or `None` after [`skip`] where it is absent.
#[track_caller]
pub fn shared_data(sub: &str) -> Option<PathBuf> {
    // Every crate sits at crates/<name>, so the checkout's parent is three folders up.
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(sub);
    if p.exists() {
        Some(p)
    } else {
        skip(&format!("{} is absent (the real recordings are not here)", p.display()));
        None
    }
}

/// `dir` where every one of `files` is in it, else `None` after [`skip`] with `hint` (what
/// puts them there).
#[track_caller]
pub fn files_in(dir: PathBuf, files: &[&str], hint: &str) -> Option<PathBuf> {
    if let Some(missing) = files.iter().find(|f| !dir.join(f).exists()) {
        skip(&format!("no {missing} in {} ({hint})", dir.display()));
        return None;
    }
    Some(dir)
}

/// The scratch folder `skelfuse-<tag>-<pid>` in the temporary folder, created where missing:
/// every call with the same tag in one test process gives the same folder, with what earlier
/// tests wrote there.
pub fn scratch(tag: &str) -> PathBuf {
    let d = scratch_path(tag);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("creating {}: {e}", d.display()));
    d
}

/// [`scratch`], emptied first: what an earlier call (or test process of the same id) left
/// there is removed.
pub fn fresh_scratch(tag: &str) -> PathBuf {
    let _ = std::fs::remove_dir_all(absent_scratch(tag));
    scratch(tag)
}

/// The path of [`scratch`] with nothing there (removed where it was): for an output folder that
/// the code under test must create, or, where it fails, leave absent.
pub fn absent_scratch(tag: &str) -> PathBuf {
    let d = scratch_path(tag);
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Where [`scratch`] puts the folder of `tag`: one per tag and test process.
fn scratch_path(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("skelfuse-{tag}-{}", std::process::id()))
}

/// A deterministic pseudo-random value in [-1, 1), the `k`-th of the stream `salt`
/// (SplitMix64's finalizer over `k`'s golden-ratio multiple mixed with `salt`).
pub fn noise(salt: u64, k: u64) -> f64 {
    let mut x = k.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ salt;
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// The Python that `SKELFUSE_PYTHON` names, where it can import `module`; otherwise a missing
/// test dependency ([`skip`]: fails under CI), `hint` saying where the module comes from.
pub fn python_with(module: &str, hint: &str) -> Option<std::ffi::OsString> {
    let Some(py) = std::env::var_os("SKELFUSE_PYTHON") else {
        skip(&format!("SKELFUSE_PYTHON (a Python with {module}) is not set; scripts/dev sets it"));
        return None;
    };
    let check = format!("import importlib.util as u, sys; sys.exit(0 if u.find_spec({module:?}) else 1)");
    if !std::process::Command::new(&py).args(["-c", &check]).status().is_ok_and(|s| s.success()) {
        skip(&format!("{module} is not installed in SKELFUSE_PYTHON's environment ({hint})"));
        return None;
    }
    Some(py)
}

/// Runs the reference script `script` with the Python that `SKELFUSE_PYTHON` names (scripts/dev
/// sets it to a venv with torch, torchvision, timm), writing into `out`; returns `out`, or
/// `None` after [`skip`] where `SKELFUSE_PYTHON` is unset. A failing script fails the test with
/// its stderr. Callers keep the result in a `OnceLock` so that the script runs once per test
/// process.
#[track_caller]
pub fn run_reference_script(script: &Path, out: &Path) -> Option<PathBuf> {
    let name = script.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let Some(py) = std::env::var_os("SKELFUSE_PYTHON") else {
        skip(&format!("{name}: SKELFUSE_PYTHON (a Python with torch, torchvision, timm, safetensors) is not set; scripts/dev sets it"));
        return None;
    };
    let run = std::process::Command::new(&py).arg(script).arg(out).output();
    let run = run.unwrap_or_else(|e| panic!("running {} {}: {e}", Path::new(&py).display(), script.display()));
    assert!(run.status.success(), "{name} failed:\n{}", String::from_utf8_lossy(&run.stderr));
    Some(out.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_in_range_and_depends_on_salt_and_index() {
        let a: Vec<f64> = (0..1000).map(|k| noise(1, k)).collect();
        assert!(a.iter().all(|v| (-1.0..1.0).contains(v)));
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        assert!(mean.abs() < 0.1, "mean {mean}");
        assert_ne!(noise(1, 5), noise(2, 5));
        assert_ne!(noise(1, 5), noise(1, 6));
        assert_eq!(noise(7, 9), noise(7, 9));
    }
}
