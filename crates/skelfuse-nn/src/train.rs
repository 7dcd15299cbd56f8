//! Training runs: config, run directory, the training loop with validation after every epoch,
//! best-epoch selection, test evaluation, divergence, and resuming a killed run.
//!
//! Run directory:
//! ```text
//! RUN/config.toml            the resolved config
//! RUN/normalization.json     the selection, encoding and normalization statistics used
//! RUN/metrics.jsonl          one line per finished epoch (loss, lr, val metrics, seconds)
//! RUN/checkpoint.safetensors model + Adam state after the last finished epoch
//! RUN/best.safetensors       model of the best validation epoch
//! RUN/state.json             progress (epochs done, best epoch and its val metrics)
//! RUN/results.json           the outcome: status ok|diverged, best epoch, val and test metrics
//! ```
//! Every file is written to a temporary name and renamed, so a run killed at any point resumes
//! from its last finished epoch (`resume`), with the same shuffling (seeded per epoch), schedule
//! position and optimizer state: it ends with the metrics of an uninterrupted run.

use crate::adam::Adam;
use crate::error::{NnError, Result};
use crate::metrics::Metrics;
use crate::model::{Arch, Model};
use crate::schedule::OneCycle;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use skelfuse_core::encode::{encode, encode_into, EncodeConfig, Fusion, ValueRange};
use skelfuse_core::normalize::NormStats;
use skelfuse_data::dataset::write_atomic;
use skelfuse_data::{Dataset, Selection, ViewInfo, ViewKey};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// Which data a run trains on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Dataset directory.
    pub dir: PathBuf,
    /// Views to encode (`body3d`, `body3d+hands2d`, ...); default: the dataset's default for
    /// the fusion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub select: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncodingConfig {
    /// `body`, `naive`, `stacked`, `multi2`, `multi3`.
    pub fusion: String,
    /// Hand scale of `stacked`, 1..=8.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<u8>,
    /// Model input size (H = W).
    pub size: usize,
    /// `byte` (0-255, ResNet) or `unit` (0-1, Swin).
    #[serde(default)]
    pub range: ValueRange,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// `resnet18`, `resnet50`, `swinv2_t`.
    pub arch: String,
    /// torchvision / timm checkpoint (safetensors) to start from; none: random initialization.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<PathBuf>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    #[serde(default = "default_epochs")]
    pub epochs: usize,
    pub batch_size: usize,
    #[serde(default)]
    pub weight_decay: f64,
    /// One-cycle schedule; `max_lr` is the run's learning rate.
    #[serde(default)]
    pub schedule: OneCycle,
    /// A training step whose loss is not finite or exceeds this stops the run as diverged
    /// (cross-entropy of a uniform guess is ln(classes), about 2 to 4).
    #[serde(default = "default_divergence_loss")]
    pub divergence_loss: f64,
}

fn default_epochs() -> usize {
    100
}

fn default_divergence_loss() -> f64 {
    100.0
}

/// A training run's full configuration (one TOML file per experiment).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub name: String,
    pub data: DataConfig,
    pub encoding: EncodingConfig,
    pub model: ModelConfig,
    pub optim: OptimConfig,
    #[serde(default)]
    pub seed: u64,
    /// `cpu`, `cuda` or `auto`.
    #[serde(default = "default_device")]
    pub device: String,
}

fn default_device() -> String {
    "auto".into()
}

impl TrainConfig {
    pub fn from_toml(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })?;
        toml::from_str(&text).map_err(|e| NnError::File { path: path.to_path_buf(), msg: format!("invalid config: {e}") })
    }

    pub fn fusion(&self) -> Result<Fusion> {
        Ok(Fusion::from_name(&self.encoding.fusion, self.encoding.scale)?)
    }

    pub fn arch(&self) -> Result<Arch> {
        Arch::parse(&self.model.arch)
    }

    pub fn device(&self) -> Result<Device> {
        parse_device(&self.device)
    }

    /// Checks every setting before any work starts.
    pub fn validate(&self) -> Result<()> {
        let fusion = self.fusion()?;
        let arch = self.arch()?;
        if fusion.image_names().len() > 1 && arch != Arch::Swinv2T {
            return Err(NnError::Config(format!("fusion {fusion} feeds several images, which only swinv2_t takes (not {})", arch.name())));
        }
        self.device()?;
        let o = &self.optim;
        if o.epochs == 0 || o.batch_size < 2 {
            return Err(NnError::Config(format!("epochs {} and batch_size {} must be at least 1 and 2", o.epochs, o.batch_size)));
        }
        let s = &o.schedule;
        if !(s.max_lr.is_finite() && s.max_lr > 0.0) || !(0.0..1.0).contains(&s.pct_start) {
            return Err(NnError::Config(format!("max_lr {} must be positive and pct_start {} in [0, 1)", s.max_lr, s.pct_start)));
        }
        if self.encoding.size < 32 {
            return Err(NnError::Config(format!("encoding size {} is below 32 (ResNet's downsampling)", self.encoding.size)));
        }
        if let Some(sel) = &self.data.select {
            sel.parse::<Selection>().map_err(NnError::Config)?;
        }
        Ok(())
    }
}

/// `cpu`, `cuda` (an error where libtorch sees no GPU) or `auto` (the GPU where present).
pub fn parse_device(name: &str) -> Result<Device> {
    match name {
        "cpu" => Ok(Device::Cpu),
        "cuda" => {
            if tch::Cuda::is_available() {
                Ok(Device::Cuda(0))
            } else {
                Err(NnError::Config("--device cuda: libtorch sees no CUDA device".into()))
            }
        }
        "auto" => Ok(Device::cuda_if_available()),
        other => Err(NnError::Config(format!("device {other:?} is not cpu, cuda or auto"))),
    }
}

/// The encoder state a run keeps, so evaluation and prediction encode exactly as training did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EncoderState {
    pub selection: Selection,
    pub encode: EncodeConfig,
    pub stats: NormStats,
    pub classes: Vec<String>,
    /// Channels of the encoded images.
    pub channels: i64,
    /// Layout and coordinate space of each view the selection reads (what a live stream must
    /// deliver).
    #[serde(default)]
    pub views: BTreeMap<ViewKey, ViewInfo>,
}

impl EncoderState {
    /// Encodes clip `i` of `ds` into one `[C, H, W]` tensor per image.
    pub fn encode_clip(&self, ds: &Dataset, i: usize) -> Result<Vec<Tensor>> {
        self.encode(&ds.clip(i, self.selection)?)
    }

    /// Encodes frames `start..start + len` of clip `i` of `ds` (a window of a recorded clip,
    /// cut from the stored views before the hand placement, as a live stream sees it).
    pub fn encode_window(&self, ds: &Dataset, i: usize, start: usize, len: usize) -> Result<Vec<Tensor>> {
        let mut clip = ds.clip_raw(i, self.selection)?;
        let cut = |s: &skelfuse_core::Sequence| s.slice(start, start + len);
        clip.body = cut(&clip.body)?;
        clip.left_hand = clip.left_hand.as_ref().map(cut).transpose()?;
        clip.right_hand = clip.right_hand.as_ref().map(cut).transpose()?;
        self.encode(&skelfuse_data::dataset::assemble(clip, self.selection)?)
    }

    /// Encodes an assembled clip into one `[C, H, W]` tensor per image.
    pub fn encode(&self, clip: &skelfuse_core::Clip) -> Result<Vec<Tensor>> {
        let images = encode(clip, &self.stats, &self.encode)?;
        Ok(images.iter().map(|im| Tensor::from_slice(&im.data).view([im.channels as i64, im.height as i64, im.width as i64])).collect())
    }

    /// Encodes the clips of `split`: one `[N, C, H, W]` tensor per image, and the labels.
    /// Clips are encoded on `threads` threads (0: as many as the machine has), each writing its
    /// clips' rows of the output tensors directly; the result does not depend on the thread
    /// count.
    pub fn encode_split_with(&self, ds: &Dataset, split: &str, threads: usize) -> Result<(Vec<Tensor>, Vec<usize>)> {
        let idx: Vec<usize> = (0..ds.len()).filter(|&i| ds.manifest.clips[i].split == split).collect();
        let labels: Vec<usize> = idx.iter().map(|&i| ds.manifest.clips[i].label).collect();
        let Some(&first) = idx.first() else {
            return Ok((Vec::new(), labels));
        };
        let shapes: Vec<(usize, usize, usize)> = encode(&ds.clip(first, self.selection)?, &self.stats, &self.encode)?.iter().map(|im| (im.channels, im.height, im.width)).collect();
        let sizes: Vec<usize> = shapes.iter().map(|(c, h, w)| c * h * w).collect();
        let n = idx.len() as i64;
        // The output tensors themselves are the buffers: encoded values are copied once, into
        // their rows.
        let tensors: Vec<Tensor> = shapes.iter().map(|&(c, h, w)| Tensor::empty([n, c as i64, h as i64, w as i64], (tch::Kind::Float, tch::Device::Cpu))).collect();
        let mut buffers: Vec<&mut [f32]> = tensors
            .iter()
            .zip(&sizes)
            .map(|(t, &size)| {
                // SAFETY: `t` is a freshly allocated, contiguous CPU float tensor of exactly
                // `size * n` elements, alive (and not otherwise accessed) until the slices are
                // dropped at the end of this function's encoding block.
                unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, size * idx.len()) }
            })
            .collect();
        let threads = encoding_threads(threads).min(idx.len());
        let per = idx.len().div_ceil(threads);
        {
            // Per image kind, the rows of each thread's clips.
            let mut parts: Vec<Vec<&mut [f32]>> = (0..threads).map(|_| Vec::new()).collect();
            for (buf, &size) in buffers.iter_mut().zip(&sizes) {
                for (t, chunk) in buf.chunks_mut(per * size).enumerate() {
                    parts[t].push(chunk);
                }
            }
            let results: Vec<Result<()>> = std::thread::scope(|scope| {
                let handles: Vec<_> = parts
                    .into_iter()
                    .zip(idx.chunks(per))
                    .map(|(mut outs, clips)| {
                        let sizes = &sizes;
                        scope.spawn(move || -> Result<()> {
                            for (k, &i) in clips.iter().enumerate() {
                                let mut rows: Vec<&mut [f32]> = outs.iter_mut().zip(sizes).map(|(o, &size)| &mut o[k * size..(k + 1) * size]).collect();
                                encode_into(&ds.clip(i, self.selection)?, &self.stats, &self.encode, &mut rows)?;
                            }
                            Ok(())
                        })
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().expect("encoding thread panicked")).collect()
            });
            results.into_iter().collect::<Result<Vec<()>>>()?;
        }
        drop(buffers);
        Ok((tensors, labels))
    }

    /// [`Self::encode_split_with`] on every core.
    pub fn encode_split(&self, ds: &Dataset, split: &str) -> Result<(Vec<Tensor>, Vec<usize>)> {
        self.encode_split_with(ds, split, 0)
    }
}

/// Per-epoch record (`metrics.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    pub epoch: usize,
    pub train_loss: f64,
    pub lr: f64,
    pub val_top1: f64,
    pub val_macc: f64,
    pub seconds: f64,
}

/// `state.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    pub epochs_done: usize,
    pub best_epoch: Option<usize>,
    pub best_val: Option<Metrics>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitResult {
    pub top1: f64,
    pub macc: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_class: Option<Vec<Option<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confusion: Option<Vec<Vec<u64>>>,
}

/// `results.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Results {
    pub status: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    pub best_epoch: Option<usize>,
    pub epochs_done: usize,
    pub val: Option<SplitResult>,
    pub test: Option<SplitResult>,
    pub classes: Vec<String>,
}

/// What the training loop reports while it runs.
#[derive(Debug, Clone)]
pub enum Progress {
    Start { epochs: usize, steps_per_epoch: usize, first_epoch: usize },
    Step { epoch: usize, step: usize, loss: f64, lr: f64 },
    Epoch(EpochRecord),
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<()> {
    write_atomic(path, serde_json::to_string_pretty(v).expect("serializes").as_bytes())?;
    Ok(())
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })?;
    serde_json::from_str(&text).map_err(|e| NnError::File { path: path.to_path_buf(), msg: format!("invalid JSON: {e}") })
}

/// Writes named tensors as safetensors through a temporary file.
fn save_tensors(path: &Path, tensors: &[(String, Tensor)]) -> Result<()> {
    let tmp = path.with_extension("safetensors.tmp");
    let refs: Vec<(&str, &Tensor)> = tensors.iter().map(|(k, t)| (k.as_str(), t)).collect();
    Tensor::write_safetensors(&refs, &tmp)?;
    std::fs::rename(&tmp, path).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })
}

fn model_tensors(model: &Model) -> Vec<(String, Tensor)> {
    let mut v: Vec<(String, Tensor)> = model.vs.variables().into_iter().map(|(k, t)| (k, t.to_device(Device::Cpu))).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

fn load_model_tensors(model: &Model, tensors: &BTreeMap<String, Tensor>, path: &Path) -> Result<()> {
    for (name, var) in model.vs.variables() {
        let src = tensors.get(&name).ok_or_else(|| NnError::File { path: path.to_path_buf(), msg: format!("checkpoint lacks {name}") })?;
        let mut dst = var.shallow_clone();
        tch::no_grad(|| dst.copy_(&src.to_device(dst.device())));
    }
    Ok(())
}

/// Evaluates `model` on encoded images; returns metrics and the softmax probabilities.
pub fn evaluate(model: &Model, images: &[Tensor], labels: &[usize], classes: usize, batch: usize) -> Result<(Metrics, Tensor)> {
    let n = labels.len() as i64;
    let mut probs = Vec::new();
    let device = model.vs.device();
    tch::no_grad(|| -> Result<()> {
        let mut start = 0;
        while start < n {
            let len = (batch as i64).min(n - start);
            let xs: Vec<Tensor> = images.iter().map(|t| t.narrow(0, start, len).to_device(device)).collect();
            probs.push(model.forward_t(&xs, false)?.softmax(-1, Kind::Float).to_device(Device::Cpu));
            start += len;
        }
        Ok(())
    })?;
    let probs = if probs.is_empty() { Tensor::zeros([0, classes as i64], (Kind::Float, Device::Cpu)) } else { Tensor::cat(&probs, 0) };
    let pred: Vec<i64> = if n > 0 { Vec::<i64>::try_from(probs.argmax(-1, false))? } else { Vec::new() };
    let pred: Vec<usize> = pred.into_iter().map(|p| p as usize).collect();
    Ok((Metrics::compute(labels, &pred, classes), probs))
}

fn split_result(m: &Metrics, full: bool) -> SplitResult {
    SplitResult { top1: m.top1, macc: m.macc, per_class: full.then(|| m.per_class.clone()), confusion: full.then(|| m.confusion.clone()) }
}

/// Builds the encoder state for a config on a dataset.
/// The encoding threads a request of `threads` means: 0 is one per core.
pub fn encoding_threads(threads: usize) -> usize {
    if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
}

pub fn encoder_state(cfg: &TrainConfig, ds: &Dataset) -> Result<EncoderState> {
    encoder_for(ds, cfg.fusion()?, cfg.encoding.size, cfg.encoding.range, cfg.data.select.as_deref())
}

/// The encoder of `fusion` at `size` x `size` for the views `select` (default: the dataset's
/// default for the fusion), with the dataset's statistics for them.
pub fn encoder_for(ds: &Dataset, fusion: Fusion, size: usize, range: skelfuse_core::encode::ValueRange, select: Option<&str>) -> Result<EncoderState> {
    let selection = match select {
        Some(s) => s.parse::<Selection>().map_err(NnError::Config)?,
        None => ds.default_selection(fusion.uses_hands())?,
    };
    let encode = EncodeConfig::new(fusion, size, range)?;
    let stats = ds.stats(selection)?.clone();
    let body_dims = selection.body_dims as i64;
    let channels = if fusion.uses_hands() { body_dims.max(selection.hand_dims.unwrap_or(0) as i64) } else { body_dims };
    let views = ds
        .manifest
        .views
        .iter()
        .filter(|(k, _)| selection.reads(k))
        .map(|(k, v)| (*k, *v))
        .collect();
    Ok(EncoderState { selection, encode, stats, classes: ds.manifest.classes.clone(), channels, views })
}

/// A run directory's paths.
pub struct RunDir(pub PathBuf);

impl RunDir {
    pub fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

/// Trains from scratch into `run` (which must not hold a run yet) or, with `resume`, continues
/// the run in `run` from its last finished epoch.
pub fn train(cfg: &TrainConfig, run: &Path, resume: bool, progress: &mut dyn FnMut(&Progress)) -> Result<Results> {
    cfg.validate()?;
    let rd = RunDir(run.to_path_buf());
    if !resume && rd.file("state.json").exists() {
        return Err(NnError::Config(format!("{} already holds a run (use --resume to continue it, or another --out)", run.display())));
    }
    std::fs::create_dir_all(run).map_err(|e| NnError::Io { path: run.to_path_buf(), source: e })?;
    let ds = Dataset::open(&cfg.data.dir)?;
    let enc = if resume { read_json::<EncoderState>(&rd.file("normalization.json"))? } else { encoder_state(cfg, &ds)? };
    if !resume {
        write_atomic(&rd.file("config.toml"), toml::to_string_pretty(cfg).expect("config serializes").as_bytes())?;
        write_json(&rd.file("normalization.json"), &enc)?;
    }
    let device = cfg.device()?;
    let classes = enc.classes.len();
    let (train_x, train_y) = enc.encode_split(&ds, "train")?;
    let (val_x, val_y) = enc.encode_split(&ds, "val")?;
    if train_y.len() < 2 || val_y.is_empty() {
        return Err(NnError::Config(format!("{} training and {} validation clips; training needs at least 2 and 1", train_y.len(), val_y.len())));
    }
    let train_x: Vec<Tensor> = train_x.iter().map(|t| t.to_device(device)).collect();
    let train_t = Tensor::from_slice(&train_y.iter().map(|&y| y as i64).collect::<Vec<_>>()).to_device(device);

    tch::manual_seed(cfg.seed as i64);
    let mut model = Model::new(cfg.arch()?, enc.channels, classes as i64, enc.encode.fusion.image_names().len(), device)?;
    if let Some(w) = &cfg.model.weights {
        model.load(w)?;
    }
    let mut adam = Adam::new(cfg.optim.weight_decay);
    let mut state = RunState { epochs_done: 0, best_epoch: None, best_val: None };
    if resume {
        state = read_json(&rd.file("state.json"))?;
        if state.epochs_done > 0 {
            let ck: BTreeMap<String, Tensor> = Tensor::read_safetensors(rd.file("checkpoint.safetensors"))?.into_iter().collect();
            load_model_tensors(&model, &ck, &rd.file("checkpoint.safetensors"))?;
            adam.load_state(&ck);
        }
        if let Ok(r) = read_json::<Results>(&rd.file("results.json")) {
            return Ok(r);
        }
    } else {
        write_json(&rd.file("state.json"), &state)?;
        let _ = std::fs::remove_file(rd.file("metrics.jsonl"));
    }
    let n = train_y.len();
    let bs = cfg.optim.batch_size.min(n);
    // A last batch of one sample is dropped (batch norm needs two).
    let steps = n / bs + usize::from(n % bs >= 2);
    let total = steps * cfg.optim.epochs;
    let params: BTreeMap<String, Tensor> = model.vs.variables().into_iter().filter(|(_, t)| t.requires_grad()).collect();
    progress(&Progress::Start { epochs: cfg.optim.epochs, steps_per_epoch: steps, first_epoch: state.epochs_done });
    let mut diverged: Option<String> = None;
    for epoch in state.epochs_done..cfg.optim.epochs {
        let t0 = Instant::now();
        let mut order: Vec<i64> = (0..n as i64).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(cfg.seed ^ ((epoch as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15))));
        let mut loss_sum = 0.0;
        let mut lr = 0.0;
        for step in 0..steps {
            let lo = step * bs;
            let hi = ((step + 1) * bs).min(n);
            let idx = Tensor::from_slice(&order[lo..hi]).to_device(device);
            let xs: Vec<Tensor> = train_x.iter().map(|t| t.index_select(0, &idx)).collect();
            let ys = train_t.index_select(0, &idx);
            let logits = model.forward_t(&xs, true)?;
            let loss = logits.cross_entropy_for_logits(&ys);
            let lv = loss.double_value(&[]);
            if !lv.is_finite() || lv > cfg.optim.divergence_loss {
                diverged = Some(format!(
                    "the training loss reached {lv} at epoch {}, step {} (limit {}; max_lr {}): the run diverged; try a lower max_lr",
                    epoch + 1,
                    step + 1,
                    cfg.optim.divergence_loss,
                    cfg.optim.schedule.max_lr
                ));
                break;
            }
            for p in params.values() {
                let mut g = p.grad();
                if g.defined() {
                    let _ = g.zero_();
                }
            }
            loss.backward();
            let (l, b1) = cfg.optim.schedule.at(epoch * steps + step, total);
            lr = l;
            adam.step(&params, l, b1.unwrap_or(cfg.optim.schedule.max_momentum));
            loss_sum += lv;
            progress(&Progress::Step { epoch, step, loss: lv, lr });
        }
        if diverged.is_some() {
            break;
        }
        let (val, _) = evaluate(&model, &val_x, &val_y, classes, bs.max(32))?;
        if !val.top1.is_finite() {
            diverged = Some(format!("validation produced non-finite outputs at epoch {}", epoch + 1));
            break;
        }
        let rec = EpochRecord { epoch: epoch + 1, train_loss: loss_sum / steps as f64, lr, val_top1: val.top1, val_macc: val.macc, seconds: t0.elapsed().as_secs_f64() };
        let is_best = state.best_val.as_ref().is_none_or(|b| val.better_than(b));
        if is_best {
            save_tensors(&rd.file("best.safetensors"), &model_tensors(&model))?;
            state.best_epoch = Some(epoch + 1);
            state.best_val = Some(val);
        }
        let mut ck = model_tensors(&model);
        ck.extend(adam.state_tensors().into_iter().map(|(k, t)| (k, t.to_device(Device::Cpu))));
        save_tensors(&rd.file("checkpoint.safetensors"), &ck)?;
        // metrics.jsonl is rewritten whole from the records of finished epochs.
        let mut lines: Vec<String> = std::fs::read_to_string(rd.file("metrics.jsonl")).unwrap_or_default().lines().map(String::from).collect();
        lines.truncate(epoch);
        lines.push(serde_json::to_string(&rec).expect("record serializes"));
        write_atomic(&rd.file("metrics.jsonl"), (lines.join("\n") + "\n").as_bytes())?;
        state.epochs_done = epoch + 1;
        write_json(&rd.file("state.json"), &state)?;
        progress(&Progress::Epoch(rec));
    }
    let results = match diverged {
        Some(msg) => Results {
            status: "diverged".into(),
            message: Some(msg),
            best_epoch: state.best_epoch,
            epochs_done: state.epochs_done,
            val: state.best_val.as_ref().map(|m| split_result(m, false)),
            test: None,
            classes: enc.classes.clone(),
        },
        None => {
            let test = evaluate_run_split(run, &ds, "test", Some(&model))?;
            Results {
                status: "ok".into(),
                message: None,
                best_epoch: state.best_epoch,
                epochs_done: state.epochs_done,
                val: state.best_val.as_ref().map(|m| split_result(m, false)),
                test: Some(split_result(&test, true)),
                classes: enc.classes.clone(),
            }
        }
    };
    write_json(&rd.file("results.json"), &results)?;
    Ok(results)
}

/// Loads a run's config, encoder and best model.
pub fn load_run(run: &Path, device: Device) -> Result<(TrainConfig, EncoderState, Model)> {
    let rd = RunDir(run.to_path_buf());
    let cfg = TrainConfig::from_toml(&rd.file("config.toml"))?;
    let enc: EncoderState = read_json(&rd.file("normalization.json"))?;
    let best = rd.file("best.safetensors");
    if !best.exists() {
        return Err(NnError::File { path: best, msg: "no best checkpoint (the run finished no epoch)".into() });
    }
    let model = Model::new(cfg.arch()?, enc.channels, enc.classes.len() as i64, enc.encode.fusion.image_names().len(), device)?;
    let t: BTreeMap<String, Tensor> = Tensor::read_safetensors(&best)?.into_iter().collect();
    load_model_tensors(&model, &t, &best)?;
    Ok((cfg, enc, model))
}

/// Metrics of a run's best model on `split` of `ds`, encoded with the run's encoder.
/// `model` reuses an already built model's variables only for the device; the best
/// checkpoint is always what is evaluated.
pub fn evaluate_run_split(run: &Path, ds: &Dataset, split: &str, model: Option<&Model>) -> Result<Metrics> {
    let device = model.map(|m| m.vs.device()).unwrap_or(Device::Cpu);
    let (cfg, enc, best) = load_run(run, device)?;
    let (x, y) = enc.encode_split(ds, split)?;
    if y.is_empty() {
        return Err(NnError::Config(format!("split {split:?} has no clips")));
    }
    Ok(evaluate(&best, &x, &y, enc.classes.len(), cfg.optim.batch_size.max(32))?.0)
}
