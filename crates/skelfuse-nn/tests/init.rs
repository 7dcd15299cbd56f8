//! Fresh weights with `init = "pytorch"` against torchvision's, timm's and MMAction2's: per parameter, the mean, standard deviation
//! and kurtosis over three seeds of skelfuse's models against those of torchvision's resnet18 /
//! resnet50 and timm's swinv2_tiny_window8_256 built by `tests/fixtures/make_init_stats.py`
//! (run here with SKELFUSE_PYTHON), within a few standard errors of the two samples; the
//! moments are those of the values within 8 robust sigmas of the median, as the script
//! computes them (float32 puts rare values of timm's truncated normal 100 sigmas out, on both
//! sides). A wrong
//! rule fails: fan-in for fan-out (a factor of sqrt(2) or more wherever the two differ), tch's
//! Kaiming uniform for a normal of the same spread (kurtosis 1.8 against 3), tch's linear
//! default for timm's std 0.02 or PyTorch's default, a post-norm scale of 1 for 0.

use serde_json::Value;
use skelfuse_nn::models::init::InitRule;
use skelfuse_nn::models::model::{Arch, Model};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use tch::{Device, Kind, Tensor};

fn references() -> Option<&'static Path> {
    static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();
    DIR.get_or_init(|| {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/make_init_stats.py");
        skelfuse_core::testing::run_reference_script(&script, &Path::new(env!("CARGO_TARGET_TMPDIR")).join("init"))
    })
    .as_deref()
}

#[derive(Debug, Clone, Copy)]
struct Stats {
    n: f64,
    mean: f64,
    std: f64,
    kurtosis: f64,
    /// Fraction of the values left out as beyond 8 robust sigmas.
    outside: f64,
}

/// make_init_stats.py's `moments`: the values within 8 robust sigmas (interquartile range /
/// 1.349) of the median, their count, mean, std and kurtosis, and the fraction left out.
fn stats_of(x: &Tensor) -> Stats {
    let x = x.to_kind(Kind::Double);
    let total = x.numel() as i64;
    let (s, _) = x.sort(0, false);
    let at = |i: i64| s.double_value(&[i]);
    let median = at(total / 2);
    let sigma = (at(3 * total / 4) - at(total / 4)) / 1.349;
    let kept = if sigma > 0.0 { x.masked_select(&(&x - median).abs().le(8.0 * sigma)) } else { x };
    let n = kept.numel() as f64;
    let mean = kept.mean(Kind::Double).double_value(&[]);
    let c = &kept - mean;
    let var = c.square().mean(Kind::Double).double_value(&[]);
    let m4 = c.pow_tensor_scalar(4).mean(Kind::Double).double_value(&[]);
    Stats { n, mean, std: var.sqrt(), kurtosis: if var > 0.0 { m4 / (var * var) } else { 0.0 }, outside: 1.0 - n / total as f64 }
}

/// skelfuse's fresh variables of `arch`, pooled over `seeds`, by name (a graph model on the
/// coco_17 graph, which is MMAction2's `coco`).
fn fresh(arch: Arch, in_channels: i64, images: usize, seeds: &[i64]) -> BTreeMap<String, Stats> {
    let mut pooled: BTreeMap<String, Vec<Tensor>> = BTreeMap::new();
    for &seed in seeds {
        tch::manual_seed(seed);
        let model = match arch.graph() {
            Some(g) => {
                let graph = skelfuse_nn::models::graph::Graph::of_layout(skelfuse_core::LayoutId::Coco17).unwrap();
                Model::graph(g, &graph, g.default_mode(), in_channels, 7, Device::Cpu, InitRule::Pytorch).unwrap()
            }
            None => Model::with_init(arch, in_channels, 7, images, Device::Cpu, InitRule::Pytorch).unwrap(),
        };
        for (k, v) in model.vs.variables() {
            pooled.entry(k).or_default().push(v.detach().flatten(0, -1));
        }
    }
    pooled.into_iter().map(|(k, v)| (k, stats_of(&Tensor::cat(&v, 0)))).collect()
}

fn reference(model: &str) -> Option<(BTreeMap<String, Stats>, Vec<i64>)> {
    let dir = references()?;
    let v: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("init_stats.json")).unwrap()).unwrap();
    eprintln!("reference: {}", v["versions"]);
    let seeds: Vec<i64> = serde_json::from_value(v["seeds"].clone()).unwrap();
    let m = v["models"][model].as_object().unwrap();
    let f = |e: &Value, k: &str| e[k].as_f64().unwrap();
    let s = m
        .iter()
        .map(|(k, e)| (k.clone(), Stats { n: f(e, "n"), mean: f(e, "mean"), std: f(e, "std"), kurtosis: f(e, "kurtosis"), outside: f(e, "outside") }))
        .collect();
    Some((s, seeds))
}

/// `got` (skelfuse's `name`) against `want` within the two samples' standard errors.
fn close(name: &str, got: Stats, want: Stats) -> Result<(), String> {
    let spread = got.std.max(want.std);
    // Standard errors of a sample mean, std and kurtosis (normal-theory bounds, generous for the
    // lighter-tailed uniform), for both samples together.
    let se = |n_a: f64, n_b: f64| (1.0 / n_a + 1.0 / n_b).sqrt();
    let (n_a, n_b) = (got.n, want.n);
    let tol_mean = 6.0 * spread * se(n_a, n_b) + 1e-7;
    let tol_std = 6.0 * spread * se(2.0 * n_a, 2.0 * n_b) + 1e-7;
    // Only float32's rare end values of a truncated normal lie beyond 8 robust sigmas.
    if got.outside > 1e-4 || want.outside > 1e-4 {
        return Err(format!("{name}: {:.2e} of the values beyond 8 robust sigmas, reference {:.2e}", got.outside, want.outside));
    }
    if (got.mean - want.mean).abs() > tol_mean {
        return Err(format!("{name}: mean {:.6} against {:.6} (tolerance {tol_mean:.2e})", got.mean, want.mean));
    }
    if (got.std - want.std).abs() > tol_std {
        return Err(format!("{name}: std {:.6} against {:.6} (tolerance {tol_std:.2e})", got.std, want.std));
    }
    // Kurtosis tells a normal (3) from a uniform (1.8) where there are enough values.
    if n_a.min(n_b) >= 2000.0 && want.std > 0.0 {
        let tol_k = 8.0 * (24.0f64).sqrt() * se(n_a, n_b);
        if (got.kurtosis - want.kurtosis).abs() > tol_k {
            return Err(format!("{name}: kurtosis {:.3} against {:.3} (tolerance {tol_k:.3})", got.kurtosis, want.kurtosis));
        }
    }
    Ok(())
}

/// Every variable of skelfuse's `arch` against the reference model's tensor `map(name)`; every
/// reference tensor has a counterpart.
fn compare(arch: Arch, model: &str, images: usize, map: &dyn Fn(&str) -> String) {
    let Some((want, seeds)) = reference(model) else { return };
    let got = fresh(arch, 3, images, &seeds);
    let mut errors = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for (name, g) in &got {
        let key = map(name);
        match want.get(&key) {
            Some(w) => {
                seen.insert(key);
                if let Err(e) = close(name, *g, *w) {
                    errors.push(e);
                }
            }
            None => errors.push(format!("{name}: no reference tensor {key}")),
        }
    }
    for k in want.keys().filter(|k| !seen.contains(*k)) {
        errors.push(format!("reference {k}: no skelfuse variable"));
    }
    eprintln!("{model} ({images} image(s)): {} variables compared", got.len());
    assert!(errors.is_empty(), "{model}: {} of {} variables differ:\n{}", errors.len(), got.len(), errors.join("\n"));
}

#[test]
fn resnet18_starts_as_torchvision_resnet18() {
    compare(Arch::Resnet18, "resnet18", 1, &|n| n.to_string());
}

#[test]
fn resnet50_starts_as_torchvision_resnet50() {
    compare(Arch::Resnet50, "resnet50", 1, &|n| n.to_string());
}

#[test]
fn swinv2_t_starts_as_timm_swinv2_tiny() {
    compare(Arch::Swinv2T, "swinv2_t", 1, &|n| n.to_string());
}

/// MMAction2's graph models after `init_weights()`: unit_tcn's Kaiming fan-out, the head's
/// std 0.01, AAGCN's branch, attention and 1e-6 rules, PyTorch's defaults elsewhere.
#[test]
fn graph_models_start_as_mmaction2s() {
    compare(Arch::Stgcn, "stgcn", 1, &|n| n.to_string());
    compare(Arch::StgcnPlusPlus, "stgcn++", 1, &|n| n.to_string());
    compare(Arch::Aagcn, "aagcn", 1, &|n| n.to_string());
}

/// The multi-image embeddings' convolutions (`patch_embed.proj.{i}`) each draw as timm's one
/// patch-embedding convolution does: PyTorch's default depends only on the input channels.
#[test]
fn multi_image_embeddings_start_as_the_single_one() {
    compare(Arch::Swinv2T, "swinv2_t", 3, &|n| match n.strip_prefix("patch_embed.proj.") {
        Some(rest) => format!("patch_embed.proj.{}", rest.split_once('.').map_or(rest, |(_, leaf)| leaf)),
        None => n.to_string(),
    });
}

/// A 2-channel ResNet's stem follows torchvision's rule for every convolution (normal, std
/// sqrt(2 / fan_out), fan_out = 64 x 7 x 7 whatever the input channels); a 2-channel SwinV2's
/// patch embedding PyTorch's default for its 32 input values (uniform in +-1/sqrt(32)).
#[test]
fn two_channel_stems_follow_the_same_rules() {
    let s = fresh(Arch::Resnet18, 2, 1, &[0, 1, 2]);
    let stem = s["conv1.weight"];
    let want = (2.0f64 / (64.0 * 49.0)).sqrt();
    assert!((stem.std / want - 1.0).abs() < 0.03 && (stem.kurtosis - 3.0).abs() < 0.15, "{stem:?}, want std {want}");
    let s = fresh(Arch::Swinv2T, 2, 1, &[0, 1, 2]);
    let proj = s["patch_embed.proj.weight"];
    let bound = 1.0 / 32f64.sqrt();
    assert!((proj.std / (bound / 3f64.sqrt()) - 1.0).abs() < 0.03 && (proj.kurtosis - 1.8).abs() < 0.1, "{proj:?}, want uniform +-{bound}");
}

/// A checkpoint's 3-channel first convolution adapts to 2 channels as timm's
/// `adapt_input_conv` does (the first two input channels, scaled by 3 / 2).
#[test]
fn two_channel_adaptation_is_timms() {
    let Some(dir) = references() else { return };
    let t: BTreeMap<String, Tensor> = Tensor::read_safetensors(dir.join("adapt.safetensors")).unwrap().into_iter().collect();
    let ours = skelfuse_nn::models::weights::adapt_in_channels(&t["weight"], &[96, 2, 4, 4]).unwrap();
    let diff = (&ours - &t["adapted"]).abs().max().double_value(&[]);
    assert!(diff <= 1e-6, "max abs diff {diff} from timm's adapt_input_conv");
}

/// The same seed gives the same weights (variables are drawn in name order).
#[test]
fn a_seed_gives_the_same_weights() {
    let draw = || {
        tch::manual_seed(7);
        let m = Model::with_init(Arch::Swinv2T, 3, 5, 1, Device::Cpu, InitRule::Pytorch).unwrap();
        let v: BTreeMap<String, Tensor> = m.vs.variables().into_iter().collect();
        v
    };
    let (a, b) = (draw(), draw());
    for (k, t) in &a {
        assert!(t.equal(&b[k]), "{k} differs between two builds with seed 7");
    }
}
