//! What the live view costs recognition: a 1280 x 720 video at 30 frames/s played by `stream
//! --video --realtime` (pose estimation, a run trained on BISINDO7's MediaPipe body keypoints:
//! the lighter estimation leaves the 2 cores room for the machine's own noise, which the
//! holistic run's did not on every CI machine)
//! without `--http`, with `--http` and no page open, and with a headless Chromium on the page
//! for the whole run, on this machine's cores (so the browser's own work counts too).
//!
//! - No page open: no frame dropped beyond the ones this machine drops without `--http` too
//!   (within the counts' noise), median latency (frame to label) within 1.1x of the run without
//!   `--http` in the same round (the rounds' median ratio).
//! - The page open: at most 2 % of the frames dropped beyond those, median latency within 1.5x.
//!
//! A CI machine drops frames now and then with no `--http` at all (3 and 5 of 1,440 on two
//! runs), in bursts, when its cores are taken from it; those are the machine's, not the view's.
//! The report also gives the stream's CPU time a frame (the process and its ffmpeg), which
//! tells a costlier stream from a noisier machine when a bound is missed.
//!
//! The browser is started before the stream (its own start-up is not recognition's cost) and
//! runs without the privilege to raise its priority, as a user's browser does.
//!
//! The test is alone in its binary, so no other test runs beside it (cargo runs test binaries
//! one after another). The video is made here from the photo scripts/hand-models.sh fetches
//! (the ultralytics `bus.jpg`), moving across a grey 1280 x 720 frame.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{bin, ok};

fn models() -> Option<PathBuf> {
    skelfuse_core::testing::files_in(
        skelfuse_hands::runtime::default_dir(),
        &["pose_landmark_full.onnx", "hand_landmark_full.onnx", "hand_recrop.onnx", "photos/bus.png"],
        "run scripts/hand-models.sh",
    )
}

/// `seconds` of the photo, 720 px tall, moving right across a grey 1280 x 720 frame at 20 px/s,
/// H.264 at 30 frames/s.
fn video_720p(photo: &Path, dir: &Path, seconds: u32) -> Option<PathBuf> {
    let v = dir.join("street-720p.mp4");
    let args = [
        "-loglevel",
        "error",
        "-y",
        "-f",
        "lavfi",
        "-i",
        &format!("color=c=gray:s=1280x720:r=30:d={seconds}"),
        "-loop",
        "1",
        "-i",
        photo.to_str().unwrap(),
        "-filter_complex",
        "[1]scale=-2:720[p];[0][p]overlay=x='200+20*t':y=0:shortest=1",
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv420p",
        "-r",
        "30",
        v.to_str().unwrap(),
    ];
    let Ok(o) = Command::new("ffmpeg").args(args).output() else {
        skelfuse_core::testing::skip("no ffmpeg (apt-get install ffmpeg)");
        return None;
    };
    assert!(o.status.success(), "ffmpeg: {}", String::from_utf8_lossy(&o.stderr));
    Some(v)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Kills the child when dropped.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// What one play gave: frames estimated and dropped, and each prediction's latency, ms.
#[derive(Debug)]
struct Played {
    estimated: u64,
    dropped: u64,
    latencies: Vec<f64>,
    /// How many predictions came after the live view had drawn a frame (their `stages_ms`
    /// carry a `view` time).
    after_a_view: usize,
    /// CPU time (user and system) of the stream process and the ffmpeg it decodes with, s.
    cpu_s: f64,
}

impl Played {
    fn median(&self) -> f64 {
        let mut l = self.latencies.clone();
        l.sort_by(f64::total_cmp);
        l[l.len() / 2]
    }

    /// CPU time per frame estimated, ms.
    fn cpu_per_frame(&self) -> f64 {
        1000.0 * self.cpu_s / self.estimated.max(1) as f64
    }
}

/// CPU time (user and system) of this process's children waited for so far, s.
fn children_cpu() -> f64 {
    // SAFETY: getrusage writes only the struct it is given.
    let u = unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        assert_eq!(libc::getrusage(libc::RUSAGE_CHILDREN, &mut u), 0);
        u
    };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    s(u.ru_utime) + s(u.ru_stime)
}

/// One HTTP/1.1 request to `addr` (`METHOD PATH`); the response's head and body (read by its
/// Content-Length: Chromium's DevTools endpoint keeps the connection open), or None where
/// nothing answers yet.
fn http(addr: &str, method: &str, path: &str) -> Option<String> {
    use std::io::{BufRead, Read, Write};
    let mut c = std::net::TcpStream::connect(addr).ok()?;
    c.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(c, "{method} {path} HTTP/1.1\r\nHost: {addr}\r\n\r\n").ok()?;
    let mut r = std::io::BufReader::new(c);
    let (mut head, mut length) = (String::new(), 0usize);
    loop {
        let mut line = String::new();
        if r.read_line(&mut line).ok()? == 0 || line.trim().is_empty() {
            break;
        }
        if let Some(v) = line.to_ascii_lowercase().strip_prefix("content-length:") {
            length = v.trim().parse().ok()?;
        }
        head += &line;
    }
    let mut body = vec![0u8; length];
    r.read_exact(&mut body).ok()?;
    Some(head + &String::from_utf8_lossy(&body))
}

/// A headless Chromium, started before the stream so that its own start-up is not what is
/// measured, as a user's browser: without the privilege to raise its processes' priority
/// (as root, which these tests may run as, Chromium renices its compositor to -8; a user's
/// browser cannot). Pages are opened in it through its DevTools HTTP endpoint.
fn browser(chromium: &Path, dir: &Path, tag: &str) -> (Killed, String) {
    let port = free_port();
    let profile = dir.join(format!("{tag}-profile"));
    let child = Command::new("setpriv")
        .args(["--inh-caps=-sys_nice", "--bounding-set=-sys_nice"])
        .arg(chromium)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking", "--disable-component-update"])
        .args(["--disable-sync", "--window-size=1280,800", &format!("--remote-debugging-port={port}")])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("about:blank")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("running chromium under setpriv (util-linux)");
    let child = Killed(child);
    let devtools = format!("127.0.0.1:{port}");
    let t0 = Instant::now();
    while !http(&devtools, "GET", "/json/version").is_some_and(|r| r.contains("Browser")) {
        assert!(t0.elapsed() < Duration::from_secs(60), "chromium's DevTools endpoint did not answer");
        std::thread::sleep(Duration::from_millis(100));
    }
    // Let its start-up work settle.
    std::thread::sleep(Duration::from_secs(2));
    (child, devtools)
}

/// Plays `video` in real time; with `http`, serves the live view, and with `page`, has a
/// headless Chromium on the page from the stream's start to its end.
fn play(run: &Path, video: &Path, dir: &Path, tag: &str, http_view: bool, page: Option<&Path>) -> Played {
    let addr = format!("127.0.0.1:{}", free_port());
    let err = dir.join(format!("{tag}.err"));
    let browser = page.map(|chromium| browser(chromium, dir, tag));
    let mut cmd = bin();
    cmd.args(["stream", "--run", run.to_str().unwrap(), "--video", video.to_str().unwrap(), "--realtime", "--window", "16", "--stride", "8"]);
    if http_view {
        cmd.args(["--http", &addr]);
    }
    let mut child = cmd.stdout(Stdio::piped()).stderr(std::fs::File::create(&err).unwrap()).spawn().unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut child = Killed(child);
    if let Some((_, devtools)) = &browser {
        // The page is served once the run is loaded, before the video starts.
        let t0 = Instant::now();
        while !std::fs::read_to_string(&err).unwrap_or_default().contains("live view on") {
            assert!(t0.elapsed() < Duration::from_secs(60), "no live view: {}", std::fs::read_to_string(&err).unwrap_or_default());
            std::thread::sleep(Duration::from_millis(10));
        }
        let opened = http(devtools, "PUT", &format!("/json/new?http://{addr}/")).unwrap_or_default();
        assert!(opened.contains("200 OK"), "opening the page: {opened}");
    }
    let text = std::io::read_to_string(stdout).unwrap();
    // The browser is waited for after this, so only the stream's (and its ffmpeg's) time is
    // between the two readings.
    let cpu_before = children_cpu();
    let status = child.0.wait().unwrap();
    let cpu_s = children_cpu() - cpu_before;
    drop(browser);
    let said = std::fs::read_to_string(&err).unwrap();
    assert!(status.success(), "{tag}: {said}");
    let lines: Vec<Value> = text.lines().map(|l| serde_json::from_str::<Value>(l).unwrap()).filter(|v| v["latency_ms"].is_number()).collect();
    let latencies: Vec<f64> = lines.iter().filter_map(|v| v["latency_ms"].as_f64()).collect();
    let after_a_view = lines.iter().filter(|v| v["stages_ms"]["view"].is_number()).count();
    let counts: Vec<u64> = said.split("frames estimated, ").flat_map(|x| x.split(' ')).filter_map(|w| w.trim_end_matches(',').parse().ok()).collect();
    assert!(counts.len() >= 2 && !latencies.is_empty(), "{tag}: {said}");
    Played { estimated: counts[counts.len() - 2], dropped: counts[counts.len() - 1], latencies, after_a_view, cpu_s }
}

#[test]
fn the_live_view_costs_recognition_next_to_nothing_on_a_720p_camera() {
    let Some(models) = models() else { return };
    let Some(chromium) = common::chromium("the live view's cost") else { return };
    let Some(bisindo) = common::shared_data().map(|d| d.join("bisindo7/MP_Data")) else { return };
    let dir = common::scratch("live-load");
    let Some(video) = video_720p(&models.join("photos/bus.png"), &dir, 12) else { return };
    let data = dir.join("bisindo7");
    let _ = std::fs::remove_dir_all(&data);
    ok(&["import", "mediapipe-npy", "--input", bisindo.to_str().unwrap(), "--out", data.to_str().unwrap()]);
    let cfg_text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml"))
        .unwrap()
        .replace("dir = \"out/demo/dataset\"", "dir = \"out/demo/dataset\"\nselect = \"body2d\"")
        .replace("fusion = \"stacked-s4\"", "fusion = \"body\"")
        .replace("size = 64", "size = 32")
        .replace("epochs = 24", "epochs = 1")
        .replace("device = \"auto\"", "device = \"cpu\"");
    let cfg = dir.join("tiny.toml");
    std::fs::write(&cfg, cfg_text).unwrap();
    let run = dir.join("run");
    let _ = std::fs::remove_dir_all(&run);
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);

    // Rounds of the three, interleaved, their order rotated each round (so that no setting is
    // always the one after the browser quits): one play's median moves by about 10 % from one
    // play to the next here, with nothing changed, and a CI machine's speed drifts within a
    // round too. So latency is judged per round, each setting's median against the one without
    // --http in the same round, and the rounds' ratios' median is held to the bound; drops are
    // summed over the rounds. Where two rounds miss the bounds, two more are played and the four
    // are judged together (the bounds themselves stay).
    // A browser's first run on a machine builds its caches (fonts, shaders) for seconds: done
    // once here, before anything is measured, as a user's browser has long done it.
    {
        let (_warm, devtools) = browser(&chromium, &dir, "warm-up");
        let opened = http(&devtools, "PUT", "/json/new?data:text/html,%3Cp%3Ewarm%3C/p%3E%3Ccanvas%3E%3C/canvas%3E").unwrap_or_default();
        assert!(opened.contains("200 OK"), "opening a page: {opened}");
        std::thread::sleep(Duration::from_secs(3));
    }
    let frames: u64 = 12 * 30;
    let mut plays: [Vec<Played>; 3] = Default::default();
    let pooled = |plays: &[Vec<Played>; 3], k: usize| Played {
        estimated: plays[k].iter().map(|p| p.estimated).sum(),
        dropped: plays[k].iter().map(|p| p.dropped).sum(),
        latencies: plays[k].iter().flat_map(|p| p.latencies.iter().copied()).collect(),
        after_a_view: plays[k].iter().map(|p| p.after_a_view).sum(),
        cpu_s: plays[k].iter().map(|p| p.cpu_s).sum(),
    };
    // The page closed may drop what the machine drops on its own, and more only within the
    // counts' noise: three standard deviations of the difference of two counts (about the
    // square root of their sum), at least 0.5 % of the frames. The fault this guards against
    // dropped 5 % (66 of 1,236 frames of a 720p video, every frame drawn with nobody watching),
    // far past that (3 sqrt(66) is 24).
    let noise = |a: u64, b: u64, rounds: u64| (3.0 * ((a + b) as f64).sqrt()).max((rounds * frames) as f64 / 200.0);
    let unwatched_ok =
        |alone: &Played, unwatched: &Played, rounds: u64| unwatched.dropped as f64 <= alone.dropped as f64 + noise(alone.dropped, unwatched.dropped, rounds);
    let watched_ok = |alone: &Played, watched: &Played, rounds: u64| watched.dropped as f64 <= alone.dropped as f64 + 0.02 * (rounds * frames) as f64;
    // Setting k's median latency over the one without --http, per round; and their median.
    let ratios = |plays: &[Vec<Played>; 3], k: usize| -> Vec<f64> { plays[k].iter().zip(&plays[0]).map(|(p, a)| p.median() / a.median()).collect() };
    let ratio = |plays: &[Vec<Played>; 3], k: usize| {
        let mut r = ratios(plays, k);
        r.sort_by(f64::total_cmp);
        (r[(r.len() - 1) / 2] + r[r.len() / 2]) / 2.0
    };
    let within = |plays: &[Vec<Played>; 3], rounds: u64| {
        let (alone, unwatched, watched) = (pooled(plays, 0), pooled(plays, 1), pooled(plays, 2));
        unwatched_ok(&alone, &unwatched, rounds) && ratio(plays, 1) <= 1.1 && watched_ok(&alone, &watched, rounds) && ratio(plays, 2) <= 1.5
    };
    let mut rounds: u64 = 0;
    while rounds < 4 {
        for k in 0..3 {
            let setting = (k + rounds as usize) % 3;
            let (tag, http_view, page) = [("alone", false, None), ("unwatched", true, None), ("watched", true, Some(chromium.as_path()))][setting];
            plays[setting].push(play(&run, &video, &dir, &format!("{tag}{rounds}"), http_view, page));
        }
        rounds += 1;
        if rounds == 2 && within(&plays, rounds) {
            break;
        }
    }
    let (alone, unwatched, watched) = (pooled(&plays, 0), pooled(&plays, 1), pooled(&plays, 2));
    let round_ratios = |k: usize| ratios(&plays, k).iter().map(|r| format!("{r:.2}")).collect::<Vec<_>>().join(" ");
    let report = format!(
        "medians without --http {:.1} ms, no page {:.1} ms, page open {:.1} ms (each round's no page / page open over without --http: {} / {}); CPU {:.2} / {:.2} / {:.2} ms a frame; dropped {} / {} / {} of {} frames each ({rounds} rounds)",
        alone.median(),
        unwatched.median(),
        watched.median(),
        round_ratios(1),
        round_ratios(2),
        alone.cpu_per_frame(),
        unwatched.cpu_per_frame(),
        watched.cpu_per_frame(),
        alone.dropped,
        unwatched.dropped,
        watched.dropped,
        rounds * frames
    );
    eprintln!("{report}");
    for p in plays.iter().flatten() {
        assert_eq!(p.estimated + p.dropped, frames, "every frame accounted for: {report}");
    }
    // Nobody watching: nothing drawn until the source ends (its last frame is drawn then, for a
    // page opened later). The page open: frames drawn from the start.
    for p in &plays[1] {
        assert!(p.after_a_view <= 2, "no page, yet frames were drawn: {p:?}");
    }
    for p in &plays[2] {
        assert!(p.after_a_view as f64 >= 0.8 * p.latencies.len() as f64, "the page was not shown frames for the whole run: {p:?}");
    }
    // No page: no more dropped than without --http, beyond the counts' noise (`noise`).
    assert!(unwatched_ok(&alone, &unwatched, rounds), "no page: no more frames dropped than without --http: {report}");
    assert!(ratio(&plays, 1) <= 1.1, "no page: latency within 1.1x (the rounds' median ratio): {report}");
    assert!(watched_ok(&alone, &watched, rounds), "page open: at most 2 % more dropped than without --http: {report}");
    assert!(ratio(&plays, 2) <= 1.5, "page open: latency within 1.5x (the rounds' median ratio): {report}");
}
