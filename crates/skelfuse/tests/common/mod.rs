//! Helpers shared by the binary's integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub use skelfuse_core::testing::scratch;

/// `../shared/data` beside the checkout, or None (with a message) where it is absent.
pub fn shared_data() -> Option<PathBuf> {
    skelfuse_core::testing::shared_data("")
}

pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_skelfuse"))
}

pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("skelfuse runs")
}

/// Runs skelfuse, asserts success, returns stdout.
pub fn ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(out.status.success(), "skelfuse {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// Runs skelfuse with `input` on its stdin (a stream of frame lines); its whole output.
pub fn with_stdin(args: &[&str], input: &str) -> Output {
    use std::io::Write;
    use std::process::Stdio;
    let mut child = bin().args(args).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("skelfuse runs");
    child.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
    child.wait_with_output().unwrap()
}

/// Starts skelfuse with `args` (a `train` writing the run directory `out`), kills it with
/// SIGKILL once its first epoch is in `out/state.json`, and checks that it left no results
/// (the run to `--resume`).
pub fn killed_after_first_epoch(args: &[&str], out: &Path) {
    use std::time::{Duration, Instant};
    let mut child = bin().args(args).spawn().unwrap();
    let t0 = Instant::now();
    loop {
        let done = std::fs::read_to_string(out.join("state.json"))
            .ok()
            .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
            .and_then(|v| v["epochs_done"].as_u64())
            .unwrap_or(0);
        if done >= 1 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(300), "no epoch finished");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!out.join("results.json").exists(), "killed before the end");
}

/// Runs skelfuse, asserts failure, returns stderr.
pub fn fails(args: &[&str]) -> String {
    let out = run(args);
    assert!(!out.status.success(), "skelfuse {args:?} should fail");
    String::from_utf8(out.stderr).unwrap()
}

/// Debian's `chromium` (or `$SKELFUSE_CHROMIUM`); None, after [`skelfuse_core::testing::skip`]
/// with a message naming `what`, where it is not installed (under CI its absence fails).
#[allow(dead_code)]
pub fn chromium(what: &str) -> Option<PathBuf> {
    let chromium = std::env::var_os("SKELFUSE_CHROMIUM").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    if chromium.exists() {
        return Some(chromium);
    }
    skelfuse_core::testing::skip(&format!("{what}: no Chromium at {} (apt-get install chromium, or set SKELFUSE_CHROMIUM)", chromium.display()));
    None
}

/// Loads `url` in headless `chromium` with the profile `profile`, letting the page run for
/// `budget_ms` of virtual time, with `extra` arguments (`--dump-dom`, `--screenshot=...`);
/// returns stdout.
#[allow(dead_code)]
pub fn browse(chromium: &Path, profile: &Path, url: &str, budget_ms: u32, extra: &[&str]) -> String {
    let o = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ])
        .arg(format!("--virtual-time-budget={budget_ms}"))
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(url)
        .output()
        .expect("running chromium");
    assert!(o.status.success(), "chromium failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The attributes of the `<body>` tag of a page's DOM (as `browse(.., &["--dump-dom"])` gives
/// it): the live pages report what they show there (`data-top-class`, `data-joints-drawn`...).
pub struct BodyTag(pub String);

impl BodyTag {
    pub fn of(dom: &str) -> Self {
        Self(dom.split("<body").nth(1).and_then(|b| b.split('>').next()).unwrap_or_default().to_string())
    }

    /// The attribute's value, empty where the tag has none.
    pub fn attr(&self, name: &str) -> String {
        self.0.split(&format!("{name}=\"")).nth(1).and_then(|v| v.split('"').next()).unwrap_or_default().to_string()
    }
}

impl std::fmt::Display for BodyTag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "<body{}>", self.0)
    }
}

/// Renders `page` in headless Chromium and checks that it shows `images` images, all loaded;
/// saves a screenshot beside the page. Skips with a message where no Chromium is installed,
/// except under CI, where its absence fails.
#[allow(dead_code)]
pub fn check_in_browser(page: &Path, images: usize) {
    let Some(chromium) = chromium("the browser check") else { return };
    let page = std::fs::canonicalize(page).unwrap();
    let profile = page.parent().unwrap().join(".chromium-profile");
    let url = format!("file://{}", page.display());
    let browse = |extra: &[&str]| browse(&chromium, &profile, &url, 10000, extra);
    let dom = browse(&["--dump-dom"]);
    let body = dom.split("<body").nth(1).and_then(|b| b.split('>').next()).unwrap_or_default().to_string();
    assert!(
        body.contains(&format!("data-images-loaded=\"{images}\"")) && body.contains("data-images-broken=\"0\""),
        "{}: images not all shown: <body{body}>",
        page.display()
    );
    let shot = page.with_file_name("index-screenshot.png");
    browse(&["--window-size=1300,2000", &format!("--screenshot={}", shot.display())]);
    assert!(shot.exists(), "no screenshot written");
    let _ = std::fs::remove_dir_all(&profile);
}

/// The deploy build's `skelfuse` (no libtorch): `$SKELFUSE_DEPLOY_BIN`, else
/// target/deploy/skelfuse as scripts/deploy-build.sh writes it; None, after a skip, where it is
/// not built (under CI its absence fails).
pub fn deploy_bin() -> Option<PathBuf> {
    let p = std::env::var_os("SKELFUSE_DEPLOY_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/deploy/skelfuse"));
    if p.exists() {
        return Some(p);
    }
    skelfuse_core::testing::skip(&format!("the deploy build: no {} (scripts/dev scripts/deploy-build.sh builds it)", p.display()));
    None
}

/// Runs `program` with `args`, asserts success, returns stdout.
pub fn ok_with(program: &Path, args: &[&str]) -> String {
    let out = Command::new(program).args(args).output().expect("the program runs");
    assert!(out.status.success(), "{} {args:?} failed: {}", program.display(), String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}
