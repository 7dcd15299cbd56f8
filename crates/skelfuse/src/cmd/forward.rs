//! `skelfuse forward`: a checkpoint in eval mode on a tensor file (the parity tests' entry):
//! an image model on encoded images, or a graph model on skeleton sequences.

use crate::cli::{any_arch, fusion, graph_mode, AnyArch};
use anyhow::{bail, Context, Result};
use clap::Args;
use skelfuse_core::encode::Fusion;
use skelfuse_core::LayoutId;
use skelfuse_nn::models::gcn::{GcnConfig, GcnModel, GraphArch};
use skelfuse_nn::models::graph::GraphMode;
use skelfuse_nn::models::model::{classes_of, Model};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ForwardArgs {
    /// Architecture: an image model, or a graph model (stgcn, stgcn++, aagcn: MMAction2's
    /// STGCN, STGCN++ and AAGCN with GCNHead).
    #[arg(long, value_parser = any_arch())]
    pub arch: AnyArch,
    /// The state dict (the head size is taken from it). Image models: torchvision / timm
    /// names, a local file (safetensors, torch.save .pth, libtorch archive),
    /// hf-hub:ORG/NAME (or hf-hub:ORG/NAME@REVISION), a torchvision URL or torchvision:ARCH.WEIGHTS (downloaded
    /// into their caches). Graph models: an MMAction2 recognizer's (`backbone.*`,
    /// `cls_head.fc.*`), a local file.
    #[arg(long, value_name = "FILE|NAME")]
    pub weights: String,
    /// safetensors file with a tensor `input`: [batch, C, H, W] (C = 2 or 3) for an image model,
    /// [clips, persons, frames, joints, coordinates] for a graph model.
    #[arg(long)]
    pub input: PathBuf,
    /// Output safetensors file; gets a tensor `logits` [batch, classes].
    #[arg(long)]
    pub output: PathBuf,
    /// Image models: the fusion variant the input was encoded with (multi2/multi3 need one
    /// input per image: `input.0`, `input.1`, ...).
    #[arg(long, value_parser = fusion(), default_value = "body")]
    pub fusion: Fusion,
    /// Graph models: the skeleton's layout (a built-in name, `skelfuse layouts` lists them, or a
    /// layout file); ntu_25, coco_17 and openpose_coco_18 give MMAction2's nturgb+d, coco and
    /// openpose graphs.
    #[arg(long, value_parser = crate::cli::layout_arg)]
    pub layout: Option<LayoutId>,
    /// Graph models: both hands of this hand layout joined to --layout's wrists in one graph
    /// (the body's joints, then the left hand's, then the right hand's).
    #[arg(long, value_parser = crate::cli::layout_arg, requires = "layout")]
    pub hands: Option<LayoutId>,
    /// Graph models: how the adjacency is split (default: what MMAction2's configs give the
    /// model: stgcn_spatial for stgcn, spatial for stgcn++ and aagcn).
    #[arg(long, value_parser = graph_mode())]
    pub graph_mode: Option<GraphMode>,
}

pub fn run(a: ForwardArgs) -> Result<()> {
    let arch = match a.arch {
        AnyArch::Graph(g) => return run_graph(&a, g),
        AnyArch::Image(arch) => arch,
    };
    if a.layout.is_some() || a.graph_mode.is_some() {
        bail!("--layout, --hands and --graph-mode are for the graph models ({}); {arch} reads encoded images", GraphArch::NAMES.join(", "));
    }
    let fusion = a.fusion;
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
    let weights = skelfuse_nn::models::hub::resolve(&a.weights, arch)?;
    // Read once: the head gives the class count, then the model takes the tensors.
    let tensors = skelfuse_nn::models::weights::read(&weights)?;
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

/// A graph model on `[N, M, T, V, C]`.
fn run_graph(a: &ForwardArgs, arch: GraphArch) -> Result<()> {
    let graph = crate::cli::graph_of(arch, a.layout, a.hands)?;
    let tensors: std::collections::BTreeMap<String, tch::Tensor> =
        tch::Tensor::read_safetensors(&a.input).with_context(|| format!("reading {}", a.input.display()))?.into_iter().collect();
    let x = tensors
        .get("input")
        .ok_or_else(|| anyhow::anyhow!("{}: no tensor named input (has {})", a.input.display(), tensors.keys().cloned().collect::<Vec<_>>().join(", ")))?
        .to_kind(tch::Kind::Float);
    if x.dim() != 5 {
        bail!("{}: input has shape {:?}; expected [clips, persons, frames, joints, coordinates]", a.input.display(), x.size());
    }
    let weights = PathBuf::from(&a.weights);
    let w = skelfuse_nn::models::weights::read(&weights)?;
    let classes = skelfuse_nn::models::gcn::classes_of(&w, &weights)?;
    let s = x.size();
    let mut config = GcnConfig::new(arch, s[4], classes, s[1]);
    if let Some(m) = a.graph_mode {
        config.mode = m;
    }
    let mut model = GcnModel::new(config, &graph, tch::Device::Cpu)?;
    let report = model.load_read(&weights, w)?;
    let logits = tch::no_grad(|| model.forward_t(&x, false)).with_context(|| format!("{} on {}", arch, a.input.display()))?;
    tch::Tensor::write_safetensors(&[("logits", &logits)], &a.output).with_context(|| format!("writing {}", a.output.display()))?;
    println!(
        "{arch} on {} ({} joints, {}): {} tensors loaded ({} ignored), logits {:?} written to {}",
        graph.name,
        graph.num_node,
        model.net.config.mode,
        report.copied,
        report.ignored.len(),
        logits.size(),
        a.output.display()
    );
    Ok(())
}
