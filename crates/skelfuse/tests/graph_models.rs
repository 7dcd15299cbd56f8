//! `skelfuse forward` with the graph models: MMAction2 state dicts made at test time by
//! skelfuse-nn's `tests/fixtures/make_gcn_reference.py` (MMAction2 1.2's STGCN and STGCN++ with
//! randomized weights) run on their inputs, on a body layout and on a body with both hands in
//! one graph, and give MMAction2's logits within 1e-4; what a graph model cannot take is
//! refused with what it needs.

mod common;

use common::{fails, ok, scratch};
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
