//! From video to actions: `recognize --video` against `holistic` then `recognize --skeletons`,
//! for a run trained on MediaPipe keypoints (BISINDO7 from `../shared/data`) and one trained on
//! `holistic` output; the overlay video; `stream --video --realtime` with its live view in
//! headless Chromium; and the refusals (a video that does not decode, a camera that does not
//! exist, a run whose views a video cannot give).
//!
//! The videos are made here from a real photo that scripts/hand-models.sh fetches (the
//! ultralytics `bus.jpg`): a window panning over the people, encoded by ffmpeg.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

mod common;
use common::{bin, fails, ok};

fn pose_models() -> Option<PathBuf> {
    skelfuse_core::testing::files_in(
        skelfuse_hands::runtime::default_dir(),
        &["pose_landmark_full.onnx", "hand_landmark_full.onnx", "hand_recrop.onnx", "photos/bus.png"],
        "run scripts/hand-models.sh",
    )
}

fn ffmpeg(args: &[&str]) -> Option<()> {
    let Ok(o) = std::process::Command::new("ffmpeg").args(["-loglevel", "error", "-y"]).args(args).output() else {
        skelfuse_core::testing::skip("no ffmpeg (apt-get install ffmpeg)");
        return None;
    };
    assert!(o.status.success(), "ffmpeg {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    Some(())
}

/// `frames` frames of a 480 x 640 window panning right over the photo from x = `x0`, 2 px a
/// frame (the person on the left stays in view), as an H.264 video at 30 frames/s.
fn pan_video(models: &Path, dir: &Path, name: &str, x0: u32, frames: u32) -> Option<PathBuf> {
    let photo = image::open(models.join("photos/bus.png")).unwrap().to_rgb8();
    let fr = dir.join(format!("{name}-frames"));
    std::fs::create_dir_all(&fr).unwrap();
    for t in 0..frames {
        image::imageops::crop_imm(&photo, x0 + 2 * t, 300, 480, 640).to_image().save(fr.join(format!("f{t:03}.png"))).unwrap();
    }
    let v = dir.join(format!("{name}.mp4"));
    ffmpeg(&["-framerate", "30", "-i", fr.join("f%03d.png").to_str().unwrap(), "-c:v", "libx264", "-pix_fmt", "yuv420p", v.to_str().unwrap()])?;
    Some(v)
}

fn tiny_config(dir: &Path, select: &str) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml")).unwrap();
    let text = if select.contains("hands") { text } else { text.replace("fusion = \"stacked-s4\"", "fusion = \"body\"") };
    let text = text
        .replace("dir = \"out/demo/dataset\"", &format!("dir = \"out/demo/dataset\"\nselect = \"{select}\""))
        .replace("size = 64", "size = 32")
        .replace("epochs = 24", "epochs = 1")
        .replace("device = \"auto\"", "device = \"cpu\"");
    let cfg = dir.join(format!("tiny-{select}.toml"));
    std::fs::write(&cfg, text).unwrap();
    cfg
}

/// What the tests share: the models folder, the scratch folder, the test video, and a run
/// trained on BISINDO7's MediaPipe keypoints (normalized image coordinates, body and hands 2D).
struct Setup {
    models: PathBuf,
    dir: PathBuf,
    video: PathBuf,
    bisindo_run: PathBuf,
}

fn setup() -> Option<&'static Setup> {
    static S: std::sync::OnceLock<Option<Setup>> = std::sync::OnceLock::new();
    S.get_or_init(|| {
        let models = pose_models()?;
        let bisindo = common::shared_data()?.join("bisindo7/MP_Data");
        let dir = common::scratch("recognize");
        let video = pan_video(&models, &dir, "pan", 0, 60)?;
        let data = dir.join("bisindo7");
        let _ = std::fs::remove_dir_all(&data);
        ok(&["import", "mediapipe-npy", "--input", bisindo.to_str().unwrap(), "--out", data.to_str().unwrap()]);
        let run = dir.join("run-bisindo7");
        let _ = std::fs::remove_dir_all(&run);
        let cfg = tiny_config(&dir, "body2d+hands2d");
        ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
        Some(Setup { models, dir, video, bisindo_run: run })
    })
    .as_ref()
}

fn lines(text: &str) -> Vec<Value> {
    text.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// Same windows, same top classes, probabilities within 1e-5.
fn assert_same_windows(a: &[Value], b: &[Value]) {
    assert_close_windows(a, b, 1e-5)
}

/// Same windows, same top classes, probabilities within `tol`.
fn assert_close_windows(a: &[Value], b: &[Value], tol: f64) {
    assert_eq!(a.len(), b.len(), "window counts");
    for (x, y) in a.iter().zip(b) {
        for k in ["first_frame", "last_frame", "frames", "time"] {
            assert_eq!(x[k], y[k], "{k}: {x} vs {y}");
        }
        let (tx, ty) = (x["top"].as_array().unwrap(), y["top"].as_array().unwrap());
        assert_eq!(tx.len(), ty.len());
        for (p, q) in tx.iter().zip(ty) {
            assert_eq!(p["class"], q["class"], "{x} vs {y}");
            let d = (p["probability"].as_f64().unwrap() - q["probability"].as_f64().unwrap()).abs();
            assert!(d <= tol, "probability differs by {d}: {x} vs {y}");
        }
    }
}

/// The run exported as ONNX recognizes the video as libtorch does, on ONNX Runtime and on tract
/// (the same windows and classes, probabilities within 1e-4) and evaluates to the same metrics,
/// also from the deploy build, which links no libtorch; a model.onnx of other weights, or none,
/// is refused naming the file and what to do.
#[test]
fn an_exported_run_recognizes_a_video_on_onnx_runtime_and_tract_as_on_libtorch() {
    let Some(s) = setup() else { return };
    if std::env::var_os("SKELFUSE_PYTHON").is_none() {
        skelfuse_core::testing::skip("the ONNX runtimes: SKELFUSE_PYTHON (the torch venv's Python) is not set; scripts/dev sets it");
        return;
    }
    let run = s.dir.join("run-bisindo7-onnx");
    let _ = std::fs::remove_dir_all(&run);
    std::fs::create_dir_all(&run).unwrap();
    for f in std::fs::read_dir(&s.bisindo_run).unwrap().flatten() {
        std::fs::copy(f.path(), run.join(f.file_name())).unwrap();
    }
    let _ = std::fs::remove_file(run.join("model.onnx"));
    let (v, r) = (s.video.to_str().unwrap(), run.to_str().unwrap());
    let err = fails(&["recognize", "--run", r, "--video", v, "--model-runtime", "ort", "--quiet"]);
    assert!(err.contains("model.onnx: no such file") && err.contains("skelfuse export --run"), "{err}");
    ok(&["export", "--run", r, "--format", "onnx"]);
    let args = |rt: &'static str| vec!["recognize", "--run", r, "--video", v, "--window", "16", "--stride", "8", "--model-runtime", rt, "--quiet"];
    let torch = lines(&ok(&args("torch")));
    assert_eq!(torch.len(), 6);
    for rt in ["ort", "tract"] {
        assert_close_windows(&torch, &lines(&ok(&args(rt))), 1e-4);
    }
    // eval on the run's test split: the same metrics on every runtime.
    let data = s.dir.join("bisindo7");
    let eval = |program: Option<&Path>, rt: &str| -> Value {
        let a = ["eval", "--run", r, "--data", data.to_str().unwrap(), "--json", "--model-runtime", rt];
        serde_json::from_str(&program.map_or_else(|| ok(&a), |p| common::ok_with(p, &a))).unwrap()
    };
    let torch_eval = eval(None, "torch");
    assert!(torch_eval["samples"].as_u64().unwrap() > 0, "{torch_eval}");
    for rt in ["ort", "tract"] {
        let e = eval(None, rt);
        for k in ["samples", "top1", "macc", "per_class", "confusion"] {
            assert_eq!(e[k], torch_eval[k], "eval --model-runtime {rt}: {k}");
        }
    }
    // The deploy build (no libtorch): links none, runs the exported run as libtorch does, and
    // says what it leaves out.
    if let Some(deploy) = common::deploy_bin() {
        let o = std::process::Command::new("ldd").arg(&deploy).output().expect("ldd runs");
        let linked = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success() && !linked.contains("libtorch") && !linked.contains("libc10"), "{} links: {linked}", deploy.display());
        let mut a = args("auto");
        a.truncate(a.len() - 3);
        a.push("--quiet");
        assert_close_windows(&torch, &lines(&common::ok_with(&deploy, &a)), 1e-4);
        let e = eval(Some(&deploy), "auto");
        for k in ["samples", "top1", "macc", "per_class", "confusion"] {
            assert_eq!(e[k], torch_eval[k], "the deploy build's eval: {k}");
        }
        let o = std::process::Command::new(&deploy).args(["train", "--config", "x.toml"]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("`skelfuse train` needs libtorch") && err.contains("deploy build"), "{err}");
        let o = std::process::Command::new(&deploy).args(["recognize", "--run", r, "--video", v, "--model-runtime", "torch", "--quiet"]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("needs libtorch"), "{err}");
    }
    // A model.onnx written from other weights (here: the run trained on, after its export).
    let best = run.join("best.safetensors");
    let mut bytes = std::fs::read(&best).unwrap();
    let n = bytes.len();
    bytes[n - 1] ^= 1;
    std::fs::write(&best, bytes).unwrap();
    let err = fails(&["recognize", "--run", r, "--video", v, "--model-runtime", "tract", "--quiet"]);
    assert!(err.contains("model.onnx") && err.contains("other weights") && err.contains("export it again"), "{err}");
}

/// `recognize --video` and `recognize --skeletons` on `holistic`'s lines of the same video.
fn video_and_skeletons_agree(s: &Setup, run: &Path, tag: &str) -> Vec<Value> {
    let (v, r) = (s.video.to_str().unwrap(), run.to_str().unwrap());
    let direct = lines(&ok(&["recognize", "--run", r, "--video", v, "--window", "16", "--stride", "8", "--quiet"]));
    // 60 frames, windows of 16 every 8: frames 0-15, 8-23, ..., 40-55.
    assert_eq!(direct.len(), 6, "{direct:?}");
    assert_eq!(direct[0]["first_frame"], 0);
    assert_eq!(direct[5]["last_frame"], 55);
    assert_eq!(direct[1]["frames"], serde_json::json!(["frame_000009.png", "frame_000024.png"]));
    let t = direct[1]["time"].as_array().unwrap();
    assert!((t[0].as_f64().unwrap() - 8.0 / 30.0).abs() < 1e-9 && (t[1].as_f64().unwrap() - 23.0 / 30.0).abs() < 1e-9, "{t:?}");
    let classes: Vec<String> = serde_json::from_str::<Value>(&std::fs::read_to_string(run.join("normalization.json")).unwrap()).unwrap()["classes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap().to_string())
        .collect();
    for w in &direct {
        let top = w["top"].as_array().unwrap();
        assert_eq!(top.len(), classes.len().min(3));
        assert!(top.iter().all(|c| classes.contains(&c["class"].as_str().unwrap().to_string())), "{w}");
        let p: Vec<f64> = top.iter().map(|c| c["probability"].as_f64().unwrap()).collect();
        assert!(p.windows(2).all(|x| x[0] >= x[1]) && p.iter().sum::<f64>() <= 1.0 + 1e-6, "{w}");
    }
    let sk = s.dir.join(format!("{tag}-holistic.jsonl"));
    ok(&["holistic", "--frames", v, "--out", sk.to_str().unwrap(), "--quiet"]);
    let from_lines = lines(&ok(&["recognize", "--run", r, "--skeletons", sk.to_str().unwrap(), "--window", "16", "--stride", "8"]));
    assert_same_windows(&direct, &from_lines);
    direct
}

#[test]
fn a_run_on_mediapipe_keypoints_recognizes_a_video_as_it_does_holistic_output() {
    let Some(s) = setup() else { return };
    let direct = video_and_skeletons_agree(s, &s.bisindo_run, "bisindo7");

    // --out is written whole; --overlay is the video with the skeletons and the class drawn.
    let (v, r) = (s.video.to_str().unwrap(), s.bisindo_run.to_str().unwrap());
    let out = s.dir.join("windows.jsonl");
    let overlay = s.dir.join("overlay.mp4");
    let saved = s.dir.join("saved.jsonl");
    let printed = ok(&[
        "recognize",
        "--run",
        r,
        "--video",
        v,
        "--window",
        "16",
        "--stride",
        "8",
        "--out",
        out.to_str().unwrap(),
        "--overlay",
        overlay.to_str().unwrap(),
        "--save-skeletons",
        saved.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(printed.is_empty(), "{printed}");
    assert_same_windows(&direct, &lines(&std::fs::read_to_string(&out).unwrap()));
    assert_eq!(std::fs::read_to_string(&saved).unwrap().lines().count(), 60);
    let frames = s.dir.join("overlay-frames");
    std::fs::create_dir_all(&frames).unwrap();
    ffmpeg(&["-i", overlay.to_str().unwrap(), frames.join("o%03d.png").to_str().unwrap()]).unwrap();
    ffmpeg(&["-i", v, frames.join("v%03d.png").to_str().unwrap()]).unwrap();
    assert!(frames.join("o060.png").exists() && !frames.join("o061.png").exists(), "60 frames in the overlay");
    // Frame 20 (after the first window): the label band in the top left corner darkens the
    // photo, and the skeleton's cyan bones appear where the video has none.
    let (o, f) = (image::open(frames.join("o020.png")).unwrap().to_rgb8(), image::open(frames.join("v020.png")).unwrap().to_rgb8());
    let luma = |img: &image::RgbImage, x0: u32, y0: u32, w: u32, h: u32| -> f64 {
        let mut sum = 0.0;
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                let p = img.get_pixel(x, y).0;
                sum += (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0;
            }
        }
        sum / (w * h) as f64
    };
    assert!(luma(&o, 100, 2, 60, 10) < luma(&f, 100, 2, 60, 10) - 20.0, "no label band");
    let cyan = |img: &image::RgbImage| img.pixels().filter(|p| p.0[0] < 90 && p.0[1] > 170 && p.0[2] > 200).count();
    assert!(cyan(&o) > cyan(&f) + 200, "no skeleton drawn: {} vs {} cyan pixels", cyan(&o), cyan(&f));
}

/// A graph run (ST-GCN on the fused graph of MediaPipe's body and both hands, with MMAction2's
/// UniformSampleFrames and PreNormalize2D) recognizes a video as it does `holistic`'s lines.
#[test]
fn a_graph_run_recognizes_a_video_as_it_does_holistic_output() {
    let Some(s) = setup() else { return };
    let cfg = tiny_config(&s.dir, "body2d+hands2d");
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("fusion = \"stacked-s4\"", "fusion = \"graph-fused\"\nsample = \"uniform\"\nnormalize = \"pre-normalize\"")
        .replace("arch = \"resnet18\"", "arch = \"stgcn\"")
        .replace("size = 32", "size = 16")
        .replace("range = \"byte\"", "range = \"unit\"");
    let graph_cfg = s.dir.join("tiny-graph.toml");
    std::fs::write(&graph_cfg, text).unwrap();
    let run = s.dir.join("run-bisindo7-graph");
    let _ = std::fs::remove_dir_all(&run);
    let data = s.dir.join("bisindo7");
    ok(&["train", "--config", graph_cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
    let norm: Value = serde_json::from_str(&std::fs::read_to_string(run.join("normalization.json")).unwrap()).unwrap();
    assert_eq!((&norm["encode"]["fusion"], &norm["encode"]["normalize"]), (&serde_json::json!("graph-fused"), &serde_json::json!("pre-normalize")));
    video_and_skeletons_agree(s, &run, "graph");
}

#[test]
fn a_run_trained_on_holistic_output_recognizes_a_video_as_it_does_holistic_output() {
    let Some(s) = setup() else { return };
    let d = s.dir.join("holistic-run");
    let _ = std::fs::remove_dir_all(&d);
    let (videos, labels) = (d.join("videos"), d.join("labels"));
    for p in [&videos, &labels] {
        std::fs::create_dir_all(p).unwrap();
    }
    // Two recordings, labelled reach, screw, ... in runs of 5 frames.
    for (r, name) in ["worker_a", "worker_b"].iter().enumerate() {
        let Some(v) = pan_video(&s.models, &d, name, 190 + 10 * r as u32, 20) else { return };
        std::fs::rename(v, videos.join(format!("{name}.mp4"))).unwrap();
        let text: String = (0..20).map(|t| if (t / 5) % 2 == 0 { "reach\n" } else { "screw\n" }).collect();
        std::fs::write(labels.join(format!("{name}.txt")), text).unwrap();
    }
    let est = d.join("estimates");
    ok(&["holistic", "--videos", videos.to_str().unwrap(), "--out", est.to_str().unwrap(), "--quiet"]);
    std::fs::write(d.join("split.csv"), "worker_a,train\nworker_b,test\n").unwrap();
    let data = d.join("data");
    ok(&[
        "import",
        "pose",
        "--input",
        est.to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
        "--split-file",
        d.join("split.csv").to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    let run = d.join("run");
    let cfg = tiny_config(&d, "body3d+hands2d");
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
    let direct = video_and_skeletons_agree(s, &run, "holistic-run");
    let classes: Vec<&str> = direct.iter().map(|w| w["top"][0]["class"].as_str().unwrap()).collect();
    assert!(classes.iter().all(|c| ["reach", "screw"].contains(c)), "{classes:?}");
}

#[test]
fn what_a_video_or_a_run_cannot_give_is_refused_and_nothing_is_written() {
    let Some(s) = setup() else { return };
    let r = s.bisindo_run.to_str().unwrap();
    let out = s.dir.join("refused.jsonl");
    let overlay = s.dir.join("refused.mp4");
    // A video that does not decode.
    let bad = s.dir.join("bad.mp4");
    std::fs::write(&bad, b"\x00\x00\x00\x18ftypmp42 not really a video").unwrap();
    let err =
        fails(&["recognize", "--run", r, "--video", bad.to_str().unwrap(), "--out", out.to_str().unwrap(), "--overlay", overlay.to_str().unwrap(), "--quiet"]);
    assert!(err.contains("bad") && err.contains("ffmpeg"), "{err}");
    let err = fails(&["recognize", "--run", r, "--video", s.dir.join("missing.mp4").to_str().unwrap(), "--quiet"]);
    assert!(err.contains("missing.mp4") && err.contains("no such video file"), "{err}");
    // A camera that does not exist.
    let err = fails(&["stream", "--run", r, "--camera", "/dev/video-skelfuse-none"]);
    assert!(err.contains("/dev/video-skelfuse-none") && err.contains("no such camera"), "{err}");
    // A run on the Azure Kinect's 3D joints (the synthetic dataset's views).
    let data = s.dir.join("synth");
    let _ = std::fs::remove_dir_all(&data);
    ok(&["synth", "--out", data.to_str().unwrap(), "--persons", "4", "--clips-per-class", "2", "--seed", "5"]);
    let kinect = s.dir.join("run-kinect");
    let _ = std::fs::remove_dir_all(&kinect);
    let cfg = tiny_config(&s.dir, "body3d");
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", kinect.to_str().unwrap(), "--quiet"]);
    let err = fails(&["recognize", "--run", kinect.to_str().unwrap(), "--video", s.video.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(err.contains("body_3d") && err.contains("azure_kinect_32") && err.contains("cannot give"), "{err}");
    let err = fails(&["stream", "--run", kinect.to_str().unwrap(), "--video", s.video.to_str().unwrap()]);
    assert!(err.contains("azure_kinect_32"), "{err}");
    // Pose lines for a run that reads hands.
    let pose = s.dir.join("pose-only.jsonl");
    ok(&["pose", "--frames", s.video.to_str().unwrap(), "--out", pose.to_str().unwrap(), "--quiet"]);
    let err = fails(&["recognize", "--run", r, "--skeletons", pose.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(err.contains("pose-only.jsonl line 1") && err.contains("holistic"), "{err}");
    assert!(!out.exists() && !overlay.exists(), "nothing written");
    let partial: Vec<_> = std::fs::read_dir(&s.dir).unwrap().flatten().filter(|e| e.file_name().to_string_lossy().contains("partial")).collect();
    assert!(partial.is_empty(), "{partial:?}");
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

struct Server(std::process::Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The live view while `stream --video --realtime` plays: the frame, the skeleton drawn on it
/// and the top class, in headless Chromium; the predictions on stdout as `stream` prints them.
#[test]
fn the_live_view_of_a_playing_video_shows_the_frame_the_skeleton_and_the_class() {
    let Some(s) = setup() else { return };
    let Some(chromium) = common::chromium("the live camera view check") else { return };
    let addr = format!("127.0.0.1:{}", free_port());
    let (out, err) = (s.dir.join("live.out"), s.dir.join("live.err"));
    let child = bin()
        .args(["stream", "--run", s.bisindo_run.to_str().unwrap(), "--video", s.video.to_str().unwrap(), "--realtime", "--window", "16", "--stride", "8"])
        .args(["--http", &addr, "--http-linger", "120", "--segments"])
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .unwrap();
    let _server = Server(child);
    // The video lasts 2 s; wait for its end (the view lingers).
    let t0 = std::time::Instant::now();
    let said = loop {
        let said = std::fs::read_to_string(&err).unwrap();
        if said.contains("frames estimated") {
            break said;
        }
        assert!(t0.elapsed() < Duration::from_secs(90), "the video did not end: {said}");
        std::thread::sleep(Duration::from_millis(200));
    };
    // Frames estimation could not keep up with are dropped and counted: all 60 are accounted for.
    let counts: Vec<u64> = said.split("frames estimated, ").flat_map(|x| x.split(' ')).filter_map(|w| w.trim_end_matches(',').parse().ok()).collect();
    assert!(said.contains("pan.mp4: ") && counts.len() >= 2, "{said}");
    let (estimated, dropped) = (counts[counts.len() - 2], counts[counts.len() - 1]);
    assert_eq!(estimated + dropped, 60, "{said}");
    assert!(estimated >= 16, "at least one window estimated: {said}");
    let first: Value = serde_json::from_str(std::fs::read_to_string(&out).unwrap().lines().next().unwrap()).unwrap();
    for k in ["timestamp", "window", "top", "latency_ms", "dropped", "frames_dropped", "stages_ms"] {
        assert!(!first[k].is_null(), "{k} in {first}");
    }
    for stage in ["decode", "pose", "hands", "encode", "model"] {
        assert!(first["stages_ms"][stage].as_f64().is_some_and(|v| v >= 0.0), "{stage} in {first}");
    }
    // Nobody had the page open while the video played: no frame was drawn for it.
    assert!(first["stages_ms"]["view"].is_null(), "{first}");
    // With --segments, the video's end decides its open segment, up to its last estimated frame.
    let segments: Vec<Value> =
        std::fs::read_to_string(&out).unwrap().lines().map(|l| serde_json::from_str::<Value>(l).unwrap()).filter(|v| v.get("segment").is_some()).collect();
    let last = segments.last().unwrap_or_else(|| panic!("no segment line: {said}"));
    assert!(last["source"].as_str().unwrap().ends_with("pan.mp4") && last["segment"]["end_frame"].as_u64() == Some(estimated - 1), "{last}");
    assert_eq!(segments[0]["segment"]["start_frame"], 0);
    let classes: Vec<String> = serde_json::from_str::<Value>(&std::fs::read_to_string(s.bisindo_run.join("normalization.json")).unwrap()).unwrap()["classes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap().to_string())
        .collect();
    let dir = s.dir.join("live");
    std::fs::create_dir_all(&dir).unwrap();
    let url = format!("http://{addr}/?snapshot");
    let profile = dir.join("profile");
    let browse = |extra: &[&str]| common::browse(&chromium, &profile, &url, 5000, extra);
    let dom = browse(&["--dump-dom"]);
    let body = common::BodyTag::of(&dom);
    assert_eq!(body.attr("data-image-loaded"), "1", "the frame is shown: {body}");
    assert!(classes.contains(&body.attr("data-top-class")), "the top class: {body}");
    assert!(body.attr("data-joints-drawn").parse::<u32>().unwrap_or(0) > 0, "{body}");
    assert!(dom.contains("frames/s") && dom.contains("pose ") && dom.contains("hands "), "the frame rate and stage latencies");
    assert!(!body.attr("data-open-segment").is_empty(), "the segment timeline: {body}");
    assert_eq!(body.attr("data-state"), "ended", "the source's end is shown: {body}");
    // The page fits a 1280 x 800 window and a phone's 500 px without scrolling sideways, with
    // the frame, the bars and the statistics on screen.
    for size in ["1280,800", "500,900"] {
        let body = common::BodyTag::of(&browse(&[&format!("--window-size={size}"), "--dump-dom"]));
        assert_eq!(body.attr("data-fits"), "true", "at {size}: {body}");
        let on = body.attr("data-on-screen");
        for part in ["camera", "bars", "stats"] {
            assert!(on.split(' ').any(|p| p == part), "{part} on screen at {size}: {body}");
        }
    }
    let shot = dir.join("live.png");
    browse(&["--window-size=1300,800", &format!("--screenshot={}", shot.display())]);
    let png = image::open(&shot).unwrap().to_rgb8();
    // The photo: many colours, over an area the size of the frame (the page itself is white,
    // grey and two skeleton colours).
    let mut colours = std::collections::HashSet::new();
    for p in png.pixels() {
        colours.insert([p.0[0] / 8, p.0[1] / 8, p.0[2] / 8]);
    }
    assert!(colours.len() > 1000, "the screenshot shows no camera frame ({} colours)", colours.len());
    let cyan = png.pixels().filter(|p| p.0[0] < 90 && p.0[1] > 170 && p.0[2] > 200).count();
    assert!(cyan > 100, "no skeleton drawn on the frame ({cyan} pixels)");
}

/// `segment --video` estimates as `recognize --video` does and segments what it estimated:
/// the same frames and segments as `segment --skeletons` on the skeletons it saved.
#[test]
fn a_video_is_segmented_as_its_saved_skeletons_are() {
    let Some(s) = setup() else { return };
    let (v, r) = (s.video.to_str().unwrap(), s.bisindo_run.to_str().unwrap());
    let (a, b, saved) = (s.dir.join("seg-video"), s.dir.join("seg-saved"), s.dir.join("seg-video.jsonl"));
    for d in [&a, &b] {
        let _ = std::fs::remove_dir_all(d);
    }
    let opts = ["--window", "16", "--stride", "4", "--min-segment", "4"];
    let printed =
        ok(&[&["segment", "--run", r, "--video", v, "--save-skeletons", saved.to_str().unwrap(), "--out", a.to_str().unwrap(), "--quiet"][..], &opts].concat());
    assert!(printed.contains("no labels to score against"), "{printed}");
    assert_eq!(std::fs::read_to_string(&saved).unwrap().lines().count(), 60, "one skeleton line per frame");
    ok(&[&["segment", "--run", r, "--skeletons", saved.to_str().unwrap(), "--out", b.to_str().unwrap()][..], &opts].concat());
    let frames = |d: &Path, id: &str| std::fs::read_to_string(d.join(format!("{id}.frames.txt"))).unwrap();
    assert_eq!(frames(&a, "pan").lines().count(), 60);
    assert_eq!(frames(&a, "pan"), frames(&b, "seg-video"), "the video's frames against its saved skeletons'");
    let segs = |d: &Path| -> Vec<(String, u64, u64)> {
        lines(&std::fs::read_to_string(d.join("segments.jsonl")).unwrap())
            .iter()
            .map(|x| (x["class"].as_str().unwrap().to_string(), x["start_frame"].as_u64().unwrap(), x["end_frame"].as_u64().unwrap()))
            .collect()
    };
    assert_eq!(segs(&a), segs(&b));
    assert!(a.join("pan.png").is_file());
    // A missing video, and a labels file without an unlabelled input, are refused.
    let err = fails(&["segment", "--run", r, "--video", "/no/such.mp4", "--window", "16", "--out", s.dir.join("seg-none").to_str().unwrap()]);
    assert!(err.contains("no such video file"), "{err}");
    assert!(!s.dir.join("seg-none").exists());
}
