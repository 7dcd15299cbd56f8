//! For the test suites of every crate: a test whose dependency (shared recordings, PyTorch,
//! Chromium, ffmpeg, hand models, ONNX Runtime) is missing skips with a message outside CI
//! and fails under CI, so that a green CI run means every test ran.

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
