//! Parity with MMAction2 1.2 for the graph models: `tests/fixtures/make_gcn_reference.py` (run
//! here, at test time, with the Python SKELFUSE_PYTHON names, which must have mmaction2; skipped
//! outside CI where it has not) builds MMAction2's STGCN, STGCN++ and AAGCN with GCNHead,
//! randomizes their weights and batch-norm statistics and saves them with an input, its
//! eval-mode logits and the graph's adjacency. skelfuse builds the same graph from its layouts
//! (adjacency within 1e-7), loads the state dict by MMAction2's names (every tensor used, none
//! missing) and must give the logits within 1e-4.

use skelfuse_core::layout::LayoutId;
use skelfuse_nn::gcn::{classes_of, GcnConfig, GcnModel, GraphArch};
use skelfuse_nn::graph::{Graph, GraphMode};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use tch::{Device, Tensor};

fn references() -> Option<&'static Path> {
    static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();
    DIR.get_or_init(|| {
        skelfuse_core::testing::python_with("mmaction", "scripts/torch-env.sh installs mmaction2")?;
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/make_gcn_reference.py");
        skelfuse_core::testing::run_reference_script(&script, &Path::new(env!("CARGO_TARGET_TMPDIR")).join("gcn-parity"))
    })
    .as_deref()
}

fn read(path: &Path) -> BTreeMap<String, Tensor> {
    Tensor::read_safetensors(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).into_iter().collect()
}

fn fused() -> Graph {
    Graph::fused(LayoutId::MediaPipePose33, LayoutId::MediaPipeHand21).unwrap().0
}

fn adjacency(g: &Graph, mode: GraphMode) -> Tensor {
    let (a, k) = g.adjacency(mode, 1);
    let v = g.num_node as i64;
    Tensor::from_slice(&a).view([k as i64, v, v])
}

fn max_diff(a: &Tensor, b: &Tensor) -> f64 {
    assert_eq!(a.size(), b.size());
    (a - b).abs().max().double_value(&[])
}

#[test]
fn graphs_from_skelfuse_layouts_are_mmaction2s() {
    let Some(dir) = references() else { return };
    let want = read(&dir.join("graphs.io.safetensors"));
    for (layout, mm) in [(LayoutId::Coco17, "coco"), (LayoutId::Ntu25, "nturgb+d"), (LayoutId::OpenPoseCoco18, "openpose")] {
        let g = Graph::of_layout(layout).unwrap();
        for mode in [GraphMode::Spatial, GraphMode::StgcnSpatial] {
            let d = max_diff(&adjacency(&g, mode), &want[&format!("A.{mm}.{mode}")]);
            assert!(d <= 1e-7, "{} {mode}: max abs diff {d} against MMAction2's {mm}", layout.as_str());
        }
    }
    for mode in [GraphMode::Spatial, GraphMode::StgcnSpatial] {
        let d = max_diff(&adjacency(&fused(), mode), &want[&format!("A.fused.{mode}")]);
        assert!(d <= 1e-7, "fused {mode}: max abs diff {d}");
    }
}

fn check(case: &str, arch: GraphArch, graph: Graph) {
    let Some(dir) = references() else { return };
    let io = read(&dir.join(format!("{case}.io.safetensors")));
    let weights_path = dir.join(format!("{case}.weights.safetensors"));
    let weights = read(&weights_path);
    let x = &io["input"];
    let s = x.size();
    let classes = classes_of(&weights, &weights_path).unwrap();
    let config = GcnConfig::new(arch, s[4], classes, s[1]);
    let d = max_diff(&adjacency(&graph, config.mode), &io["A"]);
    assert!(d <= 1e-7, "{case}: graph max abs diff {d}");
    let mut model = GcnModel::new(config, &graph, Device::Cpu).unwrap();
    let report = model.load_read(&weights_path, weights).unwrap();
    assert!(report.reinitialized.is_empty() && report.adapted.is_empty(), "{case}: {report:?}");
    let got = tch::no_grad(|| model.forward_t(x, false).unwrap());
    let d = max_diff(&got, &io["logits"]);
    eprintln!("{case}: max abs diff {d:e} (logits {:?}, largest {:.3})", got.size(), io["logits"].abs().max().double_value(&[]));
    assert!(d <= 1e-4, "{case}: max abs diff {d} against MMAction2's logits");
}

#[test]
fn stgcn_on_coco_matches_mmaction2() {
    check("stgcn_coco", GraphArch::Stgcn, Graph::of_layout(LayoutId::Coco17).unwrap());
}

#[test]
fn stgcn_plus_plus_on_ntu_matches_mmaction2() {
    check("stgcnpp_ntu", GraphArch::StgcnPlusPlus, Graph::of_layout(LayoutId::Ntu25).unwrap());
}

#[test]
fn aagcn_on_openpose_matches_mmaction2() {
    check("aagcn_openpose", GraphArch::Aagcn, Graph::of_layout(LayoutId::OpenPoseCoco18).unwrap());
}

#[test]
fn stgcn_on_the_fused_body_and_hands_graph_matches_mmaction2() {
    check("stgcn_fused", GraphArch::Stgcn, fused());
}

#[test]
fn stgcn_plus_plus_on_the_fused_body_and_hands_graph_matches_mmaction2() {
    check("stgcnpp_fused", GraphArch::StgcnPlusPlus, fused());
}

#[test]
fn aagcn_on_the_fused_body_and_hands_graph_matches_mmaction2() {
    check("aagcn_fused", GraphArch::Aagcn, fused());
}

#[test]
fn bad_inputs_are_refused_with_what_the_model_needs() {
    let g = Graph::of_layout(LayoutId::Coco17).unwrap();
    let model = GcnModel::new(GcnConfig::new(GraphArch::Aagcn, 3, 4, 2), &g, Device::Cpu).unwrap();
    let err = |shape: &[i64]| model.forward_t(&Tensor::zeros(shape, (tch::Kind::Float, Device::Cpu)), false).unwrap_err().to_string();
    assert!(err(&[1, 2, 16, 17]).contains("[clips, persons, frames, joints, coordinates]"));
    assert!(err(&[1, 2, 16, 25, 3]).contains("25 joints"));
    assert!(err(&[1, 1, 16, 17, 3]).contains("2 persons"));
    let e = err(&[1, 2, 3, 17, 3]);
    assert!(e.contains("at least 4 frames"), "{e}");
}
