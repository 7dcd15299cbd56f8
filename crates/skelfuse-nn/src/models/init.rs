//! Fresh weights as the PyTorch stack draws them: torchvision's ResNet and timm's SwinV2 rules,
//! applied by parameter name after a model is built ([`InitRule::Pytorch`]; tch's own layer
//! defaults, [`InitRule::Tch`], differ: Kaiming uniform with fan-in for every convolution and
//! linear layer, uniform(0, 1) batch-norm scales).
//!
//! - **ResNet** (torchvision `ResNet.__init__`, `zero_init_residual = False`): every
//!   convolution `kaiming_normal_(mode="fan_out", nonlinearity="relu")` (std
//!   `sqrt(2 / (out_channels * kh * kw))`), whatever its input channels (the 2-channel stem
//!   too); batch-norm scale 1, shift 0; the classifier `fc` keeps PyTorch's `nn.Linear`
//!   default, weight and bias uniform in `+-1 / sqrt(in_features)`.
//! - **SwinV2** (timm `SwinTransformerV2.init_weights`): every linear layer (attention `qkv`
//!   and `proj`, the position-bias MLP `cpb_mlp`, the MLP, patch merging, `head.fc`) a normal
//!   of std 0.02 truncated to `[-2, 2]`, biases 0; the patch-embedding convolution PyTorch's
//!   `nn.Conv2d` default (weight and bias uniform in `+-1 / sqrt(in_channels * 16)`, the same
//!   for each image's convolution of the multi-image embeddings); layer norms scale 1, shift 0,
//!   except every block's post-norms `norm1` and `norm2`, which start at scale 0 and shift 0
//!   (timm's `_init_respostnorm`: each block starts as the identity); `logit_scale` ln 10,
//!   `q_bias` and `v_bias` 0.
//! - **Graph models** (MMAction2 1.2's `init_weights`, its modules' `init_cfg`): `unit_tcn`
//!   (every temporal convolution and residual) Kaiming normal with fan-out, bias 0, batch norm
//!   1 and 0; `GCNHead`'s linear layer a normal of std 0.01, bias 0; `unit_aagcn` Kaiming
//!   fan-out for its convolutions but `conv_d` (MMAction2's `ConvBranch`: std
//!   `sqrt(2 / (out * in * kh * subsets))`), batch norms 1 and 0 but `bn` 1e-6, attention
//!   `conv_ta` 0, `conv_sa` Xavier normal, `fc1c` Kaiming normal with fan-in, `fc2c` 0; every
//!   layer no `init_cfg` names (`unit_gcn`'s, `mstcn`'s own, the data batch norm) PyTorch's
//!   layer defaults; the graph's `A`, `PA` and `alpha` as built.
//!
//! Variables are visited in name order, so a seed (`tch::manual_seed`) gives the same weights
//! on every run. A variable no rule names is an error: every parameter has its rule.

use crate::error::{NnError, Result};
pub use crate::models::settings::InitRule;
use std::collections::BTreeMap;
use tch::nn::VarStore;
use tch::Tensor;

/// How one variable is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Rule {
    /// Left as built (batch-norm running statistics: mean 0, variance 1).
    Keep,
    Const(f64),
    Normal(f64),
    /// Normal of this std, truncated to `[lo, hi]` (absolute bounds).
    TruncNormal(f64, f64, f64),
    /// Uniform in `[-b, b]`.
    Uniform(f64),
}

fn kaiming_fan_out(size: &[i64]) -> Rule {
    let fan_out: i64 = size[0] * size[2..].iter().product::<i64>();
    Rule::Normal((2.0 / fan_out as f64).sqrt())
}

/// PyTorch's `nn.Linear` / `nn.Conv2d` default bound for a weight of `size` (also its bias'):
/// `kaiming_uniform_(a = sqrt(5))`, which is `1 / sqrt(fan_in)`.
fn torch_default(size: &[i64]) -> Rule {
    let fan_in: i64 = size[1..].iter().product();
    Rule::Uniform(1.0 / (fan_in as f64).sqrt())
}

fn resnet_rule(name: &str, size: &[i64], weights: &BTreeMap<String, Vec<i64>>) -> Option<Rule> {
    if name.ends_with("running_mean") || name.ends_with("running_var") || name.ends_with("num_batches_tracked") {
        return Some(Rule::Keep);
    }
    if name == "fc.weight" {
        return Some(torch_default(size));
    }
    if name == "fc.bias" {
        return weights.get("fc.weight").map(|w| torch_default(w));
    }
    let is_bn = |m: &str| m.starts_with("bn") || m.contains(".bn") || m.ends_with("downsample.1");
    match name.rsplit_once('.') {
        Some((_, "weight")) if size.len() == 4 => Some(kaiming_fan_out(size)),
        Some((m, "weight")) if is_bn(m) => Some(Rule::Const(1.0)),
        Some((m, "bias")) if is_bn(m) => Some(Rule::Const(0.0)),
        _ => None,
    }
}

fn swin_rule(name: &str, size: &[i64], weights: &BTreeMap<String, Vec<i64>>) -> Option<Rule> {
    let (module, leaf) = name.rsplit_once('.').unwrap_or(("", name));
    match leaf {
        "logit_scale" => return Some(Rule::Const(10f64.ln())),
        "q_bias" | "v_bias" => return Some(Rule::Const(0.0)),
        _ => {}
    }
    if module.starts_with("patch_embed.proj") {
        return match leaf {
            "weight" => Some(torch_default(size)),
            "bias" => weights.get(&format!("{module}.weight")).map(|w| torch_default(w)),
            _ => None,
        };
    }
    let last = module.rsplit('.').next().unwrap_or(module);
    if last.starts_with("norm") {
        // A block's post-norms start at zero (layers.{s}.blocks.{b}.norm1 / norm2).
        let post = module.contains(".blocks.") && (last == "norm1" || last == "norm2");
        return match leaf {
            "weight" => Some(Rule::Const(if post { 0.0 } else { 1.0 })),
            "bias" => Some(Rule::Const(0.0)),
            _ => None,
        };
    }
    match leaf {
        "weight" if size.len() == 2 => Some(Rule::TruncNormal(0.02, -2.0, 2.0)),
        "bias" if size.len() == 1 => Some(Rule::Const(0.0)),
        _ => None,
    }
}

/// MMAction2's rules for its graph models (see the module docs), by parameter name; `aagcn`
/// says whether the graph units are `unit_aagcn`.
fn gcn_rule(name: &str, size: &[i64], weights: &BTreeMap<String, Vec<i64>>, aagcn: bool) -> Option<Rule> {
    let (module, leaf) = name.rsplit_once('.').unwrap_or(("", name));
    if matches!(leaf, "running_mean" | "running_var" | "num_batches_tracked" | "A" | "PA" | "alpha") {
        return Some(Rule::Keep);
    }
    let constant = |w: f64| Some(Rule::Const(if leaf == "weight" { w } else { 0.0 }));
    // PyTorch's layer default: weight and bias uniform in +-1 / sqrt(the weight's fan-in).
    let default = || weights.get(&format!("{module}.weight")).map(|w| torch_default(w));
    let kaiming_out = || Some(if leaf == "weight" { kaiming_fan_out(size) } else { Rule::Const(0.0) });
    if module == "cls_head.fc" {
        return Some(if leaf == "weight" { Rule::Normal(0.01) } else { Rule::Const(0.0) });
    }
    if module == "backbone.data_bn" {
        return constant(1.0);
    }
    // backbone.gcn.{i}.{gcn | tcn | residual}[.inner]
    let rest = module.strip_prefix("backbone.gcn.")?.split_once('.')?.1;
    let (unit, inner) = rest.split_once('.').unwrap_or((rest, ""));
    let bn = inner == "bn" || inner.ends_with(".1") || inner == "transform.0";
    match (unit, inner) {
        // unit_tcn: every residual, and tcn where it is one (ST-GCN, AAGCN).
        ("residual" | "tcn", "conv") => kaiming_out(),
        ("residual" | "tcn", "bn") => constant(1.0),
        // mstcn (ST-GCN++): its branches' unit_tcn, the rest PyTorch's defaults.
        ("tcn", m) if m.ends_with(".3.conv") => kaiming_out(),
        ("tcn", _) if bn => constant(1.0),
        ("tcn", _) => default(),
        // unit_gcn (ST-GCN, ST-GCN++): PyTorch's defaults throughout.
        ("gcn", _) if !aagcn => {
            if bn {
                constant(1.0)
            } else {
                default()
            }
        }
        // unit_aagcn.
        ("gcn", "bn") => constant(1e-6),
        ("gcn", "down.1") => constant(1.0),
        ("gcn", m) if m.starts_with("conv_d.") => {
            Some(if leaf == "weight" { Rule::Normal((2.0 / (size[0] * size[1] * size[2] * 3) as f64).sqrt()) } else { Rule::Const(0.0) })
        }
        ("gcn", "conv_ta" | "fc2c") => Some(Rule::Const(0.0)),
        ("gcn", "conv_sa") => Some(if leaf == "weight" {
            let receptive: i64 = size[2..].iter().product();
            Rule::Normal((2.0 / ((size[0] + size[1]) * receptive) as f64).sqrt())
        } else {
            Rule::Const(0.0)
        }),
        ("gcn", "fc1c") => Some(if leaf == "weight" { Rule::Normal((2.0 / size[1] as f64).sqrt()) } else { Rule::Const(0.0) }),
        ("gcn", _) => kaiming_out(),
        _ => None,
    }
}

fn draw(t: &mut Tensor, rule: Rule) {
    match rule {
        Rule::Keep => {}
        Rule::Const(c) => {
            let _ = t.fill_(c);
        }
        Rule::Normal(std) => {
            let _ = t.normal_(0.0, std);
        }
        Rule::Uniform(b) => {
            let _ = t.uniform_(-b, b);
        }
        Rule::TruncNormal(std, lo, hi) => {
            // Inverse CDF: uniform between the bounds' CDF values (mapped to [-1, 1]), erfinv,
            // scaled, then clamped against the end points' rounding.
            let cdf = |x: f64| 0.5 * (1.0 + libm::erf(x / std / std::f64::consts::SQRT_2));
            let _ = t.uniform_(2.0 * cdf(lo) - 1.0, 2.0 * cdf(hi) - 1.0);
            let _ = t.erfinv_();
            let _ = t.g_mul_scalar_(std * std::f64::consts::SQRT_2);
            let _ = t.clamp_(lo, hi);
        }
    }
}

/// Which rules a model's variables follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheme {
    Torchvision,
    Timm,
    /// MMAction2's graph models; `aagcn`: the graph units are `unit_aagcn`.
    Mmaction2 {
        aagcn: bool,
    },
}

/// Redraws every variable of `vs` by `scheme`'s rules (see the module docs).
pub fn apply(vs: &VarStore, scheme: Scheme) -> Result<()> {
    let vars: BTreeMap<String, Tensor> = vs.variables().into_iter().collect();
    let sizes: BTreeMap<String, Vec<i64>> = vars.iter().map(|(k, v)| (k.clone(), v.size())).collect();
    tch::no_grad(|| {
        for (name, var) in &vars {
            let size = &sizes[name];
            let rule = match scheme {
                Scheme::Torchvision => resnet_rule(name, size, &sizes),
                Scheme::Timm => swin_rule(name, size, &sizes),
                Scheme::Mmaction2 { aagcn } => gcn_rule(name, size, &sizes, aagcn),
            };
            let rule = rule.ok_or_else(|| NnError::Config(format!("no {scheme:?} initialization rule for {name} {size:?}")))?;
            draw(&mut var.shallow_clone(), rule);
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncated_normal_stays_within_its_bounds() {
        tch::manual_seed(0);
        let mut t = Tensor::zeros([100_000], (tch::Kind::Float, tch::Device::Cpu));
        draw(&mut t, Rule::TruncNormal(1.0, -0.5, 1.0));
        assert!(t.min().double_value(&[]) >= -0.5 && t.max().double_value(&[]) <= 1.0);
        // Mean of N(0, 1) truncated to [-0.5, 1]: (phi(-0.5) - phi(1)) / (Phi(1) - Phi(-0.5)).
        let phi = |x: f64| (-x * x / 2.0).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let cdf = |x: f64| 0.5 * (1.0 + libm::erf(x / std::f64::consts::SQRT_2));
        let want = (phi(-0.5) - phi(1.0)) / (cdf(1.0) - cdf(-0.5));
        let got = t.mean(tch::Kind::Double).double_value(&[]);
        assert!((got - want).abs() < 0.01, "mean {got}, want {want}");
    }
}
