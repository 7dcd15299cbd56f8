//! Segmentation of continuous recordings as a user runs it: synth, training on windows of the
//! recordings, `eval` and `segment` offline and online, the files `segment` writes, and the
//! bad inputs it refuses without writing anything.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::{fails, ok, shared_data};

fn scratch() -> PathBuf {
    common::scratch("segment-test")
}

/// A small synthetic dataset with recordings and a run trained on their windows (2 epochs).
fn setup() -> &'static (PathBuf, PathBuf) {
    static S: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    S.get_or_init(|| {
        let d = scratch();
        let data = d.join("data");
        let run = d.join("run");
        let _ = std::fs::remove_dir_all(&data);
        let _ = std::fs::remove_dir_all(&run);
        ok(&["synth", "--out", data.to_str().unwrap(), "--persons", "6", "--clips-per-class", "1", "--seed", "4"]);
        let cfg = d.join("windows.toml");
        let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-windows.toml")).unwrap();
        let text = text.replace("epochs = 12", "epochs = 2").replace("device = \"auto\"", "device = \"cpu\"");
        assert!(text.contains("epochs = 2") && text.contains("windows = {"), "the config's spelling changed");
        std::fs::write(&cfg, text).unwrap();
        ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run.to_str().unwrap()]);
        (data, run)
    })
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

/// Copies a dataset directory (its files) to `to`.
fn copy_dataset(from: &Path, to: &Path) {
    let _ = std::fs::remove_dir_all(to);
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

#[test]
fn inspect_lists_the_recordings() {
    let (data, _) = setup();
    let s: Value = serde_json::from_str(&ok(&["inspect", data.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(s["recordings"]["count"], 12, "two recordings per person");
    assert_eq!(s["recordings"]["background"], "background");
    let text = ok(&["inspect", data.to_str().unwrap()]);
    assert!(text.contains("recordings: 12 ("), "{text}");
}

#[test]
fn a_window_run_is_segmented_offline_and_online_into_frames_segments_metrics_and_timelines() {
    let (data, run) = setup();
    let manifest = read_json(&data.join("manifest.json"));
    let mut classes: Vec<String> = manifest["classes"].as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    classes.push("background".into());
    let results = read_json(&run.join("results.json"));
    assert_eq!(results["classes"].as_array().unwrap().len(), classes.len(), "the background is the run's last class");
    // eval reads the run's windows, as training did.
    let e: Value = serde_json::from_str(&ok(&["eval", "--run", run.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(e["top1"], results["test"]["top1"]);

    let test: Vec<&Value> = manifest["recordings"].as_array().unwrap().iter().filter(|r| r["split"] == "test").collect();
    assert!(!test.is_empty());
    for online in [false, true] {
        let out = scratch().join(if online { "seg-online" } else { "seg-offline" });
        let _ = std::fs::remove_dir_all(&out);
        let mut args = vec!["segment", "--run", run.to_str().unwrap(), "--out", out.to_str().unwrap()];
        if online {
            args.push("--online");
        }
        let printed = ok(&args);
        assert!(printed.contains("MoF") && printed.contains("F1@25"), "{printed}");
        let m = read_json(&out.join("metrics.json"));
        for k in ["mof", "edit", "f1@10", "f1@25", "f1@50"] {
            let v = m[k].as_f64().unwrap_or_else(|| panic!("metrics.json lacks {k}: {m}"));
            assert!((0.0..=100.0).contains(&v), "{k} {v}");
        }
        assert_eq!(m["delay_mean_frames"].is_null(), !online, "{m}");
        // MoF as the frames files and the recordings' labels give it.
        let (mut right, mut frames) = (0usize, 0usize);
        for r in &test {
            let id = r["id"].as_str().unwrap();
            let truth: Vec<String> = r["labels"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|run| {
                    let name = run["label"].as_u64().map_or("background".to_string(), |c| classes[c as usize].clone());
                    std::iter::repeat_n(name, run["frames"].as_u64().unwrap() as usize)
                })
                .collect();
            let text = std::fs::read_to_string(out.join(format!("{id}.frames.txt"))).unwrap();
            let pred: Vec<&str> = text.lines().collect();
            assert_eq!(pred.len(), r["frames"].as_u64().unwrap() as usize, "one line per frame of {id}");
            assert!(pred.iter().all(|p| classes.iter().any(|c| c == p)), "{id}: class names only");
            right += truth.iter().zip(&pred).filter(|(t, p)| t == *p).count();
            frames += pred.len();
            assert!(m["recordings"][id]["mof"].is_number(), "{id} in metrics.json");
            let png = std::fs::read(out.join(format!("{id}.png"))).unwrap();
            assert_eq!(&png[1..4], b"PNG");
        }
        let mof = 100.0 * right as f64 / frames as f64;
        assert!((m["mof"].as_f64().unwrap() - mof).abs() < 1e-9, "metrics {} vs frames files {mof}", m["mof"]);
        // Chance is about 11 % (9 classes); two epochs learn far more than that.
        assert!(mof > 30.0, "MoF {mof}");
        // Segments tile each recording: 0-based, end inclusive, one after another.
        let text = std::fs::read_to_string(out.join("segments.jsonl")).unwrap();
        let segs: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        for r in &test {
            let id = r["id"].as_str().unwrap();
            let mine: Vec<&Value> = segs.iter().filter(|s| s["recording"] == id).collect();
            assert_eq!(mine[0]["start_frame"], 0);
            for w in mine.windows(2) {
                assert_eq!(w[1]["start_frame"].as_u64().unwrap(), w[0]["end_frame"].as_u64().unwrap() + 1);
                assert_ne!(w[0]["class"], w[1]["class"]);
            }
            assert_eq!(mine.last().unwrap()["end_frame"].as_u64().unwrap() + 1, r["frames"].as_u64().unwrap());
            assert!(mine.iter().all(|s| (0.0..=1.0).contains(&s["confidence"].as_f64().unwrap())));
        }
    }
    // The report shows both segmentations: the metrics table and every timeline.
    let report = scratch().join("report");
    let _ = std::fs::remove_dir_all(&report);
    let (off, on) = (scratch().join("seg-offline"), scratch().join("seg-online"));
    let runs = run.parent().unwrap();
    ok(&[
        "report",
        "--runs",
        runs.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
        "--segments",
        off.to_str().unwrap(),
        "--segments",
        on.to_str().unwrap(),
    ]);
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(html.contains("id=\"segmentation\"") && html.contains("online") && html.contains("offline"), "{html}");
    for k in 0..2 {
        for r in &test {
            let png = format!("segments-{k}-{}.png", r["id"].as_str().unwrap().replace('_', "-"));
            assert!(html.contains(&png), "{png} in the page");
            assert!(report.join(&png).is_file(), "{png}");
        }
    }
}

/// The window run exported as ONNX segments the recordings on ONNX Runtime and tract, and from
/// the deploy build (no libtorch), into the frames and metrics libtorch gives; the deploy build
/// refuses a run with a refinement stage it cannot run, unless told to leave it out.
#[test]
fn an_exported_window_run_segments_on_the_onnx_runtimes_as_on_libtorch() {
    if std::env::var_os("SKELFUSE_PYTHON").is_none() {
        skelfuse_core::testing::skip("exporting a run: SKELFUSE_PYTHON (the torch venv's Python) is not set; scripts/dev sets it");
        return;
    }
    let (data, trained) = setup();
    let run = scratch().join("run-onnx");
    copy_dataset(trained, &run);
    let r = run.to_str().unwrap();
    ok(&["export", "--run", r, "--format", "onnx"]);
    let test: Vec<String> = read_json(&data.join("manifest.json"))["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|x| x["split"] == "test")
        .map(|x| x["id"].as_str().unwrap().to_string())
        .collect();
    let deploy = common::deploy_bin();
    for online in [false, true] {
        let segment = |program: Option<&Path>, runtime: &str| -> (Value, Vec<String>) {
            let out = scratch().join(format!("seg-{runtime}-{online}-{}", program.is_some()));
            let _ = std::fs::remove_dir_all(&out);
            let mut a = vec!["segment", "--run", r, "--out", out.to_str().unwrap(), "--model-runtime", runtime];
            if online {
                a.push("--online");
            }
            match program {
                Some(p) => common::ok_with(p, &a),
                None => ok(&a),
            };
            let frames = test.iter().map(|id| std::fs::read_to_string(out.join(format!("{id}.frames.txt"))).unwrap()).collect();
            (read_json(&out.join("metrics.json")), frames)
        };
        let (torch, torch_frames) = segment(None, "torch");
        let mut others = vec![("ort", segment(None, "ort")), ("tract", segment(None, "tract"))];
        if let Some(d) = &deploy {
            others.push(("the deploy build", segment(Some(d), "auto")));
        }
        for (name, (m, frames)) in others {
            assert!(frames == torch_frames, "{name} (online {online}): other frame labels than libtorch");
            for k in ["mof", "edit", "f1@10", "f1@25", "f1@50"] {
                assert_eq!(m[k], torch[k], "{name} (online {online}): {k}");
            }
        }
    }
    if let Some(d) = &deploy {
        std::fs::write(run.join("refine.json"), "{}").unwrap();
        let out = scratch().join("seg-deploy-refined");
        let _ = std::fs::remove_dir_all(&out);
        let o = std::process::Command::new(d).args(["segment", "--run", r, "--out", out.to_str().unwrap()]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("refinement stage") && err.contains("--no-refine") && !out.exists(), "{err}");
        common::ok_with(d, &["segment", "--run", r, "--out", out.to_str().unwrap(), "--no-refine"]);
    }
}

#[test]
fn segment_refuses_bad_input_and_writes_nothing() {
    let (data, run) = setup();
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    let out = scratch().join("seg-refused");
    let _ = std::fs::remove_dir_all(&out);
    let o = out.to_str().unwrap();

    // A dataset without recordings (as an older version wrote it).
    let clips_only = scratch().join("clips-only");
    copy_dataset(data, &clips_only);
    let mpath = clips_only.join("manifest.json");
    let mut m = read_json(&mpath);
    let shard = m["recording_shards"][0]["file"].as_str().unwrap().to_string();
    m.as_object_mut().unwrap().remove("recordings");
    m.as_object_mut().unwrap().remove("recording_shards");
    std::fs::remove_file(clips_only.join(shard)).unwrap();
    std::fs::write(&mpath, serde_json::to_string(&m).unwrap()).unwrap();
    let err = fails(&["segment", "--run", r, "--data", clips_only.to_str().unwrap(), "--out", o]);
    assert!(err.contains("no continuous recordings") && err.contains(clips_only.to_str().unwrap()), "{err}");

    // A split without recordings.
    let err = fails(&["segment", "--run", r, "--data", d, "--split", "nope", "--out", o]);
    assert!(err.contains("no recording in split \"nope\"") && err.contains("test"), "{err}");

    // A class the run does not know.
    let renamed = scratch().join("renamed-class");
    copy_dataset(data, &renamed);
    let mpath = renamed.join("manifest.json");
    let mut m = read_json(&mpath);
    m["classes"][0] = "unscrew".into();
    std::fs::write(&mpath, serde_json::to_string(&m).unwrap()).unwrap();
    let err = fails(&["segment", "--run", r, "--data", renamed.to_str().unwrap(), "--out", o]);
    assert!(err.contains("\"unscrew\" is not one of the run's classes") && err.contains("frame"), "{err}");

    // A run trained on clips does not know its window.
    let clip_run = scratch().join("clip-run");
    let _ = std::fs::remove_dir_all(&clip_run);
    std::fs::create_dir_all(&clip_run).unwrap();
    for e in std::fs::read_dir(run).unwrap() {
        let e = e.unwrap();
        if e.path().is_file() {
            std::fs::copy(e.path(), clip_run.join(e.file_name())).unwrap();
        }
    }
    let cpath = clip_run.join("config.toml");
    let text = std::fs::read_to_string(&cpath).unwrap();
    let kept: Vec<&str> =
        text.lines().filter(|l| !l.starts_with("[data.windows]") && !l.starts_with("length") && !l.starts_with("stride") && !l.starts_with("label")).collect();
    std::fs::write(&cpath, kept.join("\n")).unwrap();
    let err = fails(&["segment", "--run", clip_run.to_str().unwrap(), "--data", d, "--out", o]);
    assert!(err.contains("trained on clips") && err.contains("--window"), "{err}");
    assert!(!out.exists(), "a refused segmentation writes nothing");

    // An earlier segmentation is replaced only with --force.
    ok(&["segment", "--run", r, "--out", o, "--min-segment", "0"]);
    let err = fails(&["segment", "--run", r, "--out", o]);
    assert!(err.contains("already holds a segmentation") && err.contains("--force"), "{err}");
    ok(&["segment", "--run", r, "--out", o, "--force", "--window", "48", "--stride", "16"]);
    assert_eq!(read_json(&out.join("metrics.json"))["settings"]["stride"], 16);
}

/// HA4M's upper-body export: Azure Kinect Body Tracking joints 0-17 and 26-30 (the data README).
const HA4M_LAYOUT: &str = "name = \"ha4m_upper_23\"\n\
joints = [\"pelvis\", \"spine_navel\", \"spine_chest\", \"neck\", \"clavicle_left\", \"shoulder_left\", \"elbow_left\", \"wrist_left\", \"hand_left\", \"handtip_left\", \"thumb_left\", \"clavicle_right\", \"shoulder_right\", \"elbow_right\", \"wrist_right\", \"hand_right\", \"handtip_right\", \"thumb_right\", \"head\", \"nose\", \"eye_left\", \"ear_left\", \"eye_right\"]\n\
parents = [\"\", \"pelvis\", \"spine_navel\", \"spine_chest\", \"spine_chest\", \"clavicle_left\", \"shoulder_left\", \"elbow_left\", \"wrist_left\", \"hand_left\", \"wrist_left\", \"spine_chest\", \"clavicle_right\", \"shoulder_right\", \"elbow_right\", \"wrist_right\", \"hand_right\", \"wrist_right\", \"neck\", \"head\", \"head\", \"head\", \"head\"]\n\
wrists = { left = \"wrist_left\", right = \"wrist_right\" }\n";

#[test]
fn ha4m_recordings_import_whole_with_every_frame_label_train_on_windows_and_segment() {
    let Some(shared) = shared_data() else { return };
    let ha4m = shared.join("ha4m_demo");
    let d = scratch().join("ha4m");
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let layout = d.join("ha4m_upper_23.toml");
    std::fs::write(&layout, HA4M_LAYOUT).unwrap();
    let data = d.join("data");
    let (input, labels) = (ha4m.join("UpSkel"), ha4m.join("GroundTruth"));
    let args = ["import", "arrays", "--input", input.to_str().unwrap(), "--labels", labels.to_str().unwrap(), "--layout", layout.to_str().unwrap()];
    ok(&[&args[..], &["--array-axes", "cj,t", "--unit", "mm", "--background", "0", "--out", data.to_str().unwrap()]].concat());
    let m = read_json(&data.join("manifest.json"));
    assert_eq!(m["background"], "0");
    let classes: Vec<&str> = m["classes"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
    let recs = m["recordings"].as_array().unwrap();
    assert_eq!(recs.len(), 3);
    for r in recs {
        // Every frame's label is the ground truth file's line.
        let id = r["id"].as_str().unwrap();
        let truth = std::fs::read_to_string(labels.join(format!("{id}.txt"))).unwrap();
        let truth: Vec<&str> = truth.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
        let mine: Vec<&str> = r["labels"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|run| std::iter::repeat_n(run["label"].as_u64().map_or("0", |c| classes[c as usize]), run["frames"].as_u64().unwrap() as usize))
            .collect();
        assert_eq!(mine, truth, "{id}");
    }
    let cfg = d.join("windows.toml");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-windows-body.toml")).unwrap();
    let text = text.replace("select = \"body2d\"", "select = \"body3d\"").replace("epochs = 12", "epochs = 6").replace("device = \"auto\"", "device = \"cpu\"");
    std::fs::write(&cfg, text).unwrap();
    let run = d.join("run");
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
    let out = d.join("seg");
    ok(&["segment", "--run", run.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let metrics = read_json(&out.join("metrics.json"));
    // Chance is under 10 % (12 actions and the background); one training recording does far better.
    let mof = metrics["mof"].as_f64().unwrap();
    assert!(mof > 30.0, "HA4M MoF {mof}");
    assert_eq!(metrics["settings"]["background"], "0");
}

/// One frame of `skelfuse pose` output: a standing person whose right arm waves in `wave`, and
/// whose left arm is raised in `raise` (pixels of a 640 x 480 frame, world in metres).
fn pose_line(t: usize, label: &str, k: u64) -> String {
    let n = |i: u64| skelfuse_core::testing::noise(0x5E61, k * 1000 + i) as f32;
    let mut lm: Vec<[f32; 5]> = (0..33)
        .map(|j| {
            let (x, y) = (300.0 + 4.0 * (j % 7) as f32, 120.0 + 9.0 * j as f32);
            [x + n(2 * j as u64), y + n(2 * j as u64 + 1), 0.0, 0.99, 0.99]
        })
        .collect();
    let phase = t as f32 * 2.0 * std::f32::consts::PI / 12.0;
    match label {
        "wave" => {
            for j in [14, 16, 18, 20, 22] {
                lm[j][1] -= 80.0 + 40.0 * phase.sin();
            }
        }
        "raise" => {
            for j in [13, 15, 17, 19, 21] {
                lm[j][1] -= 120.0;
            }
        }
        _ => {}
    }
    let world: Vec<[f32; 3]> = lm.iter().map(|p| [(p[0] - 320.0) / 400.0, (p[1] - 300.0) / 400.0, 0.0]).collect();
    serde_json::json!({"frame": format!("frame_{t:06}.png"), "width": 640, "height": 480, "pose": {"score": 0.99, "landmarks": lm, "world": world}}).to_string()
}

#[test]
fn unlabelled_skeleton_lines_are_segmented_and_scored_with_a_labels_file() {
    let d = scratch().join("pose-lines");
    let _ = std::fs::remove_dir_all(&d);
    let rec = d.join("recordings");
    std::fs::create_dir_all(&rec).unwrap();
    // Four recordings: background, wave, background, raise, background, in varying lengths.
    for r in 0..4u64 {
        let mut lines = String::new();
        let mut labels = String::new();
        let mut t = 0;
        for (label, len) in [("bg", 20 + 3 * r as usize), ("wave", 50), ("bg", 25), ("raise", 45 + 5 * r as usize), ("bg", 20)] {
            for _ in 0..len {
                lines += &pose_line(t, label, r * 10_000 + t as u64);
                lines.push('\n');
                labels += label;
                labels.push('\n');
                t += 1;
            }
        }
        std::fs::write(rec.join(format!("take{r}.jsonl")), lines).unwrap();
        std::fs::write(rec.join(format!("take{r}.txt")), labels).unwrap();
    }
    let data = d.join("data");
    ok(&["import", "pose", "--input", rec.to_str().unwrap(), "--background", "bg", "--out", data.to_str().unwrap()]);
    let cfg = d.join("windows.toml");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-windows-body.toml")).unwrap();
    let text = text
        .replace("windows = { length = 48, stride = 8, label = \"last\" }", "windows = { length = 16, stride = 2, label = \"centre\" }")
        .replace("epochs = 12", "epochs = 4")
        .replace("batch_size = 32", "batch_size = 16")
        .replace("device = \"auto\"", "device = \"cpu\"");
    assert!(text.contains("length = 16"), "the config's spelling changed");
    std::fs::write(&cfg, text).unwrap();
    let run = d.join("run");
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
    let (r, lines, labels) = (run.to_str().unwrap(), rec.join("take3.jsonl"), rec.join("take3.txt"));
    let frames = std::fs::read_to_string(&labels).unwrap().lines().count();

    // Without labels: frames, segments and a timeline, no scores.
    let out = d.join("seg-unlabelled");
    let printed = ok(&["segment", "--run", r, "--skeletons", lines.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(printed.contains("no labels to score against"), "{printed}");
    assert_eq!(std::fs::read_to_string(out.join("take3.frames.txt")).unwrap().lines().count(), frames);
    assert!(out.join("take3.png").is_file() && out.join("segments.jsonl").is_file());
    assert!(read_json(&out.join("metrics.json"))["mof"].is_null());

    // With them: scored as a dataset's recording is; the two actions are told apart.
    let out = d.join("seg-labelled");
    ok(&["segment", "--run", r, "--skeletons", lines.to_str().unwrap(), "--labels", labels.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let m = read_json(&out.join("metrics.json"));
    assert!(m["mof"].as_f64().unwrap() > 60.0, "{m}");
    assert!(m["class_f1@25"]["wave"].as_f64().unwrap() > 0.0 && m["class_f1@25"]["raise"].as_f64().unwrap() > 0.0, "{m}");

    // `recognize --segments` decides, as the frames come, the segments `segment --online` finds.
    let out = d.join("seg-online");
    ok(&["segment", "--run", r, "--skeletons", lines.to_str().unwrap(), "--online", "--out", out.to_str().unwrap()]);
    let offline_text = std::fs::read_to_string(out.join("segments.jsonl")).unwrap();
    let want: Vec<(String, u64, u64)> = offline_text
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l).unwrap();
            (v["class"].as_str().unwrap().to_string(), v["start_frame"].as_u64().unwrap(), v["end_frame"].as_u64().unwrap())
        })
        .collect();
    let printed = ok(&["recognize", "--run", r, "--skeletons", lines.to_str().unwrap(), "--window", "16", "--stride", "2", "--segments", "--quiet"]);
    let mut got = Vec::new();
    let mut last_window = 0;
    for l in printed.lines() {
        let v: Value = serde_json::from_str(l).unwrap();
        match v.get("segment") {
            Some(s) => {
                let decided = s["decided_frame"].as_u64().unwrap();
                assert!(
                    decided <= last_window.max(s["end_frame"].as_u64().unwrap()),
                    "decided at frame {decided}, after the window of frame {last_window}: {l}"
                );
                got.push((s["class"].as_str().unwrap().to_string(), s["start_frame"].as_u64().unwrap(), s["end_frame"].as_u64().unwrap()));
            }
            None => last_window = v["last_frame"].as_u64().unwrap(),
        }
    }
    assert_eq!(got, want, "recognize --segments against segment --online");
    assert!(got.len() >= 3, "{got:?}");

    // A labels file of the wrong length, or with a class the run lacks, names the file and writes nothing.
    let bad = d.join("bad.txt");
    std::fs::write(&bad, "bg\n".repeat(frames - 1)).unwrap();
    let none = d.join("seg-none");
    let err = fails(&["segment", "--run", r, "--skeletons", lines.to_str().unwrap(), "--labels", bad.to_str().unwrap(), "--out", none.to_str().unwrap()]);
    assert!(err.contains("bad.txt") && err.contains(&format!("{} labels for {frames} frames", frames - 1)), "{err}");
    std::fs::write(&bad, format!("{}jump\n", "bg\n".repeat(frames - 1))).unwrap();
    let err = fails(&["segment", "--run", r, "--skeletons", lines.to_str().unwrap(), "--labels", bad.to_str().unwrap(), "--out", none.to_str().unwrap()]);
    assert!(err.contains(&format!("bad.txt line {frames}")) && err.contains("\"jump\""), "{err}");
    assert!(!none.exists());
    // The synthetic run's Azure Kinect views cannot come from pose lines.
    let (_, synth_run) = setup();
    let err = fails(&["segment", "--run", synth_run.to_str().unwrap(), "--skeletons", lines.to_str().unwrap(), "--out", none.to_str().unwrap()]);
    assert!(err.contains("cannot read") && err.contains("take3.jsonl"), "{err}");
}

/// The segments of `segment --online` on one recording, as (class, start, end).
fn online_segments(path: &Path, recording: &str) -> Vec<(String, u64, u64)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v["recording"] == recording)
        .map(|v| (v["class"].as_str().unwrap().to_string(), v["start_frame"].as_u64().unwrap(), v["end_frame"].as_u64().unwrap()))
        .collect()
}

/// Runs `stream` with `args` on `input` (stdin); its stdout.
fn stream_stdin(args: &[&str], input: &str) -> String {
    use std::io::Write;
    let mut child = common::bin().arg("stream").args(args).stdin(std::process::Stdio::piped()).stdout(std::process::Stdio::piped()).spawn().unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let input = input.to_string();
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()).unwrap());
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap();
    assert!(out.status.success(), "stream {args:?} failed");
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn stream_segments_a_replayed_recording_as_segment_online_does_and_shows_them_live() {
    let (data, run) = setup();
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    let out = scratch().join("stream-online");
    let _ = std::fs::remove_dir_all(&out);
    ok(&["segment", "--run", r, "--data", d, "--online", "--window", "48", "--stride", "8", "--out", out.to_str().unwrap()]);
    let first: Value = serde_json::from_str(std::fs::read_to_string(out.join("segments.jsonl")).unwrap().lines().next().unwrap()).unwrap();
    let id = first["recording"].as_str().unwrap();
    let want = online_segments(&out.join("segments.jsonl"), id);
    assert!(want.len() >= 3, "{want:?}");

    let frames = ok(&["replay", "--data", d, "--recording", id, "--run", r, "--fps", "0"]);
    let printed = stream_stdin(&["--run", r, "--window", "48", "--stride", "8", "--segments", "--no-drop"], &frames);
    let (mut got, mut windows) = (Vec::new(), 0);
    for l in printed.lines() {
        let v: Value = serde_json::from_str(l).unwrap();
        match v.get("segment") {
            Some(s) => {
                assert_eq!(v["source"], "stdin", "{l}");
                got.push((s["class"].as_str().unwrap().to_string(), s["start_frame"].as_u64().unwrap(), s["end_frame"].as_u64().unwrap()));
            }
            None => windows += 1,
        }
    }
    assert_eq!(got, want, "stream --segments against segment --online on {id}");
    assert_eq!(windows, (frames.lines().count() - 48) / 8 + 1, "every window predicted");
    let err = fails(&["replay", "--data", d, "--recording", "no-such", "--fps", "0"]);
    assert!(err.contains("no recording \"no-such\"") && err.contains("#0 to #"), "{err}");

    // The live page draws the decided segments and the open one as a timeline.
    let Some(chromium) = common::chromium("the live segment timeline") else { return };
    let addr = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("127.0.0.1:{}", l.local_addr().unwrap().port())
    };
    let mut child = common::bin()
        .args(["stream", "--run", r, "--window", "48", "--stride", "8", "--segments", "--no-drop", "--http", &addr, "--http-linger", "60"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        child.stdin.take().unwrap().write_all(frames.as_bytes()).unwrap();
    }
    // The last window's line is printed once every window has been published.
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(child.stdout.take().unwrap()));
    let mut seen = 0;
    while seen < windows {
        let l = lines.next().expect("stream ended early").unwrap();
        seen += usize::from(!l.contains("\"segment\""));
    }
    let dir = scratch().join("stream-live");
    let dom = common::browse(&chromium, &dir.join("profile"), &format!("http://{addr}/?snapshot"), 5000, &["--dump-dom"]);
    let _ = child.kill();
    let _ = child.wait();
    std::fs::write(dir.join("page.html"), &dom).unwrap();
    let body = common::BodyTag::of(&dom);
    let decided: usize = body.attr("data-segments").parse().unwrap_or(0);
    assert!(decided >= want.len().min(16) - 1, "{decided} segments on the page, {} decided: {body}", want.len());
    assert!(!body.attr("data-open-segment").is_empty(), "no open segment on the page: {body}");
    // Each block's title: "CLASS: frames START-END", the open one's with " (open)".
    let blocks = dom.match_indices(": frames ").filter(|(i, m)| dom[i + m.len()..].starts_with(|c: char| c.is_ascii_digit())).count();
    assert!(blocks == decided + 1 && dom.contains(" (open)\""), "{blocks} timeline blocks for {decided} decided segments and the open one");
}

#[test]
fn a_refinement_stage_is_trained_into_the_run_and_refines_offline_segmentation() {
    let (data, run) = setup();
    // A copy of the run, so that the other tests segment without the stage.
    let r = scratch().join("run-refined");
    copy_dataset(run, &r);
    let (d, rs) = (data.to_str().unwrap(), r.to_str().unwrap());
    let printed = ok(&["refine", "--run", rs, "--epochs", "3", "--stages", "1", "--layers", "4", "--channels", "16", "--quiet"]);
    assert!(printed.contains("trained on 8 recording(s)"), "the train and val persons' recordings: {printed}");
    let info = read_json(&r.join("refine.json"));
    assert_eq!(info["losses"].as_array().unwrap().len(), 3);
    assert_eq!(info["classes"], read_json(&r.join("normalization.json"))["classes"]);
    assert!(r.join("refine.safetensors").is_file());

    let seg = |extra: &[&str], name: &str| -> (Value, String) {
        let out = scratch().join(name);
        let _ = std::fs::remove_dir_all(&out);
        ok(&[&["segment", "--run", rs, "--data", d, "--out", out.to_str().unwrap()][..], extra].concat());
        let frames: String = std::fs::read_dir(&out)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().ends_with(".frames.txt"))
            .map(|e| std::fs::read_to_string(e.path()).unwrap())
            .collect();
        (read_json(&out.join("metrics.json")), frames)
    };
    let (refined, refined_frames) = seg(&[], "seg-refined");
    let (plain, plain_frames) = seg(&["--no-refine"], "seg-unrefined");
    assert_eq!((refined["settings"]["refined"].as_bool(), plain["settings"]["refined"].as_bool()), (Some(true), Some(false)));
    assert_ne!(refined_frames, plain_frames, "the stage changes the labels");
    // Without the stage, the copy segments as the run it was copied from.
    let out = scratch().join("seg-original");
    let _ = std::fs::remove_dir_all(&out);
    ok(&["segment", "--run", run.to_str().unwrap(), "--data", d, "--out", out.to_str().unwrap()]);
    assert_eq!(read_json(&out.join("metrics.json"))["mof"], plain["mof"]);
    // Online, the stage (which looks ahead) is left out, and said so.
    let out = scratch().join("seg-refined-online");
    let _ = std::fs::remove_dir_all(&out);
    let o = common::run(&["segment", "--run", rs, "--data", d, "--online", "--out", out.to_str().unwrap()]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--online segments without it"));
    assert_eq!(read_json(&out.join("metrics.json"))["settings"]["refined"], false);
    // A clip-trained run, and splits without recordings, are refused; the stage is kept.
    let err = fails(&["refine", "--run", rs, "--splits", "nosuch", "--epochs", "1"]);
    assert!(err.contains("no recording in the splits nosuch"), "{err}");
    assert_eq!(read_json(&r.join("refine.json"))["losses"].as_array().unwrap().len(), 3);
}
