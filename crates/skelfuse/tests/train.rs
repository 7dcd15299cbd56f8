//! Training as a user runs it: a tiny config on a tiny synthetic dataset, divergence, a run
//! killed with SIGKILL and resumed, eval reproducing results.json, predict.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

mod common;
use common::{bin, ok, run};

fn scratch() -> PathBuf {
    common::scratch("train-test")
}

/// A small dataset and a config training ResNet-18 on the body at 32 x 32 for 5 epochs.
fn setup() -> &'static (PathBuf, PathBuf) {
    static S: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    S.get_or_init(|| {
        let d = scratch();
        let data = d.join("data");
        let _ = std::fs::remove_dir_all(&data);
        ok(&["synth", "--out", data.to_str().unwrap(), "--persons", "6", "--clips-per-class", "4", "--seed", "3"]);
        let cfg = d.join("tiny.toml");
        let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml")).unwrap();
        let text = text
            .replace("fusion = \"stacked-s4\"", "fusion = \"body\"")
            .replace("size = 64", "size = 32")
            .replace("epochs = 24", "epochs = 5")
            .replace("batch_size = 16", "batch_size = 8")
            .replace("max_lr = 0.001", "max_lr = 0.002")
            .replace("device = \"auto\"", "device = \"cpu\"");
        std::fs::write(&cfg, text).unwrap();
        (data, cfg)
    })
}

fn results(run: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(run.join("results.json")).unwrap()).unwrap()
}

#[test]
fn a_small_run_learns_and_eval_reproduces_its_test_metrics() {
    let (data, cfg) = setup();
    let out = scratch().join("run-ok");
    let _ = std::fs::remove_dir_all(&out);
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    let r = results(&out);
    assert_eq!(r["status"], "ok");
    let macc = r["test"]["macc"].as_f64().unwrap();
    assert!(macc > 2.0 / 8.0, "test mAcc {macc} should be well above chance (0.125)");
    for f in ["config.toml", "normalization.json", "metrics.jsonl", "best.safetensors", "checkpoint.safetensors", "state.json"] {
        assert!(out.join(f).exists(), "{f}");
    }
    assert_eq!(std::fs::read_to_string(out.join("metrics.jsonl")).unwrap().lines().count(), 5);
    let e: Value = serde_json::from_str(&ok(&["eval", "--run", out.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(e["macc"], r["test"]["macc"]);
    assert_eq!(e["top1"], r["test"]["top1"]);
    assert_eq!(e["confusion"], r["test"]["confusion"]);
    let p: Value =
        serde_json::from_str(&ok(&["predict", "--run", out.to_str().unwrap(), "--data", data.to_str().unwrap(), "--clip", "#0", "--top", "2", "--json"]))
            .unwrap();
    let top = p["top"].as_array().unwrap();
    assert_eq!(top.len(), 2);
    assert!(top[0]["probability"].as_f64().unwrap() >= top[1]["probability"].as_f64().unwrap());
    // A second train into the same directory is refused.
    let again = run(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("--resume"));
}

#[test]
fn max_steps_stops_early_then_validates_tests_and_records_it() {
    let (data, cfg) = setup();
    let out = scratch().join("run-max-steps");
    let _ = std::fs::remove_dir_all(&out);
    let msg =
        ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--max-steps", "3", "--quiet"]);
    assert!(msg.contains("stopped after 3 steps"), "{msg}");
    let r = results(&out);
    assert_eq!((r["status"].as_str(), r["max_steps"].as_u64(), r["epochs_done"].as_u64()), (Some("ok"), Some(3), Some(1)));
    assert!(r["test"]["macc"].as_f64().is_some());
    let lines: Vec<Value> = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 1);
    assert_eq!(lines[0]["steps"], 3);
    assert!(lines[0]["input_wait_s"].as_f64().unwrap() >= 0.0);
    // The schedule keeps its full length: the learning rate after 3 of 5 epochs' steps is still
    // in the warm-up, far below max_lr.
    assert!(lines[0]["lr"].as_f64().unwrap() < 0.002 / 2.0, "{}", lines[0]);
    let o = run(&["train", "--config", cfg.to_str().unwrap(), "--max-steps", "0"]);
    assert_eq!(o.status.code(), Some(2));
}

fn epoch_losses(run: &Path) -> Vec<f64> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["train_loss"].as_f64().unwrap())
        .collect()
}

#[test]
fn channels_last_and_bf16_train_as_float32_does() {
    let (data, cfg) = setup();
    let train = |name: &str, extra: &[&str]| {
        let out = scratch().join(name);
        let _ = std::fs::remove_dir_all(&out);
        // One step: its loss is the forward pass of the initial weights on the first batch
        // (later steps diverge chaotically between any two layouts, in PyTorch too).
        let mut args =
            vec!["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--max-steps", "1", "--quiet"];
        args.extend_from_slice(extra);
        (out.clone(), run(&args))
    };
    let (plain, o) = train("run-fp32", &[]);
    assert!(o.status.success());
    // Channels-last is a memory layout: the same loss up to float rounding; its checkpoint is
    // ordinary rows that eval reads back to the run's test metrics.
    let (cl, o) = train("run-channels-last", &["--memory-format", "channels-last"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (epoch_losses(&plain), epoch_losses(&cl));
    assert_eq!((a.len(), b.len()), (1, 1));
    assert!((a[0] - b[0]).abs() <= 1e-5 * a[0].abs().max(1.0), "fp32 {a:?} vs channels-last {b:?}");
    assert!(std::fs::read_to_string(cl.join("config.toml")).unwrap().contains("memory_format = \"channels-last\""));
    let e: Value = serde_json::from_str(&ok(&["eval", "--run", cl.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(e["macc"], results(&cl)["test"]["macc"]);
    // bf16 autocast: where this CPU computes in bfloat16 natively, a loss close to float32's
    // but not equal (the weights stay float32); elsewhere refused before any work.
    let (bf, o) = train("run-bf16", &["--precision", "bf16"]);
    let err = String::from_utf8_lossy(&o.stderr);
    if o.status.success() {
        let c = epoch_losses(&bf);
        assert!((a[0] - c[0]).abs() <= 0.02 * a[0].abs().max(1.0), "fp32 {a:?} vs bf16 {c:?}");
        assert!(a != c, "bf16 loss equal to float32's: autocast did not run");
        assert!(std::fs::read_to_string(bf.join("config.toml")).unwrap().contains("precision = \"bf16\""));
        let ck = std::fs::read(bf.join("best.safetensors")).unwrap();
        let header_len = u64::from_le_bytes(ck[..8].try_into().unwrap()) as usize;
        let header = String::from_utf8_lossy(&ck[8..8 + header_len]);
        assert!(header.contains("F32") && !header.contains("BF16"), "checkpoint weights stay float32");
    } else {
        assert!(err.contains("precision bf16 on cpu") && err.contains("fp32"), "{err}");
        assert!(!bf.join("state.json").exists());
    }
}

#[test]
fn a_too_high_learning_rate_diverges_visibly() {
    let (data, cfg) = setup();
    let out = scratch().join("run-div");
    let _ = std::fs::remove_dir_all(&out);
    let o = run(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--max-lr", "10", "--quiet"]);
    assert_eq!(o.status.code(), Some(3), "diverged runs exit with 3");
    assert!(String::from_utf8_lossy(&o.stderr).contains("diverged"));
    let r = results(&out);
    assert_eq!(r["status"], "diverged");
    assert!(r["message"].as_str().unwrap().contains("max_lr 10"));
}

#[test]
fn a_run_killed_with_sigkill_resumes_to_the_same_results() {
    let (data, cfg) = setup();
    let whole = scratch().join("run-whole");
    let cut = scratch().join("run-cut");
    for d in [&whole, &cut] {
        let _ = std::fs::remove_dir_all(d);
    }
    let args = |out: &Path| {
        vec![
            "train".to_string(),
            "--config".into(),
            cfg.display().to_string(),
            "--data".into(),
            data.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--quiet".into(),
        ]
    };
    ok(&args(&whole).iter().map(String::as_str).collect::<Vec<_>>());
    common::killed_after_first_epoch(&args(&cut).iter().map(String::as_str).collect::<Vec<_>>(), &cut);
    ok(&["train", "--resume", cut.to_str().unwrap(), "--quiet"]);
    let (a, b) = (results(&whole), results(&cut));
    assert_eq!(a["test"], b["test"]);
    assert_eq!(a["best_epoch"], b["best_epoch"]);
}

#[test]
fn replay_into_stream_agrees_with_predict_and_survives_bad_lines_and_clients() {
    use std::io::{BufRead, Write};
    let (data, cfg) = setup();
    let run_dir = scratch().join("run-stream");
    let _ = std::fs::remove_dir_all(&run_dir);
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run_dir.to_str().unwrap(), "--epochs", "1", "--quiet"]);
    let (d, r) = (data.to_str().unwrap(), run_dir.to_str().unwrap());
    let frames = ok(&["replay", "--data", d, "--clip", "#2", "--run", r, "--fps", "0"]);
    let lines: Vec<&str> = frames.lines().collect();
    assert!(lines.len() >= 20);
    // Bad lines mixed in: malformed, wrong joint count, a timestamp going back.
    let mut input = String::new();
    for (k, l) in lines.iter().enumerate() {
        input.push_str(l);
        input.push('\n');
        if k == 3 {
            input.push_str("{not json\n{\"timestamp\": 99.0, \"body\": [[1.0, 2.0, 3.0]]}\n");
            input.push_str(lines[0]);
            input.push('\n');
        }
    }
    let out = common::with_stdin(&["stream", "--run", r, "--window", "12", "--stride", "4", "--no-drop"], &input);
    assert!(out.status.success());
    let errors = String::from_utf8_lossy(&out.stderr);
    assert_eq!(errors.lines().filter(|l| l.contains("\"error\"")).count(), 3, "{errors}");
    let preds: Vec<Value> = String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(preds.len(), (lines.len() - 12) / 4 + 1);
    for (k, p) in preds.iter().enumerate().take(3) {
        let start = (k * 4).to_string();
        let offline: Value =
            serde_json::from_str(&ok(&["predict", "--run", r, "--data", d, "--clip", "#2", "--start", &start, "--frames", "12", "--json"])).unwrap();
        assert_eq!(p["top"][0]["class"], offline["top"][0]["class"], "window {k}");
        let (a, b) = (p["top"][0]["probability"].as_f64().unwrap(), offline["top"][0]["probability"].as_f64().unwrap());
        assert!((a - b).abs() < 1e-6, "window {k}: {a} vs {b}");
    }

    // TCP: a client that leaves early does not stop the server; the next one is served.
    let port = 20000 + (std::process::id() % 20000) as u16;
    let addr = format!("127.0.0.1:{port}");
    let mut server = bin()
        .args(["stream", "--run", r, "--window", "12", "--stride", "4", "--no-drop", "--listen", &addr])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let connect = || {
        let t0 = Instant::now();
        loop {
            match std::net::TcpStream::connect(&addr) {
                Ok(c) => return c,
                Err(_) if t0.elapsed() < Duration::from_secs(60) => std::thread::sleep(Duration::from_millis(100)),
                Err(e) => panic!("cannot connect: {e}"),
            }
        }
    };
    {
        let mut first = connect();
        for l in &lines[..5] {
            writeln!(first, "{l}").unwrap();
        }
    } // dropped: disconnects mid-stream
    let mut second = connect();
    for l in &lines {
        writeln!(second, "{l}").unwrap();
    }
    second.shutdown(std::net::Shutdown::Write).unwrap();
    second.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    let replies: Vec<String> = std::io::BufReader::new(second).lines().map_while(|l| l.ok()).collect();
    server.kill().unwrap();
    server.wait().unwrap();
    assert_eq!(replies.len(), preds.len(), "the second client gets every window's prediction");
    let first: Value = serde_json::from_str(&replies[0]).unwrap();
    assert_eq!(first["top"][0]["class"], preds[0]["top"][0]["class"]);
}

#[test]
fn a_sweep_runs_its_grid_records_divergence_resumes_and_reports() {
    let (data, cfg) = setup();
    let d = scratch().join("sweep");
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let sweep = d.join("sweep.toml");
    std::fs::write(
        &sweep,
        format!(
            "name = \"tiny\"\nbase = {:?}\nepochs = 1\nmodels = [\"resnet18\"]\nfusions = [\"body\", \"stacked-s1\"]\nmax_lrs = [0.002, 10.0]\nseeds = [0]\n",
            cfg.display().to_string()
        ),
    )
    .unwrap();
    let out = d.join("out");
    let o = ok(&["sweep", "--config", sweep.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--jobs", "2"]);
    assert!(o.contains("4 runs"), "{o}");
    let runs = out.join("runs");
    let ids: Vec<String> = std::fs::read_dir(&runs).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(ids.len(), 4, "{ids:?}");
    for id in &ids {
        let r = results(&runs.join(id));
        assert_eq!(r["status"], if id.contains("lr10") { "diverged" } else { "ok" }, "{id}");
    }
    // A rerun skips what is finished.
    let again = run(&["sweep", "--config", sweep.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("4 already finished, 0 to train"));
    let rep = out.join("report");
    let table = ok(&["report", "--runs", runs.to_str().unwrap(), "--out", rep.to_str().unwrap()]);
    assert!(table.contains("resnet18 body") && table.contains("resnet18 stacked-s1"), "{table}");
    let rows: Value = serde_json::from_str(&std::fs::read_to_string(rep.join("table.json")).unwrap()).unwrap();
    for row in rows.as_array().unwrap() {
        assert_eq!((row["runs"].as_u64(), row["diverged"].as_u64()), (Some(2), Some(1)), "{row}");
        assert!(row["best_macc"].as_f64().is_some());
    }
    // Plots: SVG and PNG of the box plot, and learning curves and confusion of each setup.
    let mut images = Vec::new();
    for stem in [
        "boxplot",
        "curves-resnet18_body_body3d",
        "curves-resnet18_stacked-s1_body3d-hands3d",
        "confusion-resnet18_body_body3d",
        "confusion-resnet18_stacked-s1_body3d-hands3d",
    ] {
        let svg = std::fs::read_to_string(rep.join(format!("{stem}.svg"))).unwrap_or_else(|e| panic!("{stem}.svg: {e}"));
        assert!(svg.starts_with("<svg") && svg.contains("</svg>"), "{stem}.svg");
        let png = image::open(rep.join(format!("{stem}.png"))).unwrap_or_else(|e| panic!("{stem}.png: {e}")).to_rgb8();
        let inked = png.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(inked > 1000, "{stem}.png is nearly blank ({inked} non-white pixels)");
        images.push(stem);
    }
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    for stem in &images {
        assert!(html.contains(&format!("src=\"{stem}.png\"")), "index.html does not show {stem}");
    }
    common::check_in_browser(&rep.join("index.html"), images.len());

    // One task of a job array: a finished run is skipped, an index past the grid is refused.
    let only = ok(&["sweep", "--config", sweep.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--only", "1"]);
    assert!(only.contains("already finished"), "{only}");
    let bad = run(&["sweep", "--config", sweep.to_str().unwrap(), "--out", out.to_str().unwrap(), "--only", "4"]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("has 4 runs"));
    // The Slurm script: one array task per run, then a report job after all of them.
    let script = d.join("sweep.sbatch");
    ok(&[
        "sweep",
        "--config",
        sweep.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--emit-slurm",
        script.to_str().unwrap(),
        "--sbatch=--gres=gpu:1",
    ]);
    let text = std::fs::read_to_string(&script).unwrap();
    for want in ["#SBATCH --gres=gpu:1", "--array=0-3", "--dependency=afterany:", "--only \"$SLURM_ARRAY_TASK_ID\"", "report --runs"] {
        assert!(text.contains(want), "emitted script lacks {want}:\n{text}");
    }
    let syntax = std::process::Command::new("bash").arg("-n").arg(&script).status().unwrap();
    assert!(syntax.success(), "emitted script is not valid bash");
}
