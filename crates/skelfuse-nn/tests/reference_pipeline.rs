//! The PyTorch reference pipeline of the benchmarks (`bench/reference.py`) does the same work as
//! skelfuse: its NumPy/torch encoding of real synthetic clips equals skelfuse's for every fusion
//! and both graph encodings within 1e-3 on the 0-255 range (float32 resize there, float64
//! here). Runs the script with the Python that SKELFUSE_PYTHON names (scripts/dev sets it);
//! skipped where unset, outside CI.

use skelfuse_core::encode::{encode, EncodeConfig, Fusion, ValueRange};
use skelfuse_core::synth::SynthConfig;
use skelfuse_data::synth::synthetic_dataset;
use std::collections::BTreeMap;
use std::path::Path;
use tch::Tensor;

#[test]
fn the_reference_encodes_like_skelfuse() {
    let Some(py) = skelfuse_core::testing::python_with("torch", "scripts/dev sets SKELFUSE_PYTHON to the torch venv's Python") else { return };
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("reference-pipeline");
    let _ = std::fs::remove_dir_all(&dir);
    let ds = synthetic_dataset(&SynthConfig { seed: 9, persons: 3, clips_per_class: 1, ..SynthConfig::default() }).unwrap();
    ds.save(&dir.join("data"), true).unwrap();
    let fusions = ["body", "naive", "stacked-s1", "stacked-s8", "multi2", "multi3", "graph-body", "graph-fused"];
    let out = dir.join("reference.safetensors");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/reference.py");
    let o = std::process::Command::new(py)
        .arg(&script)
        .args(["check", "--size", "64", "--select", "body3d+hands2d", "--clips", "5", "--fusions", &fusions.join(",")])
        .arg("--data")
        .arg(dir.join("data"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "reference.py failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let reference: BTreeMap<String, Tensor> = Tensor::read_safetensors(&out).unwrap().into_iter().collect();
    let sel = "body3d+hands2d".parse().unwrap();
    let stats = ds.stats(sel).unwrap().clone();
    let train: Vec<usize> = (0..ds.len()).filter(|&i| ds.manifest.clips[i].split == "train").take(5).collect();
    let mut compared = 0;
    for f in fusions {
        let fusion: Fusion = f.parse().unwrap();
        let cfg = EncodeConfig::new(fusion, 64, ValueRange::Byte).unwrap();
        for &i in &train {
            let images = encode(&ds.clip(i, sel).unwrap(), &stats, &cfg).unwrap();
            for (k, im) in images.iter().enumerate() {
                let r = reference.get(&format!("{f}/{i}/{k}")).unwrap_or_else(|| panic!("no reference for {f}/{i}/{k}"));
                assert_eq!(r.size(), [im.channels as i64, im.height as i64, im.width as i64], "{f}/{i}/{k}");
                let ours = Tensor::from_slice(&im.data).view([im.channels as i64, im.height as i64, im.width as i64]);
                let diff = (ours - r).abs().max().double_value(&[]);
                assert!(diff < 1e-3, "{f} clip {i} image {k}: max abs diff {diff}");
                compared += 1;
            }
        }
    }
    assert!(compared >= 5 * 10, "{compared}");
}
