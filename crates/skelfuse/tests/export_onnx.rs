//! `skelfuse export --format onnx`: every architecture (the graph models on the body graph and
//! on the fused graph too) and a multi-image fusion written as ONNX
//! from a run, the file checked by the PyPI `onnxruntime` wheel as a user of it would run it
//! (tests/fixtures/onnxruntime_logits.py: inputs and value range from the file's metadata)
//! against skelfuse's libtorch forward pass of the run's weights (`skelfuse forward`) on the
//! same input, logits within 1e-4, and a clip's probabilities on skelfuse's ONNX Runtime and
//! tract as on libtorch; and the refusals (an unfinished run, a diverged one, an
//! ONNX Runtime library that is not there).

use serde_json::Value;
use std::path::{Path, PathBuf};

mod common;
use common::{fails, ok};

/// The Python with onnxruntime, numpy and safetensors (scripts/dev sets SKELFUSE_PYTHON to
/// the torch venv's, which has them).
fn python() -> Option<PathBuf> {
    match std::env::var_os("SKELFUSE_PYTHON") {
        Some(p) => Some(PathBuf::from(p)),
        None => {
            skelfuse_core::testing::skip("the ONNX export checks: SKELFUSE_PYTHON (the torch venv's Python) is not set; scripts/dev sets it");
            None
        }
    }
}

fn logits(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let t = st.tensor("logits").unwrap();
    t.data().chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect()
}

/// A run of `arch` on `fusion` at `size`, trained for one step on `data`.
fn tiny_run(dir: &Path, data: &Path, arch: &str, fusion: &str, size: u32, select: &str) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml"))
        .unwrap()
        .replace("arch = \"resnet18\"", &format!("arch = \"{arch}\""))
        .replace("fusion = \"stacked-s4\"", &format!("fusion = \"{fusion}\""))
        .replace("size = 64", &format!("size = {size}"))
        .replace("dir = \"out/demo/dataset\"", &format!("dir = \"out/demo/dataset\"\nselect = \"{select}\""))
        .replace("batch_size = 16", "batch_size = 4")
        .replace("device = \"auto\"", "device = \"cpu\"");
    let tag = format!("{arch}-{fusion}");
    let cfg = dir.join(format!("{tag}.toml"));
    std::fs::write(&cfg, text).unwrap();
    let run = dir.join(format!("run-{tag}"));
    let _ = std::fs::remove_dir_all(&run);
    ok(&["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run.to_str().unwrap(), "--max-steps", "1", "--quiet"]);
    run
}

#[test]
fn every_architecture_exports_to_onnx_and_onnxruntime_agrees_with_libtorch() {
    let Some(py) = python() else { return };
    let dir = common::scratch("export-onnx");
    let data = dir.join("data");
    let _ = std::fs::remove_dir_all(&data);
    ok(&["synth", "--out", data.to_str().unwrap(), "--persons", "4", "--clips-per-class", "2", "--seed", "2"]);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/onnxruntime_logits.py");
    for (arch, fusion, size, select) in [
        ("resnet18", "stacked-s4", 32, "body2d+hands3d"),
        ("resnet50", "body", 32, "body3d"),
        ("swinv2_t", "multi3", 32, "body2d+hands2d"),
        ("stgcn++", "graph-fused", 16, "body2d+hands2d"),
        ("aagcn", "graph-body", 16, "body3d"),
    ] {
        let run = tiny_run(&dir, &data, arch, fusion, size, select);
        let said = ok(&["export", "--run", run.to_str().unwrap(), "--format", "onnx"]);
        let model = run.join("model.onnx");
        assert!(model.exists() && said.contains("logits within"), "{arch} {fusion}: {said}");
        let (x, y) = (dir.join(format!("{arch}-{fusion}.in.safetensors")), dir.join(format!("{arch}-{fusion}.ort.safetensors")));
        let o = std::process::Command::new(&py).arg(&script).arg(&model).arg(&x).arg(&y).output().unwrap();
        assert!(o.status.success(), "{arch} {fusion}: onnxruntime: {}", String::from_utf8_lossy(&o.stderr));
        let meta: Value = serde_json::from_slice(&o.stdout).unwrap();
        let norm: Value = serde_json::from_str(&std::fs::read_to_string(run.join("normalization.json")).unwrap()).unwrap();
        assert_eq!(meta["classes"], norm["classes"], "{arch} {fusion}: the classes in the file's metadata");
        assert_eq!((meta["arch"].as_str(), meta["fusion"].as_str()), (Some(arch), Some(fusion)));
        // libtorch's forward pass of the same input (a graph model's is the export's own check
        // against libtorch, and the runtimes' probabilities below).
        let torch = dir.join(format!("{arch}-{fusion}.torch.safetensors"));
        let w = run.join("best.safetensors");
        let graph = fusion.starts_with("graph");
        if !graph {
            ok(&[
                "forward",
                "--arch",
                arch,
                "--weights",
                w.to_str().unwrap(),
                "--input",
                x.to_str().unwrap(),
                "--output",
                torch.to_str().unwrap(),
                "--fusion",
                fusion,
            ]);
            let (a, b) = (logits(&y), logits(&torch));
            assert_eq!(a.len(), b.len());
            let diff = a.iter().zip(&b).map(|(p, q)| (p - q).abs()).fold(0f32, f32::max);
            assert!(diff <= 1e-4, "{arch} {fusion}: onnxruntime and libtorch logits differ by {diff}");
            eprintln!("{arch} {fusion}: onnxruntime against libtorch within {diff:e}");
        }
        // skelfuse's own runtimes of the file: a clip's probabilities on ONNX Runtime and tract
        // as on libtorch.
        let predict = |rt: &str| -> Vec<(String, f64)> {
            let a =
                ["predict", "--run", run.to_str().unwrap(), "--data", data.to_str().unwrap(), "--clip", "#0", "--top", "100", "--json", "--model-runtime", rt];
            let v: Value = serde_json::from_str(&ok(&a)).unwrap();
            let mut top: Vec<(String, f64)> =
                v["top"].as_array().unwrap().iter().map(|c| (c["class"].as_str().unwrap().to_string(), c["probability"].as_f64().unwrap())).collect();
            top.sort_by(|x, y| x.0.cmp(&y.0));
            top
        };
        let torch = predict("torch");
        for rt in ["ort", "tract"] {
            let theirs = predict(rt);
            assert_eq!(theirs.len(), torch.len());
            for ((c, p), (_, q)) in theirs.iter().zip(&torch) {
                assert!((p - q).abs() <= 1e-4, "{arch} {fusion}: {rt} gives {c} {p}, libtorch {q}");
            }
        }
    }
}

#[test]
fn an_unfinished_or_diverged_run_is_not_exported() {
    if python().is_none() {
        return;
    }
    let dir = common::scratch("export-onnx-refused");
    let data = dir.join("data");
    let _ = std::fs::remove_dir_all(&data);
    ok(&["synth", "--out", data.to_str().unwrap(), "--persons", "4", "--clips-per-class", "2", "--seed", "2"]);
    let run = tiny_run(&dir, &data, "resnet18", "body", 32, "body2d");
    let r = run.to_str().unwrap();
    let results = std::fs::read_to_string(run.join("results.json")).unwrap();
    std::fs::remove_file(run.join("results.json")).unwrap();
    let err = fails(&["export", "--run", r, "--format", "onnx"]);
    assert!(err.contains(r) && err.contains("has not finished"), "{err}");
    let mut v: Value = serde_json::from_str(&results).unwrap();
    v["status"] = "diverged".into();
    v["message"] = "the training loss reached inf".into();
    std::fs::write(run.join("results.json"), v.to_string()).unwrap();
    let err = fails(&["export", "--run", r, "--format", "onnx"]);
    assert!(err.contains("diverged") && err.contains("the training loss reached inf"), "{err}");
    assert!(!run.join("model.onnx").exists(), "nothing written");
    std::fs::write(run.join("results.json"), &results).unwrap();
    // An exported run, and an ONNX Runtime library that is not there.
    ok(&["export", "--run", r, "--format", "onnx"]);
    let out = common::bin()
        .args(["predict", "--run", r, "--data", data.to_str().unwrap(), "--clip", "#0", "--model-runtime", "ort"])
        .env("ORT_DYLIB_PATH", dir.join("no-such-libonnxruntime.so"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no-such-libonnxruntime.so") && err.contains("--model-runtime tract"), "{err}");
    let said = ok(&["predict", "--run", r, "--data", data.to_str().unwrap(), "--clip", "#0", "--model-runtime", "tract", "--json"]);
    assert!(said.contains("\"top\""), "{said}");
    let err = fails(&["export", "--format", "onnx"]);
    assert!(err.contains("needs --run"), "{err}");
    let err = fails(&["export", "--data", data.to_str().unwrap()]);
    assert!(err.contains("pyskl needs --data DIR") && err.contains("--out"), "{err}");
}
