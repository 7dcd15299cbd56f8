//! `skelfuse forward`: a checkpoint in eval mode on a tensor file (the parity tests' entry).

use crate::cli::{arch, fusion};
use anyhow::{bail, Context, Result};
use clap::Args;
use skelfuse_core::encode::Fusion;
use skelfuse_nn::model::Arch;
use skelfuse_nn::model::{classes_of, Model};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ForwardArgs {
    /// Architecture.
    #[arg(long, value_parser = arch())]
    pub arch: Arch,
    /// torchvision / timm state dict (the head size is taken from it): a local file
    /// (safetensors, torch.save .pth, libtorch archive), hf-hub:ORG/NAME[@REVISION], a
    /// torchvision URL or torchvision:ARCH.WEIGHTS (downloaded into their caches).
    #[arg(long, value_name = "FILE|NAME")]
    pub weights: String,
    /// safetensors file with a tensor `input` [batch, C, H, W] (C = 2 or 3).
    #[arg(long)]
    pub input: PathBuf,
    /// Output safetensors file; gets a tensor `logits` [batch, classes].
    #[arg(long)]
    pub output: PathBuf,
    /// Fusion variant the input was encoded with (multi2/multi3 need one input per image:
    /// `input.0`, `input.1`, ...).
    #[arg(long, value_parser = fusion(), default_value = "body")]
    pub fusion: Fusion,
}

pub fn run(a: ForwardArgs) -> Result<()> {
    let (arch, fusion) = (a.arch, a.fusion);
    let n_images = fusion.image_names().len();
    let tensors: std::collections::BTreeMap<String, tch::Tensor> =
        tch::Tensor::read_safetensors(&a.input).with_context(|| format!("reading {}", a.input.display()))?.into_iter().collect();
    let names: Vec<String> = if n_images == 1 { vec!["input".into()] } else { (0..n_images).map(|i| format!("input.{i}")).collect() };
    let mut inputs = Vec::new();
    for n in &names {
        let t = tensors
            .get(n)
            .ok_or_else(|| anyhow::anyhow!("{}: no tensor named {n} (has {})", a.input.display(), tensors.keys().cloned().collect::<Vec<_>>().join(", ")))?;
        if t.dim() != 4 {
            bail!("{}: {n} has shape {:?}; expected [batch, channels, height, width]", a.input.display(), t.size());
        }
        inputs.push(t.to_kind(tch::Kind::Float));
    }
    let weights = skelfuse_nn::hub::resolve(&a.weights, arch)?;
    // Read once: the head gives the class count, then the model takes the tensors.
    let tensors = skelfuse_nn::weights::read(&weights)?;
    let classes = classes_of(&tensors, &weights, arch)?;
    let mut model = Model::new(arch, inputs[0].size()[1], classes, n_images, tch::Device::Cpu)?;
    let report = model.load_read(&weights, tensors)?;
    let logits = tch::no_grad(|| model.forward_t(&inputs, false))?;
    tch::Tensor::write_safetensors(&[("logits", &logits)], &a.output).with_context(|| format!("writing {}", a.output.display()))?;
    println!(
        "{arch}: {} tensors loaded ({} adapted, {} ignored), logits {:?} written to {}",
        report.copied,
        report.adapted.len(),
        report.ignored.len(),
        logits.size(),
        a.output.display()
    );
    Ok(())
}
