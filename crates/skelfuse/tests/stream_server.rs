//! `stream --listen` under faults, as a robot cell meets them: idle, slow, hostile and
//! unauthorized clients beside two well-behaved ones, whose predictions stay those of
//! `predict --start --frames`; an over-long line leaves memory flat; capacity and access.

use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

mod common;
use common::{bin, ok};

fn scratch() -> PathBuf {
    common::scratch("stream-server")
}

/// A one-epoch run on a tiny synthetic dataset (made once per test process).
fn setup() -> (PathBuf, PathBuf) {
    static S: std::sync::OnceLock<(PathBuf, PathBuf)> = std::sync::OnceLock::new();
    S.get_or_init(make_run).clone()
}

fn make_run() -> (PathBuf, PathBuf) {
    let d = scratch();
    let data = d.join("data");
    let _ = std::fs::remove_dir_all(&data);
    ok(&["synth", "--out", data.to_str().unwrap(), "--persons", "4", "--clips-per-class", "2", "--seed", "5"]);
    let cfg = d.join("tiny.toml");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml")).unwrap();
    let text = text
        .replace("fusion = \"stacked-s4\"", "fusion = \"body\"")
        .replace("size = 64", "size = 32")
        .replace("epochs = 24", "epochs = 1")
        .replace("device = \"auto\"", "device = \"cpu\"");
    std::fs::write(&cfg, text).unwrap();
    let run = d.join("run");
    let _ = std::fs::remove_dir_all(&run);
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
    (data, run)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn connect(addr: &str) -> TcpStream {
    let t0 = Instant::now();
    loop {
        match TcpStream::connect(addr) {
            Ok(c) => return c,
            Err(_) if t0.elapsed() < Duration::from_secs(60) => std::thread::sleep(Duration::from_millis(100)),
            Err(e) => panic!("cannot connect to {addr}: {e}"),
        }
    }
}

fn rss_kb(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)).unwrap().parse().unwrap()
}

struct Server(std::process::Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Sends the token and `lines`, then reads every prediction until the server closes.
fn well_behaved(addr: String, token: String, lines: Vec<String>) -> std::thread::JoinHandle<Vec<Value>> {
    std::thread::spawn(move || {
        let mut c = connect(&addr);
        writeln!(c, "{token}").unwrap();
        for l in &lines {
            writeln!(c, "{l}").unwrap();
            std::thread::sleep(Duration::from_millis(5));
        }
        c.shutdown(std::net::Shutdown::Write).unwrap();
        c.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
        BufReader::new(c).lines().map_while(|l| l.ok()).map(|l| serde_json::from_str(&l).unwrap()).collect()
    })
}

#[test]
fn stuck_slow_hostile_and_unauthorized_clients_leave_the_others_their_predictions() {
    let (data, run) = setup();
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    let clips = ["#1", "#6"];
    let lines: Vec<Vec<String>> =
        clips.iter().map(|c| ok(&["replay", "--data", d, "--clip", c, "--run", r, "--fps", "0"]).lines().map(String::from).collect()).collect();
    let token_file = scratch().join("token");
    std::fs::write(&token_file, "s3cret-cell-7\n").unwrap();
    let addr = format!("127.0.0.1:{}", free_port());
    let child = bin()
        .args([
            "stream",
            "--run",
            r,
            "--window",
            "12",
            "--stride",
            "4",
            "--no-drop",
            "--listen",
            &addr,
            "--token-file",
            token_file.to_str().unwrap(),
            "--max-clients",
            "6",
            "--idle-timeout",
            "3",
            "--max-line-bytes",
            "65536",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let mut server = Server(child);
    let stderr = server.0.stderr.take().unwrap();
    let log = std::thread::spawn(move || BufReader::new(stderr).lines().map_while(|l| l.ok()).collect::<Vec<String>>());

    // An idle client: connected, sends nothing; the idle timeout ends it.
    let idle = connect(&addr);
    idle.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let idle_t0 = Instant::now();
    // A wrong token is refused.
    let mut wrong = connect(&addr);
    writeln!(wrong, "guess").unwrap();
    wrong.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut refusal = String::new();
    BufReader::new(wrong).read_line(&mut refusal).unwrap();
    assert!(refusal.contains("unauthorized"), "{refusal}");
    // A slow client, one byte at a time, and one killed mid-line.
    let slow_addr = addr.clone();
    let slow = std::thread::spawn(move || {
        let mut c = connect(&slow_addr);
        writeln!(c, "s3cret-cell-7").unwrap();
        for b in b"{\"timestamp\": 0.0, \"bo" {
            if c.write_all(&[*b]).is_err() {
                break;
            }
            std::thread::sleep(Duration::from_millis(150));
        }
    });
    {
        let mut c = connect(&addr);
        writeln!(c, "s3cret-cell-7").unwrap();
        c.write_all(b"{\"timestamp\": 0.0, \"body\": [[1.0, 2.").unwrap();
    }
    // Two well-behaved clients at once.
    let token = "s3cret-cell-7".to_string();
    let a = well_behaved(addr.clone(), token.clone(), lines[0].clone());
    let b = well_behaved(addr.clone(), format!("{{\"token\": \"{token}\"}}"), lines[1].clone());

    // A hostile client: a 100 MB line without a newline, then a good clip.
    std::thread::sleep(Duration::from_millis(500));
    let before = rss_kb(pid);
    let mut hostile = connect(&addr);
    writeln!(hostile, "{token}").unwrap();
    let chunk = vec![b'x'; 1 << 20];
    let mut peak = before;
    for k in 0..100 {
        hostile.write_all(&chunk).unwrap();
        if k % 10 == 9 {
            peak = peak.max(rss_kb(pid));
        }
    }
    writeln!(hostile).unwrap();
    for l in &lines[0] {
        writeln!(hostile, "{l}").unwrap();
    }
    hostile.shutdown(std::net::Shutdown::Write).unwrap();
    hostile.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    let hostile_preds: Vec<String> = BufReader::new(hostile).lines().map_while(|l| l.ok()).collect();
    let after = rss_kb(pid).max(peak);
    assert!(after < before + 16 * 1024, "a 100 MB line grew the server from {before} kB to {after} kB");

    let (pa, pb) = (a.join().unwrap(), b.join().unwrap());
    slow.join().unwrap();
    // The idle client was disconnected by the timeout (EOF), not left hanging.
    let mut buf = String::new();
    let n = BufReader::new(idle).read_line(&mut buf).unwrap_or(0);
    assert_eq!(n, 0, "the idle client gets EOF");
    assert!(idle_t0.elapsed() >= Duration::from_secs(2), "not before the timeout");
    assert_eq!(pa.len(), (lines[0].len() - 12) / 4 + 1, "client A: every window");
    assert_eq!(pb.len(), (lines[1].len() - 12) / 4 + 1, "client B: every window");
    assert_eq!(hostile_preds.len(), pa.len(), "the frames after the over-long line are processed");
    // Each client's windows are what predict gives offline on the same frames.
    for (preds, clip) in [(&pa, clips[0]), (&pb, clips[1])] {
        for (k, p) in preds.iter().enumerate().step_by(3) {
            let start = (k * 4).to_string();
            let offline: Value =
                serde_json::from_str(&ok(&["predict", "--run", r, "--data", d, "--clip", clip, "--start", &start, "--frames", "12", "--json"])).unwrap();
            assert_eq!(p["top"][0]["class"], offline["top"][0]["class"], "{clip} window {k}");
            let (x, y) = (p["top"][0]["probability"].as_f64().unwrap(), offline["top"][0]["probability"].as_f64().unwrap());
            assert!((x - y).abs() < 1e-6, "{clip} window {k}: {x} vs {y}");
        }
    }
    drop(server);
    let log = log.join().unwrap().join("\n");
    assert!(log.contains("longer than --max-line-bytes 65536"), "{log}");
    assert!(log.contains("does not carry the token"), "{log}");
    assert!(log.contains("nothing received for 3 s"), "{log}");
}

#[test]
fn capacity_and_access_are_enforced() {
    let (_, run) = setup();
    let r = run.to_str().unwrap();
    let addr = format!("127.0.0.1:{}", free_port());
    let _server = Server(
        bin()
            .args(["stream", "--run", r, "--listen", &addr, "--max-clients", "1"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    let _first = connect(&addr);
    std::thread::sleep(Duration::from_millis(300));
    let second = connect(&addr);
    second.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut line = String::new();
    BufReader::new(second).read_line(&mut line).unwrap();
    assert!(line.contains("server full") && line.contains("--max-clients 1"), "{line}");
    // Other machines' reach needs a token.
    let out = common::run(&["stream", "--run", r, "--listen", "0.0.0.0:0"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--token-file"), "{err}");
}

/// `GET path` on `addr`; the body of the response.
fn http_get(addr: &str, path: &str) -> String {
    let mut c = connect(addr);
    write!(c, "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").unwrap();
    c.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut out = String::new();
    let _ = std::io::Read::read_to_string(&mut c, &mut out);
    out.split("\r\n\r\n").nth(1).unwrap_or_default().to_string()
}

#[test]
fn the_live_view_shows_the_skeleton_and_the_classes_in_a_browser() {
    let Some(chromium) = common::chromium("the live view check") else { return };
    let (data, run) = setup();
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    let frames = ok(&["replay", "--data", d, "--clip", "#3", "--run", r, "--fps", "0"]);
    let addr = format!("127.0.0.1:{}", free_port());
    let mut child = bin()
        .args(["stream", "--run", r, "--window", "12", "--stride", "4", "--http", &addr, "--http-linger", "120"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(frames.as_bytes()).unwrap();
    let _server = Server(child);
    let layout: Value = serde_json::from_str(&http_get(&addr, "/layout")).unwrap();
    let classes: Vec<String> = layout["classes"].as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    assert_eq!(layout["parts"]["body"]["layout"], "azure_kinect_32");
    // The prediction of the piped-in clip is published before the page connects: wait for it.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        let mut c = connect(&addr);
        write!(c, "GET /events HTTP/1.1\r\nHost: {addr}\r\n\r\n").unwrap();
        c.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let mut buf = vec![0u8; 4096];
        let n = std::io::Read::read(&mut c, &mut buf).unwrap_or(0);
        let mut text = String::from_utf8_lossy(&buf[..n]).into_owned();
        if !text.contains("data: ") {
            let n = std::io::Read::read(&mut c, &mut buf).unwrap_or(0);
            text += &String::from_utf8_lossy(&buf[..n]);
        }
        if text.contains("data: ") {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let dir = scratch().join("live");
    std::fs::create_dir_all(&dir).unwrap();
    let url = format!("http://{addr}/?snapshot");
    let profile = dir.join("profile");
    let browse = |extra: &[&str]| common::browse(&chromium, &profile, &url, 5000, extra);
    let dom = browse(&["--dump-dom"]);
    let body = common::BodyTag::of(&dom);
    assert!(body.attr("data-events").parse::<u32>().unwrap_or(0) >= 1, "no prediction reached the page: {body}");
    assert_eq!(body.attr("data-joints-drawn"), "32", "the body's 32 joints drawn: {body}");
    assert!(classes.contains(&body.attr("data-top-class")), "{body}");
    let shown = classes.iter().filter(|c| dom.contains(&format!("<span class=\"name\">{c}</span>"))).count();
    assert_eq!(shown, 3, "the top 3 classes as bars");
    let shot = dir.join("live.png");
    browse(&["--window-size=900,600", &format!("--screenshot={}", shot.display())]);
    let png = image::open(&shot).unwrap().to_rgb8();
    // The body is drawn in #3572a5 on the canvas.
    let blue = png.pixels().filter(|p| (p.0[0] as i32 - 0x35).abs() < 40 && (p.0[1] as i32 - 0x72).abs() < 40 && (p.0[2] as i32 - 0xa5).abs() < 40).count();
    assert!(blue > 300, "the screenshot shows no skeleton ({blue} skeleton-coloured pixels)");
}
