//! The schedule and the optimizer against numbers printed by PyTorch (scripts beside them in
//! tests/fixtures/).

use skelfuse_nn::train::adam::{Adam, AdamImpl};
use skelfuse_nn::train::schedule::OneCycle;
use std::collections::BTreeMap;
use tch::{Kind, Tensor};

#[derive(serde::Deserialize)]
struct Case {
    total: usize,
    max_lr: f64,
    pct_start: f64,
    cycle_momentum: bool,
    lr: Vec<f64>,
    beta1: Vec<f64>,
}

#[test]
fn one_cycle_equals_pytorch_onecyclelr() {
    #[derive(serde::Deserialize)]
    struct Reference {
        cases: Vec<Case>,
    }
    let r: Reference = serde_json::from_str(include_str!("fixtures/onecycle_reference.json")).unwrap();
    for c in &r.cases {
        let s = OneCycle { max_lr: c.max_lr, pct_start: c.pct_start, cycle_momentum: c.cycle_momentum, ..OneCycle::default() };
        for i in 0..c.total {
            let (lr, b1) = s.at(i, c.total);
            assert!((lr - c.lr[i]).abs() <= 1e-12 + 1e-9 * c.lr[i].abs(), "total {} step {i}: {lr} vs {}", c.total, c.lr[i]);
            let b1 = b1.unwrap_or(0.9);
            assert!((b1 - c.beta1[i]).abs() < 1e-12, "total {} step {i}: beta1 {b1} vs {}", c.total, c.beta1[i]);
        }
    }
}

#[test]
fn adam_equals_pytorch_adam_under_one_cycle() {
    for implementation in [AdamImpl::Fused, AdamImpl::PerTensor] {
        adam_against_pytorch(implementation);
    }
}

fn adam_against_pytorch(implementation: AdamImpl) {
    #[derive(serde::Deserialize)]
    struct Reference {
        init: Vec<f32>,
        grads: Vec<Vec<f32>>,
        after: Vec<Vec<f32>>,
    }
    let r: Reference = serde_json::from_str(include_str!("fixtures/adam_reference.json")).unwrap();
    let p = Tensor::from_slice(&r.init).view([2, 3]).set_requires_grad(true);
    let mut params = BTreeMap::new();
    params.insert("p".to_string(), p.shallow_clone());
    let mut adam = Adam::with_impl(0.1, implementation);
    let s = OneCycle { max_lr: 0.01, pct_start: 0.3, ..OneCycle::default() };
    for (i, (g, want)) in r.grads.iter().zip(&r.after).enumerate() {
        let mut grad = p.grad();
        if !grad.defined() {
            // Make a gradient buffer: backward of sum(p * g).
            (&p * Tensor::from_slice(g).view([2, 3])).sum(Kind::Float).backward();
        } else {
            tch::no_grad(|| grad.copy_(&Tensor::from_slice(g).view([2, 3])));
        }
        let (lr, b1) = s.at(i, 6);
        adam.step(&params, lr, b1.unwrap()).unwrap();
        let got = Vec::<f32>::try_from(p.detach().flatten(0, -1)).unwrap();
        for (a, b) in got.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{implementation} step {i}: {got:?} vs {want:?}");
        }
    }
    // The state survives a save/load round trip: the step count and both moment buffers.
    let saved: BTreeMap<String, Tensor> = adam.state_tensors().into_iter().collect();
    assert_eq!(saved.keys().map(String::as_str).collect::<Vec<_>>(), ["adam.p.m", "adam.p.v", "adam.step"]);
    let mut again = Adam::with_impl(0.1, implementation);
    again.load_state(&saved);
    assert_eq!(again.step, 6);
    let restored: BTreeMap<String, Tensor> = again.state_tensors().into_iter().collect();
    assert_eq!(restored.len(), saved.len());
    for (k, t) in &saved {
        assert!(t.equal(&restored[k]), "{k} differs after the round trip");
        if k != "adam.step" {
            assert!(t.abs().sum(Kind::Float).double_value(&[]) > 0.0, "{k} is all zero: nothing was tested");
        }
    }
    // And the next update from the restored state equals the original's.
    let q = p.detach().copy().set_requires_grad(true);
    (&q * Tensor::from_slice(&r.grads[0]).view([2, 3])).sum(Kind::Float).backward();
    let mut params2 = BTreeMap::new();
    params2.insert("p".to_string(), q.shallow_clone());
    tch::no_grad(|| p.grad().copy_(&q.grad()));
    adam.step(&params, 0.001, 0.9).unwrap();
    again.step(&params2, 0.001, 0.9).unwrap();
    assert!(p.detach().equal(&q.detach()), "{implementation}: an update after load_state differs from the uninterrupted one");
}

/// libtorch's global generator, which toy_params and set_grads seed: tests that use them run one
/// at a time.
static RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Parameters of many shapes (as a network has: conv kernels, biases, norms) with gradients.
fn toy_params(seed: i64) -> BTreeMap<String, Tensor> {
    tch::manual_seed(seed);
    let shapes: [&[i64]; 6] = [&[64, 3, 7, 7], &[64], &[128, 64, 3, 3], &[128], &[10, 512], &[1]];
    let mut out = BTreeMap::new();
    for (i, s) in shapes.iter().cycle().take(24).enumerate() {
        let p = Tensor::randn(*s, (Kind::Float, tch::Device::Cpu)).set_requires_grad(true);
        out.insert(format!("layer{i:02}"), p);
    }
    out
}

fn set_grads(params: &BTreeMap<String, Tensor>, step: i64) {
    tch::manual_seed(1000 + step);
    for p in params.values() {
        let g = Tensor::randn(p.size(), (Kind::Float, tch::Device::Cpu)) * 0.1;
        let mut grad = p.grad();
        if grad.defined() {
            tch::no_grad(|| grad.copy_(&g));
        } else {
            (p * &g).sum(Kind::Float).backward();
        }
    }
}

#[test]
fn the_fused_step_equals_the_per_tensor_step_and_their_checkpoints_interchange() {
    let _rng = RNG.lock().unwrap_or_else(|e| e.into_inner());
    let (fused, per_tensor) = (toy_params(7), toy_params(7));
    let mut a = Adam::with_impl(1e-4, AdamImpl::Fused);
    let mut b = Adam::with_impl(1e-4, AdamImpl::PerTensor);
    let s = OneCycle { max_lr: 3e-3, ..OneCycle::default() };
    let max_diff = |x: &BTreeMap<String, Tensor>, y: &BTreeMap<String, Tensor>| {
        x.iter().map(|(k, t)| (t.detach() - y[k].detach()).abs().max().double_value(&[])).fold(0.0, f64::max)
    };
    for i in 0..8 {
        set_grads(&fused, i);
        set_grads(&per_tensor, i);
        let (lr, b1) = s.at(i as usize, 8);
        a.step(&fused, lr, b1.unwrap()).unwrap();
        b.step(&per_tensor, lr, b1.unwrap()).unwrap();
        let d = max_diff(&fused, &per_tensor);
        assert!(d < 1e-6, "step {i}: fused and per-tensor parameters differ by {d}");
    }
    assert!(max_diff(&fused, &toy_params(7)) > 1e-3, "the parameters moved");
    // A fused run's checkpoint resumes per-tensor and the other way round, with equal steps.
    let (sa, sb): (BTreeMap<String, Tensor>, BTreeMap<String, Tensor>) = (a.state_tensors().into_iter().collect(), b.state_tensors().into_iter().collect());
    let mut a2 = Adam::with_impl(1e-4, AdamImpl::PerTensor);
    a2.load_state(&sa);
    let mut b2 = Adam::with_impl(1e-4, AdamImpl::Fused);
    b2.load_state(&sb);
    set_grads(&fused, 8);
    set_grads(&per_tensor, 8);
    a2.step(&fused, 1e-3, 0.9).unwrap();
    b2.step(&per_tensor, 1e-3, 0.9).unwrap();
    assert_eq!((a2.step, b2.step), (9, 9));
    let d = max_diff(&fused, &per_tensor);
    assert!(d < 1e-6, "after swapping implementations at resume: {d}");
}

#[test]
fn the_fused_step_on_channels_last_weights_equals_the_contiguous_step() {
    // Channels-last kernels (autograd gives their gradients the same layout), then state
    // restored from a contiguous checkpoint: the fused update must still be the per-tensor one
    // on the same values.
    use skelfuse_nn::compute::{in_format, MemoryFormat};
    let _rng = RNG.lock().unwrap_or_else(|e| e.into_inner());
    let (cl, plain) = (toy_params(9), toy_params(9));
    for p in cl.values() {
        if p.dim() == 4 {
            let mut p = p.shallow_clone();
            tch::no_grad(|| p.set_data(&in_format(&p, MemoryFormat::ChannelsLast).unwrap()));
            assert!(!p.is_contiguous());
        }
    }
    let mut a = Adam::with_impl(1e-4, AdamImpl::Fused);
    let mut b = Adam::with_impl(1e-4, AdamImpl::PerTensor);
    let max_diff = |x: &BTreeMap<String, Tensor>, y: &BTreeMap<String, Tensor>| {
        x.iter().map(|(k, t)| (t.detach() - y[k].detach()).abs().max().double_value(&[])).fold(0.0, f64::max)
    };
    for i in 0..4 {
        set_grads(&cl, i);
        set_grads(&plain, i);
        a.step(&cl, 1e-3, 0.9).unwrap();
        b.step(&plain, 1e-3, 0.9).unwrap();
        let d = max_diff(&cl, &plain);
        assert!(d < 1e-6, "step {i}: channels-last fused and contiguous per-tensor differ by {d}");
    }
    let saved: BTreeMap<String, Tensor> = a.state_tensors().into_iter().map(|(k, t)| (k, t.contiguous())).collect();
    let mut resumed = Adam::with_impl(1e-4, AdamImpl::Fused);
    resumed.load_state(&saved);
    set_grads(&cl, 4);
    set_grads(&plain, 4);
    resumed.step(&cl, 1e-3, 0.9).unwrap();
    b.step(&plain, 1e-3, 0.9).unwrap();
    let d = max_diff(&cl, &plain);
    assert!(d < 1e-6, "after resuming from contiguous state: {d}");
}

#[test]
fn shipped_configs_parse_and_validate_their_settings() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let mut n = 0;
    let mut paper = 0;
    let mut files = Vec::new();
    for d in [root.clone(), root.join("real"), root.join("paper")] {
        files.extend(std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().path()));
    }
    for p in files {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let in_paper = p.parent().is_some_and(|d| d.ends_with("paper"));
        if name.starts_with("sweep-") || (in_paper && !name.starts_with("base-")) {
            let s = skelfuse_nn::train::sweep::SweepConfig::from_toml(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            let runs = s.expand(None).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert!(!runs.is_empty());
            if in_paper {
                // The paper's protocol: at least five max LRs x 3 repeats per setup.
                assert!(s.max_lrs.len() >= 5 && s.seeds.len() >= 3, "{}", p.display());
                let sel = s.select.unwrap();
                for r in &runs {
                    assert_eq!(r.config.optim.epochs, 100, "{}", p.display());
                    let f = r.config.encoding.fusion;
                    let want = if f.uses_hands() { sel } else { sel.body_only() };
                    assert_eq!(r.config.data.select, Some(want), "{}", p.display());
                    assert_eq!(want.hand_dims.is_some(), f.uses_hands() && sel.hand_dims.is_some(), "{}", p.display());
                }
                paper += 1;
            }
        } else if p.extension().is_some_and(|x| x == "toml") {
            let mut cfg = skelfuse_nn::run::config::TrainConfig::from_toml(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            cfg.device = skelfuse_nn::run::config::DeviceChoice::Cpu;
            cfg.validate().unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 3);
    // Seven Table-1 cells x two models.
    assert_eq!(paper, 14);
}
