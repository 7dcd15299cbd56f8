//! `skelfuse bench-step`, `bench-pipeline`, `bench-stream`: timings as JSON on stdout.

use crate::cli::{adam_impl, arch, device, fusion, memory_format, precision, selection, RangeArg};
use anyhow::Result;
use clap::Args;
use clap::ValueEnum;
use skelfuse_core::encode::Fusion;
use skelfuse_core::synth::SynthConfig;
use skelfuse_data::synth::synthetic_dataset;
use skelfuse_data::Selection;
use skelfuse_nn::compute::MemoryFormat;
use skelfuse_nn::compute::Precision;
use skelfuse_nn::models::model::Arch;
use skelfuse_nn::models::model::Model;
use skelfuse_nn::run::config::DeviceChoice;
use skelfuse_nn::train::adam::AdamImpl;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct BenchStepArgs {
    /// An image model, or a graph model (stgcn, stgcn++, aagcn) with --layout.
    #[arg(long, value_parser = crate::cli::any_arch())]
    pub arch: crate::cli::AnyArch,
    /// Graph models: the skeleton's layout (a built-in name or a layout file).
    #[arg(long, value_parser = crate::cli::layout_arg)]
    pub layout: Option<skelfuse_core::LayoutId>,
    /// Graph models: both hands of this hand layout joined to --layout's wrists.
    #[arg(long, value_parser = crate::cli::layout_arg, requires = "layout")]
    pub hands: Option<skelfuse_core::LayoutId>,
    /// Graph models: frames per clip.
    #[arg(long, default_value_t = 100)]
    pub frames: i64,
    /// Graph models: persons per clip.
    #[arg(long, default_value_t = 2)]
    pub persons: i64,
    /// Input height and width.
    #[arg(long, default_value_t = 224)]
    pub size: i64,
    /// Input height if not square (e.g. a stacked image).
    #[arg(long)]
    pub height: Option<i64>,
    #[arg(long, default_value_t = 8)]
    pub batch: i64,
    #[arg(long, default_value_t = 3)]
    pub channels: i64,
    /// Images per sample (2 or 3: multi-image Swin).
    #[arg(long, default_value_t = 1)]
    pub images: usize,
    /// Timed steps (after one warm-up step).
    #[arg(long, default_value_t = 5)]
    pub steps: usize,
    #[arg(long, value_parser = device(), default_value = "auto")]
    pub device: DeviceChoice,
    /// The Adam step: one fused libtorch call, or tch ops per parameter tensor.
    #[arg(long, value_parser = adam_impl(), default_value = "fused")]
    pub adam: AdamImpl,
    /// Precision of the forward pass (bf16: autocast, where the device has native bfloat16).
    #[arg(long, value_parser = precision(), default_value = "fp32")]
    pub precision: Precision,
    /// Memory format of the input and the convolution weights.
    #[arg(long, value_parser = memory_format(), default_value = "contiguous")]
    pub memory_format: MemoryFormat,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PipelineTask {
    /// Clips/s of encoding the training split, clip by clip on one thread (dataset loaded first).
    Encode,
    /// One epoch's input pipeline: open the dataset, encode the training split, shuffle, batch.
    Input,
}

#[derive(Debug, Args)]
pub struct BenchPipelineArgs {
    #[arg(long, value_enum)]
    pub task: PipelineTask,
    /// Dataset directory.
    #[arg(long)]
    pub data: PathBuf,
    /// Fusion variant.
    #[arg(long, value_parser = fusion(), default_value = "body")]
    pub fusion: Fusion,
    /// Model input size.
    #[arg(long, default_value_t = 224)]
    pub size: usize,
    #[arg(long, value_enum, default_value_t = RangeArg::Byte)]
    pub range: RangeArg,
    /// Views to encode (default: the dataset's default for the fusion).
    #[arg(long, value_parser = selection())]
    pub select: Option<Selection>,
    /// Batch size (input task).
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Encoding threads of the input task (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Timed passes (median reported).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
}

#[derive(Debug, Args)]
pub struct BenchStreamArgs {
    #[arg(long, value_parser = arch())]
    pub arch: Arch,
    /// Model input size.
    #[arg(long, default_value_t = 224)]
    pub size: usize,
    /// Fusion variant.
    #[arg(long, value_parser = fusion(), default_value = "body")]
    pub fusion: Fusion,
    /// Frames per window.
    #[arg(long, default_value_t = 48)]
    pub window: usize,
    /// Timed windows (after one warm-up).
    #[arg(long, default_value_t = 30)]
    pub windows: usize,
    /// Value range (byte for ResNet, unit for Swin).
    #[arg(long, value_enum, default_value_t = RangeArg::Byte)]
    pub range: RangeArg,
    /// Write OUT.weights.safetensors (the model, torchvision/timm names) and OUT.input.safetensors.
    #[arg(long)]
    pub save: Option<PathBuf>,
}

pub fn step(a: BenchStepArgs) -> Result<()> {
    let device = a.device.resolve()?;
    let arch = match a.arch {
        crate::cli::AnyArch::Graph(g) => {
            let graph = crate::cli::graph_of(g, a.layout, a.hands)?;
            let t = skelfuse_nn::train::bench::graph_train_steps(g, &graph, device, a.batch, a.persons, a.frames, a.channels, a.steps.max(1), a.adam)?;
            println!("{}", crate::alloc::with_allocator(&t)?);
            return Ok(());
        }
        crate::cli::AnyArch::Image(arch) => arch,
    };
    if a.layout.is_some() {
        anyhow::bail!("--layout and --hands are for the graph models; {arch} reads images");
    }
    let t = skelfuse_nn::train::bench::train_steps(
        arch,
        device,
        a.batch,
        a.channels,
        a.height.unwrap_or(a.size),
        a.size,
        a.images,
        a.steps.max(1),
        a.adam,
        a.precision,
        a.memory_format,
    )?;
    println!("{}", crate::alloc::with_allocator(&t)?);
    Ok(())
}

pub fn pipeline(a: BenchPipelineArgs) -> Result<()> {
    let range = a.range.into();
    let t = match a.task {
        PipelineTask::Encode => skelfuse_nn::train::bench::encode_throughput(&a.data, a.fusion, a.size, range, a.select, a.repeats.max(1))?,
        PipelineTask::Input => skelfuse_nn::train::bench::input_epoch(&a.data, a.fusion, a.size, range, a.select, a.batch.max(1), a.threads, a.repeats.max(1))?,
    };
    println!("{}", crate::alloc::with_allocator(&t)?);
    Ok(())
}

pub fn stream(a: BenchStreamArgs) -> Result<()> {
    let ds = synthetic_dataset(&SynthConfig { seed: 0, persons: 3, clips_per_class: 1, ..SynthConfig::default() })?;
    let mut cfg = super::builtin_config();
    cfg.encoding.fusion = a.fusion;
    cfg.encoding.size = a.size;
    cfg.encoding.range = a.range.into();
    let enc = skelfuse_nn::run::encoder::encoder_state(&cfg, &ds)?;
    tch::manual_seed(0);
    let model = Model::for_encoder(a.arch, &enc, tch::Device::Cpu, skelfuse_nn::models::init::InitRule::Tch)?;
    let (t, input) = skelfuse_nn::train::bench::window_latency(&model, &enc, &ds, a.window, a.windows.max(1))?;
    if let Some(out) = &a.save {
        let vars: Vec<(String, tch::Tensor)> = model.vs.variables().into_iter().collect();
        let refs: Vec<(&str, &tch::Tensor)> = vars.iter().map(|(k, v)| (k.as_str(), v)).collect();
        tch::Tensor::write_safetensors(&refs, format!("{}.weights.safetensors", out.display()))?;
        let names: Vec<String> = (0..input.len()).map(|i| if input.len() == 1 { "input".into() } else { format!("input.{i}") }).collect();
        let refs: Vec<(&str, &tch::Tensor)> = names.iter().map(String::as_str).zip(input.iter()).collect();
        tch::Tensor::write_safetensors(&refs, format!("{}.input.safetensors", out.display()))?;
    }
    println!("{}", crate::alloc::with_allocator(&t)?);
    Ok(())
}
