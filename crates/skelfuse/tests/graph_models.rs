//! Graph runs as a user trains them (`[model] arch = "stgcn++"` on the graph encodings, resumed
//! after SIGKILL, eval, predict, stream, segment, sweeps mixing graph and image models), and `skelfuse forward` with the
//! graph models: MMAction2 state dicts made at test time by
//! skelfuse-nn's `tests/fixtures/make_gcn_reference.py` (MMAction2 1.2's STGCN and STGCN++ with
//! randomized weights) run on their inputs, on a body layout and on a body with both hands in
//! one graph, and give MMAction2's logits within 1e-4; what a graph model cannot take is
//! refused with what it needs.

mod common;

use common::{fails, ok, run, scratch, with_stdin};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tch::Tensor;

/// The reference files of `cases` in a scratch folder (None where SKELFUSE_PYTHON is unset or
/// has no mmaction2, outside CI).
fn references(cases: &[&str]) -> Option<PathBuf> {
    let py = skelfuse_core::testing::python_with("mmaction", "scripts/torch-env.sh installs mmaction2")?;
    let dir = scratch("graph-forward");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../skelfuse-nn/tests/fixtures/make_gcn_reference.py");
    let run = std::process::Command::new(&py).arg(&script).arg(&dir).args(cases).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    Some(dir)
}

fn read(path: &Path) -> BTreeMap<String, Tensor> {
    Tensor::read_safetensors(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).into_iter().collect()
}

#[test]
fn forward_runs_mmaction2_graph_models_on_a_body_and_on_a_body_with_both_hands() {
    let Some(dir) = references(&["stgcn_coco", "stgcnpp_fused"]) else { return };
    let p = |f: String| dir.join(f).to_str().unwrap().to_string();
    for (case, arch, layout) in [
        ("stgcn_coco", "stgcn", &["--layout", "coco_17"][..]),
        ("stgcnpp_fused", "stgcn++", &["--layout", "mediapipe_pose_33", "--hands", "mediapipe_hand_21"][..]),
    ] {
        let (w, io, out) = (p(format!("{case}.weights.safetensors")), p(format!("{case}.io.safetensors")), p(format!("{case}.out.safetensors")));
        let mut args = vec!["forward", "--arch", arch, "--weights", &w, "--input", &io, "--output", &out];
        args.extend_from_slice(layout);
        let said = ok(&args);
        assert!(said.contains("logits [") && said.contains(arch), "{said}");
        let (got, want) = (read(Path::new(&out)), read(Path::new(&io)));
        let d = (&got["logits"] - &want["logits"]).abs().max().double_value(&[]);
        assert!(d <= 1e-4, "{case}: max abs diff {d}");
        // The wrong graph for the state dict: its data batch norm has another size.
        if case == "stgcn_coco" {
            let err = fails(&["forward", "--arch", arch, "--weights", &w, "--input", &io, "--output", &out, "--layout", "ntu_25"]);
            assert!(err.contains(&w) && err.contains("backbone.") && err.contains("the model needs"), "{err}");
            let err = fails(&["forward", "--arch", "stgcn++", "--weights", &w, "--input", &io, "--output", &out, "--layout", "coco_17"]);
            assert!(err.contains(&w) && err.contains("missing"), "{err}");
        }
    }
}

#[test]
fn a_graph_model_without_a_layout_or_an_image_model_with_one_is_refused() {
    let dir = scratch("graph-forward-refusals");
    let x = dir.join("x.safetensors");
    Tensor::write_safetensors(&[("input", &Tensor::zeros([1, 2, 16, 17, 3], (tch::Kind::Float, tch::Device::Cpu)))], &x).unwrap();
    let x = x.to_str().unwrap();
    let out = dir.join("out.safetensors");
    let out = out.to_str().unwrap();
    let err = fails(&["forward", "--arch", "aagcn", "--weights", "w.safetensors", "--input", x, "--output", out]);
    assert!(err.contains("aagcn needs --layout"), "{err}");
    let err = fails(&["forward", "--arch", "resnet18", "--weights", "w.safetensors", "--input", x, "--output", out, "--layout", "coco_17"]);
    assert!(err.contains("for the graph models"), "{err}");
    let err = fails(&[
        "forward",
        "--arch",
        "stgcn",
        "--weights",
        "w.safetensors",
        "--input",
        x,
        "--output",
        out,
        "--layout",
        "mediapipe_hand_21",
        "--hands",
        "mediapipe_hand_21",
    ]);
    assert!(err.contains("not a body layout"), "{err}");
    let err = fails(&["forward", "--arch", "gcn", "--weights", "w", "--input", x, "--output", out]);
    assert!(err.contains("stgcn++"), "{err}");
}

/// A small synthetic dataset and a config training `arch` on `fusion` (8 frames).
fn graph_setup(name: &str, arch: &str, fusion: &str) -> (PathBuf, PathBuf, PathBuf) {
    let d = scratch(name);
    let data = d.join("data");
    ok(&["synth", "--out", data.to_str().unwrap(), "--persons", "6", "--clips-per-class", "4", "--seed", "3"]);
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml")).unwrap();
    let text = text
        .replace("fusion = \"stacked-s4\"", &format!("fusion = \"{fusion}\""))
        .replace("arch = \"resnet18\"", &format!("arch = \"{arch}\""))
        .replace("size = 64", "size = 8")
        .replace("range = \"byte\"", "range = \"unit\"")
        .replace("epochs = 24", "epochs = 6")
        .replace("batch_size = 16", "batch_size = 8")
        .replace("max_lr = 0.001", "max_lr = 0.005")
        .replace("device = \"auto\"", "device = \"cpu\"");
    let cfg = d.join(format!("{name}.toml"));
    std::fs::write(&cfg, text).unwrap();
    (d, data, cfg)
}

fn json(text: &str) -> Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

/// ST-GCN++ on the body and both hands in one graph, with MMAction2's preprocessing (frames
/// drawn anew each epoch by UniformSampleFrames, PreNormalize3D), trains as an image run does:
/// it learns, a copy killed with SIGKILL after its first epoch resumes to the same results (the
/// same draws), `eval` reproduces its test metrics (the fixed draw), `predict`, `stream` and
/// `segment` read the run (the default preprocessing's ONNX export is in `export_onnx.rs`).
#[test]
fn a_graph_run_on_the_fused_graph_trains_evaluates_predicts_and_streams() {
    let (d, data, cfg) = graph_setup("graph-train", "stgcn++", "graph-fused");
    let text = std::fs::read_to_string(&cfg).unwrap().replace("[encoding]\n", "[encoding]\nsample = \"uniform\"\nnormalize = \"pre-normalize\"\n");
    std::fs::write(&cfg, text).unwrap();
    let out = d.join("run");
    let (data, out_s) = (data.to_str().unwrap(), out.to_str().unwrap());
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data, "--out", out_s, "--quiet"]);
    let r = json(&std::fs::read_to_string(out.join("results.json")).unwrap());
    assert_eq!(r["status"], "ok", "{r}");
    let macc = r["test"]["macc"].as_f64().unwrap();
    assert!(macc > 2.0 / 8.0, "test mAcc {macc} should be well above chance (0.125)");
    let norm = json(&std::fs::read_to_string(out.join("normalization.json")).unwrap());
    assert_eq!(
        (&norm["encode"]["fusion"], &norm["encode"]["sample"], &norm["encode"]["normalize"]),
        (&json!("graph-fused"), &json!("uniform"), &json!("pre-normalize"))
    );
    let cut = d.join("run-cut");
    common::killed_after_first_epoch(&["train", "--config", cfg.to_str().unwrap(), "--data", data, "--out", cut.to_str().unwrap(), "--quiet"], &cut);
    ok(&["train", "--resume", cut.to_str().unwrap(), "--quiet"]);
    let resumed = json(&std::fs::read_to_string(cut.join("results.json")).unwrap());
    assert_eq!((&resumed["test"], &resumed["best_epoch"]), (&r["test"], &r["best_epoch"]));
    let e = json(&ok(&["eval", "--run", out_s, "--json"]));
    assert_eq!((&e["macc"], &e["top1"], &e["confusion"]), (&r["test"]["macc"], &r["test"]["top1"], &r["test"]["confusion"]));
    let p = json(&ok(&["predict", "--run", out_s, "--data", data, "--clip", "#0", "--top", "2", "--json"]));
    assert_eq!(p["top"].as_array().unwrap().len(), 2, "{p}");
    // Streamed: windows of a replayed clip, classified by the graph model.
    let frames = ok(&["replay", "--data", data, "--clip", "#2", "--run", out_s, "--fps", "0"]);
    let o = with_stdin(&["stream", "--run", out_s, "--window", "12", "--stride", "4", "--no-drop"], &frames);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let preds: Vec<Value> = String::from_utf8_lossy(&o.stdout).lines().map(json).collect();
    assert_eq!(preds.len(), (frames.lines().count() - 12) / 4 + 1);
    assert!(preds.iter().all(|p| p["top"][0]["probability"].as_f64().is_some_and(|v| v > 0.0)), "{:?}", preds.first());
    // Segmented: the test split's continuous recordings labelled frame by frame and scored.
    let seg = d.join("segment");
    ok(&["segment", "--run", out_s, "--data", data, "--out", seg.to_str().unwrap(), "--window", "24", "--stride", "12"]);
    let m = json(&std::fs::read_to_string(seg.join("metrics.json")).unwrap());
    let mof = m["mof"].as_f64().unwrap_or_else(|| panic!("no MoF: {m}"));
    assert!(mof > 0.0 && mof <= 100.0, "{m}");
    let labelled: usize = std::fs::read_dir(&seg)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".frames.txt"))
        .map(|p| std::fs::read_to_string(p).unwrap().lines().count())
        .sum();
    assert_eq!(Some(labelled as u64), m["frames"].as_u64(), "every frame of the recordings labelled");
}

/// What a graph config cannot be is refused before anything is written: an image fusion for a
/// graph model, a graph encoding for an image model, a graph-fused run on views without hands,
/// MMAction2's frame sampling on an image encoding.
#[test]
fn graph_configs_that_do_not_fit_are_refused() {
    for (arch, fusion, edit, says) in [
        ("stgcn++", "stacked-s4", None, "reads the graph encodings"),
        ("resnet18", "graph-body", None, "is a graph encoding"),
        ("aagcn", "graph-fused", Some(("[data]\n", "select = \"body3d\"\n")), "encodes hands"),
        ("resnet18", "stacked-s4", Some(("[encoding]\n", "sample = \"uniform\"\n")), "options of the graph encodings"),
    ] {
        let (d, data, cfg) = graph_setup(&format!("graph-refuse-{arch}-{fusion}"), arch, fusion);
        if let Some((section, line)) = edit {
            let text = std::fs::read_to_string(&cfg).unwrap().replace(section, &format!("{section}{line}"));
            std::fs::write(&cfg, text).unwrap();
        }
        let out = d.join("run");
        let o = run(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says), "{arch} {fusion}: {err}");
        assert!(!out.join("state.json").exists(), "{arch} {fusion}: nothing is written");
    }
}

/// A sweep of image and graph models pairs each with its own encodings (and the graph
/// encodings with the sweep's frames), and `report` puts both families in one table.
#[test]
fn a_sweep_of_image_and_graph_models_pairs_each_with_its_encodings_and_reports_both() {
    let (d, data, cfg) = graph_setup("graph-sweep", "resnet18", "body");
    let text = std::fs::read_to_string(&cfg).unwrap().replace("size = 8", "size = 32");
    std::fs::write(&cfg, text).unwrap();
    let sweep = d.join("sweep.toml");
    std::fs::write(
        &sweep,
        format!(
            "name = \"mix\"\nbase = \"{}\"\nepochs = 1\nmodels = [\"resnet18\", \"stgcn\"]\nfusions = [\"body\", \"graph-body\", \"graph-fused\"]\nframes = 12\nsample = \"uniform\"\nmax_lrs = [0.002]\nseeds = [0]\n",
            cfg.file_name().unwrap().to_str().unwrap()
        ),
    )
    .unwrap();
    let out = d.join("out");
    let said = ok(&["sweep", "--config", sweep.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let runs = out.join("runs");
    let mut ids: Vec<String> = std::fs::read_dir(&runs)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("results.json").exists())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    ids.sort();
    assert_eq!(ids, ["resnet18_body_lr0.002_s0", "stgcn_graph-body_lr0.002_s0", "stgcn_graph-fused_lr0.002_s0"], "{said}");
    let graph_cfg = std::fs::read_to_string(runs.join("stgcn_graph-body_lr0.002_s0/config.toml")).unwrap();
    assert!(graph_cfg.contains("size = 12") && graph_cfg.contains("sample = \"uniform\""), "{graph_cfg}");
    let image_cfg = std::fs::read_to_string(runs.join("resnet18_body_lr0.002_s0/config.toml")).unwrap();
    assert!(!image_cfg.contains("sample"), "the image run keeps its own encoding: {image_cfg}");
    let report = ok(&["report", "--runs", runs.to_str().unwrap(), "--out", out.join("report").to_str().unwrap()]);
    // The graph runs' preprocessing is part of their setup, so that a report keeps it apart.
    for setup in ["resnet18 body body3d |", "stgcn graph-body body3d uniform |", "stgcn graph-fused body3d+hands3d uniform |"] {
        assert!(report.contains(setup), "{setup}: {report}");
    }
}
