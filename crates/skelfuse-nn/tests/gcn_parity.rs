//! Parity with MMAction2 1.2 for the graph models: `tests/fixtures/make_gcn_reference.py` (run
//! here, at test time, with the Python SKELFUSE_PYTHON names, which must have mmaction2; skipped
//! outside CI where it has not) builds MMAction2's STGCN, STGCN++ and AAGCN with GCNHead,
//! randomizes their weights and batch-norm statistics and saves them with an input, its
//! eval-mode logits and the graph's adjacency. skelfuse builds the same graph from its layouts
//! (adjacency within 1e-7), loads the state dict by MMAction2's names (every tensor used, none
//! missing) and must give the logits within 1e-4.

use skelfuse_core::layout::LayoutId;
use skelfuse_nn::models::gcn::{classes_of, GcnConfig, GcnModel, GraphArch};
use skelfuse_nn::models::graph::{Graph, GraphMode};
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

fn graph_input_reference() -> Option<&'static serde_json::Value> {
    static REF: OnceLock<Option<serde_json::Value>> = OnceLock::new();
    REF.get_or_init(|| {
        skelfuse_core::testing::python_with("mmaction", "scripts/torch-env.sh installs mmaction2")?;
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/make_graph_input_reference.py");
        let dir = skelfuse_core::testing::run_reference_script(&script, &Path::new(env!("CARGO_TARGET_TMPDIR")).join("graph-input-parity"))?;
        let path = dir.join("graph_input.json");
        Some(serde_json::from_str(&std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap())
    })
    .as_ref()
}

/// `[T][V][C]` JSON as frames x joints x dims, row-major.
fn frames_of(v: &serde_json::Value) -> (usize, usize, usize, Vec<f32>) {
    let t = v.as_array().unwrap();
    let (jn, d) = (t[0].as_array().unwrap().len(), t[0][0].as_array().unwrap().len());
    let flat = t.iter().flat_map(|f| f.as_array().unwrap()).flat_map(|j| j.as_array().unwrap()).map(|x| x.as_f64().unwrap() as f32).collect();
    (t.len(), jn, d, flat)
}

/// The `[C, V, T]` graph encoding of `seq` pre-normalized, compared with MMAction2's output.
fn check_pre_normalized(case: &serde_json::Value, layout: LayoutId, space: skelfuse_core::CoordSpace) {
    use skelfuse_core::encode::{encode, EncodeConfig, Fusion, ValueRange};
    use skelfuse_core::graph_input::GraphNorm;
    use skelfuse_core::normalize::{NormMode, NormStats, PartStats};
    let (t, jn, d, coords) = frames_of(&case["input"]);
    let (_, _, _, want) = frames_of(&case["output"]);
    let body = skelfuse_core::Sequence::new(layout, space, t, coords, vec![1.0; t * jn]).unwrap();
    let stats = NormStats { body: PartStats::fit([&body], NormMode::PerChannel).unwrap(), hands: None };
    let clip = skelfuse_core::Clip { id: "reference".into(), label: 0, person: String::new(), source: String::new(), body, left_hand: None, right_hand: None };
    let mut cfg = EncodeConfig::new(Fusion::GraphBody, t, ValueRange::Unit).unwrap();
    cfg.normalize = GraphNorm::PreNormalize;
    let got = &encode(&clip, &stats, &cfg).unwrap()[0];
    assert_eq!((got.channels, got.height, got.width), (d, jn, t));
    let mut worst = 0.0f32;
    for c in 0..d {
        for j in 0..jn {
            for f in 0..t {
                worst = worst.max((got.data[(c * jn + j) * t + f] - want[(f * jn + j) * d + c]).abs());
            }
        }
    }
    eprintln!("{}: max abs diff {worst:e} against MMAction2", layout.as_str());
    assert!(worst <= 1e-5, "{}: pre-normalized coordinates differ from MMAction2's by {worst}", layout.as_str());
}

#[test]
fn pre_normalize_3d_and_2d_match_mmaction2() {
    let Some(r) = graph_input_reference() else { return };
    check_pre_normalized(&r["pre3d"], LayoutId::Ntu25, skelfuse_core::CoordSpace::Camera { unit: skelfuse_core::LengthUnit::M });
    check_pre_normalized(&r["pre2d"], LayoutId::Coco17, skelfuse_core::CoordSpace::ImagePixels { width: 640, height: 480 });
}

#[test]
fn uniform_sampling_draws_from_mmaction2s_frames() {
    use skelfuse_core::graph_input::uniform_sample;
    let Some(r) = graph_input_reference() else { return };
    for case in r["uniform"].as_array().unwrap() {
        let (frames, len) = (case["frames"].as_u64().unwrap() as usize, case["clip_len"].as_u64().unwrap() as usize);
        let ints = |k: &str| -> Vec<usize> { case[k].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect() };
        let (mut lo, mut hi, mut sum, mut squares) = (vec![usize::MAX; len], vec![0; len], vec![0.0f64; len], vec![0.0f64; len]);
        let draws = 4000;
        for seed in 0..draws {
            for (k, &i) in uniform_sample(frames, len, Some(seed)).iter().enumerate() {
                lo[k] = lo[k].min(i);
                hi[k] = hi[k].max(i);
                sum[k] += i as f64;
                squares[k] += (i * i) as f64;
            }
        }
        let what = format!("{frames} frames, clip length {len}");
        // Two means of 4000 draws differ by 6 standard errors of their difference at most
        // (a false alarm about once in 10^9).
        for (k, want) in case["mean"].as_array().unwrap().iter().enumerate() {
            let (got, want) = (sum[k] / draws as f64, want.as_f64().unwrap());
            let sd = (squares[k] / draws as f64 - got * got).max(0.0).sqrt();
            let tol = 6.0 * sd * (2.0 / draws as f64).sqrt() + 1e-9;
            assert!((got - want).abs() <= tol, "{what}: position {k} draws frame {got} on average, MMAction2 {want} (tolerance {tol})");
        }
        // The extremes: where every one of them comes up in 4000 draws (between clip_len and
        // twice its frames, some are too rare to).
        if frames < len || frames >= 2 * len {
            assert_eq!((lo, hi), (ints("min"), ints("max")), "{what}: the frames each position draws from");
        }
        if frames < len {
            assert_eq!(uniform_sample(frames, len, None), ints("test"), "{frames} frames, clip length {len}: evaluation's frames");
        }
    }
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
