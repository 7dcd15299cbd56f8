//! Timing of training steps on random input, for the device check and benchmarks.

use crate::compute::{MemoryFormat, Precision};
use crate::error::Result;
use crate::models::model::{Arch, Model};
use crate::train::adam::{Adam, AdamImpl};
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

#[derive(Debug, Clone, Serialize)]
pub struct StepTiming {
    pub arch: Arch,
    pub device: String,
    pub batch: i64,
    pub height: i64,
    pub width: i64,
    pub images: usize,
    pub steps: usize,
    pub adam: AdamImpl,
    pub precision: Precision,
    pub memory_format: MemoryFormat,
    /// Median seconds per training step (forward, backward, Adam update), after one warm-up
    /// (the upper one of an even count, as `bench/reference.py` takes it).
    pub step_s_median: f64,
    /// Seconds of each timed step, in order.
    pub step_s: Vec<f64>,
    /// Median seconds of the Adam update alone (within the step).
    pub adam_s_median: f64,
    pub images_per_s: f64,
}

/// `steps` training steps (after one warm-up) of the trainable variables of `vs` with the loss
/// `loss` computes: each step's seconds, their median, and the median of the Adam update alone.
fn time_steps(vs: &tch::nn::VarStore, device: Device, steps: usize, adam: AdamImpl, loss: impl Fn() -> Result<Tensor>) -> Result<(Vec<f64>, f64, f64)> {
    let params: BTreeMap<String, Tensor> = vs.variables().into_iter().filter(|(_, t)| t.requires_grad()).collect();
    let mut opt = Adam::with_impl(0.0, adam);
    let sync = || {
        if device.is_cuda() {
            tch::Cuda::synchronize(0);
        }
    };
    let (mut times, mut adam_times) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
    for i in 0..=steps {
        let t0 = Instant::now();
        for p in params.values() {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
        let l = loss()?;
        l.backward();
        sync();
        let ta = Instant::now();
        opt.step(&params, 1e-4, 0.9)?;
        sync();
        let adam_s = ta.elapsed().as_secs_f64();
        let _ = l.double_value(&[]);
        if i > 0 {
            times.push(t0.elapsed().as_secs_f64());
            adam_times.push(adam_s);
        }
    }
    let (med, adam_med) = (median(times.clone()), median(adam_times));
    Ok((times, med, adam_med))
}

/// Times `steps` training steps of `arch` on random `[batch, channels, height, width]` input.
#[allow(clippy::too_many_arguments)]
pub fn train_steps(
    arch: Arch,
    device: Device,
    batch: i64,
    channels: i64,
    height: i64,
    width: i64,
    images: usize,
    steps: usize,
    adam: AdamImpl,
    precision: Precision,
    memory_format: MemoryFormat,
) -> Result<StepTiming> {
    tch::manual_seed(0);
    let mut model = Model::new(arch, channels, 10, images, device)?;
    model.set_compute(precision, memory_format)?;
    let xs: Vec<Tensor> = (0..images).map(|_| Tensor::rand([batch, channels, height, width], (Kind::Float, device))).collect();
    let ys = Tensor::randint(10, [batch], (Kind::Int64, device));
    let (step_s, med, adam_med) = time_steps(&model.vs, device, steps, adam, || Ok(model.forward_t(&xs, true)?.cross_entropy_for_logits(&ys)))?;
    Ok(StepTiming {
        arch,
        device: format!("{device:?}"),
        batch,
        height,
        width,
        images,
        steps,
        adam,
        precision,
        memory_format,
        step_s_median: med,
        step_s,
        adam_s_median: adam_med,
        images_per_s: batch as f64 / med,
    })
}

#[derive(Debug, Clone, Serialize)]
pub struct WindowLatency {
    pub arch: Arch,
    pub fusion: skelfuse_core::encode::Fusion,
    pub size: usize,
    pub window: usize,
    pub windows: usize,
    /// Milliseconds per window: encode + forward (batch 1) + softmax, median and 99th percentile.
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub windows_per_s: f64,
    /// Milliseconds of the encoding alone, median.
    pub encode_p50_ms: f64,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Times `windows` streaming predictions: each encodes a `window`-frame slice of a synthetic
/// clip with `enc` and runs `model` on it (after one warm-up). Returns the timing and the last
/// window's input images (for a reference run on the same input).
pub fn window_latency(
    model: &Model,
    enc: &crate::run::encoder::EncoderState,
    ds: &skelfuse_data::Dataset,
    window: usize,
    windows: usize,
) -> Result<(WindowLatency, Vec<Tensor>)> {
    let clip = (0..ds.len()).find(|&i| ds.manifest.clips[i].frames >= window).ok_or_else(|| crate::NnError::Config(format!("no clip of {window} frames")))?;
    let frames = ds.manifest.clips[clip].frames;
    let mut total = Vec::new();
    let mut encode_t = Vec::new();
    let mut last = Vec::new();
    for k in 0..=windows {
        let start = (k * 3) % (frames - window + 1);
        let t0 = Instant::now();
        let images = enc.encode_window(ds, clip, start, window)?;
        let t1 = Instant::now();
        let batch: Vec<Tensor> = crate::run::encoder::tensors(&images).iter().map(|t| t.unsqueeze(0)).collect();
        let p = tch::no_grad(|| model.forward_t(&batch, false))?.softmax(-1, Kind::Float);
        let _ = p.double_value(&[0, 0]);
        if k > 0 {
            total.push(t0.elapsed().as_secs_f64() * 1e3);
            encode_t.push((t1 - t0).as_secs_f64() * 1e3);
        }
        last = batch;
    }
    total.sort_by(f64::total_cmp);
    encode_t.sort_by(f64::total_cmp);
    let mean = total.iter().sum::<f64>() / total.len() as f64;
    Ok((
        WindowLatency {
            arch: model.arch,
            fusion: enc.encode.fusion,
            size: enc.encode.width,
            window,
            windows,
            p50_ms: percentile(&total, 0.5),
            p99_ms: percentile(&total, 0.99),
            windows_per_s: 1e3 / mean,
            encode_p50_ms: percentile(&encode_t, 0.5),
        },
        last,
    ))
}

/// Throughput of the input side of training, for the comparison with the PyTorch reference
/// pipeline (`bench/reference.py`).
#[derive(Debug, Clone, Serialize)]
pub struct PipelineTiming {
    /// `encode` or `input`.
    pub task: String,
    pub fusion: skelfuse_core::encode::Fusion,
    pub size: usize,
    pub select: skelfuse_data::Selection,
    pub threads: usize,
    /// Clips per pass (the training split).
    pub clips: usize,
    pub repeats: usize,
    /// Median seconds of one pass.
    pub seconds_median: f64,
    pub clips_per_s: f64,
    /// `input`: median seconds of a later epoch's input (the encoded split is kept).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub later_epoch_s: Option<f64>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// `encode`: clips/s of encoding the training split into tensors, one clip at a time on one
/// thread (the dataset is loaded before timing). Median of `repeats` passes after a warm-up.
pub fn encode_throughput(
    dir: &std::path::Path,
    fusion: skelfuse_core::encode::Fusion,
    size: usize,
    range: skelfuse_core::encode::ValueRange,
    select: Option<skelfuse_data::Selection>,
    repeats: usize,
) -> Result<PipelineTiming> {
    let ds = skelfuse_data::Dataset::open(dir)?;
    let enc = crate::run::encoder::encoder_for(&ds, fusion, size, range, select)?;
    let idx: Vec<usize> = (0..ds.len()).filter(|&i| ds.manifest.clips[i].split == "train").collect();
    let mut times = Vec::new();
    for r in 0..=repeats {
        let t0 = Instant::now();
        for &i in &idx {
            let t = enc.encode_clip(&ds, i)?;
            std::hint::black_box(t);
        }
        if r > 0 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    let med = median(times);
    Ok(PipelineTiming {
        task: "encode".into(),
        fusion,
        size,
        select: enc.selection,
        threads: 1,
        clips: idx.len(),
        repeats,
        seconds_median: med,
        clips_per_s: idx.len() as f64 / med,
        later_epoch_s: None,
    })
}

/// `input`: one training epoch's input pipeline with the model step left out, as `train` runs
/// it: open the dataset (read the data file), shuffle the training split, and take every batch
/// from the streaming loader (encoded ahead on `threads` threads). Median of `repeats` passes;
/// also a later epoch's input (reshuffle, the loader encodes again: the dataset stays open).
#[allow(clippy::too_many_arguments)]
pub fn input_epoch(
    dir: &std::path::Path,
    fusion: skelfuse_core::encode::Fusion,
    size: usize,
    range: skelfuse_core::encode::ValueRange,
    select: Option<skelfuse_data::Selection>,
    batch: usize,
    threads: usize,
    repeats: usize,
) -> Result<PipelineTiming> {
    use crate::train::loader::{batches_of, for_each_batch, split_clips, LoaderConfig};
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut times = Vec::new();
    let mut later = Vec::new();
    let mut clips = 0;
    let mut sel = None;
    let threads = crate::run::encoder::encoding_threads(threads);
    let loader = LoaderConfig { threads, ..LoaderConfig::default() };
    for r in 0..repeats.max(1) {
        let t0 = Instant::now();
        let ds = skelfuse_data::Dataset::open(dir)?;
        let enc = crate::run::encoder::encoder_for(&ds, fusion, size, range, select)?;
        let mut order = split_clips(&ds, "train");
        order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(r as u64));
        let pass = |order: &[usize]| {
            for_each_batch(&ds, &enc, &batches_of(order, batch), loader, &mut |_, b| {
                std::hint::black_box(b);
                Ok(true)
            })
        };
        pass(&order)?;
        times.push(t0.elapsed().as_secs_f64());
        order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(r as u64 + 1000));
        let t1 = Instant::now();
        pass(&order)?;
        later.push(t1.elapsed().as_secs_f64());
        clips = order.len();
        sel = Some(enc.selection);
    }
    let med = median(times);
    Ok(PipelineTiming {
        task: "input".into(),
        fusion,
        size,
        select: sel.expect("at least one pass"),
        threads,
        clips,
        repeats: repeats.max(1),
        seconds_median: med,
        clips_per_s: clips as f64 / med,
        later_epoch_s: Some(median(later)),
    })
}

#[derive(Debug, Clone, Serialize)]
pub struct GraphStepTiming {
    pub arch: crate::models::gcn::GraphArch,
    pub graph: String,
    pub mode: crate::models::graph::GraphMode,
    pub device: String,
    /// Input `[batch, persons, frames, joints, channels]`.
    pub batch: i64,
    pub persons: i64,
    pub frames: i64,
    pub joints: i64,
    pub channels: i64,
    pub steps: usize,
    pub adam: AdamImpl,
    /// Median seconds per training step (forward, backward, Adam update), after one warm-up
    /// (the upper one of an even count, as `bench/reference.py` takes it).
    pub step_s_median: f64,
    /// Seconds of each timed step, in order.
    pub step_s: Vec<f64>,
    /// Median seconds of the Adam update alone (within the step).
    pub adam_s_median: f64,
    pub clips_per_s: f64,
}

/// Times `steps` training steps of a graph model on random `[batch, persons, frames, joints,
/// channels]` input over `graph`.
#[allow(clippy::too_many_arguments)]
pub fn graph_train_steps(
    arch: crate::models::gcn::GraphArch,
    graph: &crate::models::graph::Graph,
    device: Device,
    batch: i64,
    persons: i64,
    frames: i64,
    channels: i64,
    steps: usize,
    adam: AdamImpl,
) -> Result<GraphStepTiming> {
    tch::manual_seed(0);
    let config = crate::models::gcn::GcnConfig::new(arch, channels, 10, persons);
    let mode = config.mode;
    let model = crate::models::gcn::GcnModel::new(config, graph, device)?;
    let joints = graph.num_node as i64;
    let x = Tensor::randn([batch, persons, frames, joints, channels], (Kind::Float, device));
    let ys = Tensor::randint(10, [batch], (Kind::Int64, device));
    let (step_s, med, adam_med) = time_steps(&model.vs, device, steps, adam, || Ok(model.forward_t(&x, true)?.cross_entropy_for_logits(&ys)))?;
    Ok(GraphStepTiming {
        arch,
        graph: graph.name.clone(),
        mode,
        device: format!("{device:?}"),
        batch,
        persons,
        frames,
        joints,
        channels,
        steps,
        adam,
        step_s_median: med,
        step_s,
        adam_s_median: adam_med,
        clips_per_s: batch as f64 / med,
    })
}
