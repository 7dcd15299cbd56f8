//! The refinement stages (`skelfuse_nn::models::refine`): forward and loss against PyTorch
//! (`tests/fixtures/make_refine_reference.py`, run here with the Python that SKELFUSE_PYTHON
//! names), and training that makes flickering per-frame probabilities into whole segments.

use skelfuse_nn::models::refine::{RefineSettings, Refiner};
use std::collections::BTreeMap;
use std::path::Path;
use tch::{Device, Tensor};

#[test]
fn the_stages_and_their_loss_equal_pytorchs() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/make_refine_reference.py");
    let Some(dir) = skelfuse_core::testing::run_reference_script(&script, &Path::new(env!("CARGO_TARGET_TMPDIR")).join("refine")) else { return };
    let io: BTreeMap<String, Tensor> = Tensor::read_safetensors(dir.join("refine.io.safetensors")).unwrap().into_iter().collect();
    let settings = RefineSettings { stages: 2, layers: 4, channels: 8, smoothing: 0.15, ..RefineSettings::default() };
    let mut r = Refiner::new(5, settings, Device::Cpu).unwrap();
    r.vs.load(dir.join("refine.weights.safetensors")).unwrap();
    assert_eq!(r.vs.variables().len(), 2 * (2 + 4 * 2) * 2, "every weight and bias named as PyTorch names them");
    let outs = tch::no_grad(|| r.forward_all(&io["input"], false));
    let diff = (outs.last().unwrap() - &io["logits"]).abs().max().double_value(&[]);
    assert!(diff < 1e-5, "logits differ by {diff}");
    let loss = tch::no_grad(|| r.loss(&outs, &io["target"])).double_value(&[]);
    let want = io["loss"].double_value(&[0]);
    assert!((loss - want).abs() < 1e-5 * want.abs().max(1.0), "loss {loss} against PyTorch's {want}");
}

/// Recordings of three classes in runs of 20 to 60 frames, with per-frame probabilities that
/// favour the true class but pick a wrong one on about a third of the frames.
fn noisy(seed: u64) -> (Vec<Vec<f32>>, Vec<usize>) {
    let n = |k: u64| (skelfuse_core::testing::noise(seed, k) + 1.0) / 2.0;
    let (mut probs, mut truth, mut k) = (Vec::new(), Vec::new(), 0u64);
    let mut class = 0;
    while truth.len() < 300 {
        let len = 20 + (n(k) * 40.0) as usize;
        k += 1;
        for _ in 0..len {
            let wrong = n(k) < 0.35;
            let shown = if wrong { (class + 1 + (n(k + 1) * 2.0) as usize % 2) % 3 } else { class };
            k += 2;
            let mut p = vec![0.15f32; 3];
            p[shown] = 0.7;
            probs.push(p);
            truth.push(class);
        }
        class = (class + 1 + (n(k) * 2.0) as usize % 2) % 3;
        k += 1;
    }
    (probs, truth)
}

fn accuracy(probs: &[Vec<f32>], truth: &[usize]) -> f64 {
    let hit = probs.iter().zip(truth).filter(|(p, &t)| skelfuse_nn::infer::segment::argmax(p) == Some(t)).count();
    hit as f64 / truth.len() as f64
}

#[test]
fn training_turns_flickering_probabilities_into_segments() {
    let train: Vec<_> = (0..6).map(noisy).collect();
    let settings = RefineSettings { stages: 2, layers: 6, channels: 16, epochs: 30, lr: 2e-3, ..RefineSettings::default() };
    let mut heard = 0;
    let (r, losses) = Refiner::train(&train, 3, settings, Device::Cpu, |_, _| heard += 1).unwrap();
    assert_eq!((heard, losses.len()), (30, 30));
    assert!(losses[29] < 0.7 * losses[0], "the loss fell from {} to {}", losses[0], losses[29]);
    let (probs, truth) = noisy(99);
    let before = accuracy(&probs, &truth);
    let refined = r.refine(&probs).unwrap();
    let after = accuracy(&refined, &truth);
    eprintln!("frame accuracy {before:.3} before, {after:.3} after refinement");
    assert!(before < 0.75 && after > before + 0.1, "frame accuracy {before:.3} before, {after:.3} after refinement");
    assert!(refined.iter().all(|p| (p.iter().sum::<f32>() - 1.0).abs() < 1e-4));
    // Saved and loaded, the same numbers; bad input is refused.
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("refine-saved");
    std::fs::create_dir_all(&dir).unwrap();
    let info = skelfuse_nn::models::refine::RefineInfo {
        settings,
        classes: ["a", "b", "c"].map(String::from).to_vec(),
        window: 16,
        stride: 4,
        recordings: vec![],
        losses,
        seconds: 0.0,
    };
    r.save(&dir, &info).unwrap();
    let (loaded, back) = Refiner::load(&dir, Device::Cpu).unwrap().unwrap();
    assert_eq!(back.settings, settings);
    assert_eq!(loaded.refine(&probs).unwrap(), refined);
    assert!(r.refine(&[vec![0.5, 0.5]]).unwrap_err().to_string().contains("2 probabilities for 3 classes"));
    assert!(Refiner::train(&[(probs.clone(), vec![5; probs.len()])], 3, settings, Device::Cpu, |_, _| ()).is_err());
}
