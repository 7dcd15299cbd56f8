//! A temporal refinement stage over a run's per-frame probabilities, trained after the run:
//! MS-TCN's refinement stages (Farha and Gall, CVPR 2019), each a 1x1 convolution to `channels`,
//! `layers` dilated residual layers (kernel 3, dilation 2^i, ReLU, 1x1 convolution, dropout 0.5)
//! and a 1x1 convolution to the classes; the first stage reads the window classifier's
//! per-frame probabilities, each later one the softmax of the stage before. Trained with
//! cross-entropy plus `smoothing` x the truncated smoothing loss (the squared difference of
//! consecutive frames' log-probabilities, clamped at 16) on every stage, Adam, one recording a
//! step. Parameter names follow PyTorch's (`stages.K.conv_1x1.weight`,
//! `stages.K.layers.I.conv_dilated.weight`, ...), so the reference script's state dict loads.
//!
//! The stage looks at later frames: it refines offline segmentation only.

use crate::error::{NnError, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// The refiner's shape and training settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RefineSettings {
    pub stages: usize,
    pub layers: usize,
    pub channels: usize,
    pub epochs: usize,
    pub lr: f64,
    /// Weight of the truncated smoothing loss.
    pub smoothing: f64,
    pub seed: u64,
}

impl Default for RefineSettings {
    /// MS-TCN's refinement stages: 3 of 10 layers with 64 channels, smoothing 0.15, Adam at 5e-4.
    fn default() -> Self {
        Self { stages: 3, layers: 10, channels: 64, epochs: 50, lr: 5e-4, smoothing: 0.15, seed: 0 }
    }
}

impl RefineSettings {
    pub fn check(&self) -> Result<()> {
        if self.stages == 0 || self.layers == 0 || self.channels == 0 || self.epochs == 0 {
            return Err(NnError::Config(format!(
                "refinement: stages {}, layers {}, channels {} and epochs {} must be at least 1",
                self.stages, self.layers, self.channels, self.epochs
            )));
        }
        if !(self.lr.is_finite() && self.lr > 0.0 && self.smoothing.is_finite() && self.smoothing >= 0.0) {
            return Err(NnError::Config(format!("refinement: learning rate {} must be positive and smoothing {} not negative", self.lr, self.smoothing)));
        }
        if self.layers > 20 {
            return Err(NnError::Config(format!("refinement: {} layers give a dilation of 2^{}; at most 20", self.layers, self.layers - 1)));
        }
        Ok(())
    }
}

struct Stage {
    conv_in: nn::Conv1D,
    layers: Vec<(nn::Conv1D, nn::Conv1D)>,
    conv_out: nn::Conv1D,
}

/// A convolution initialized as PyTorch's `Conv1d` is: weights and biases uniform in
/// ±1/sqrt(fan in).
fn conv(p: nn::Path, inputs: i64, outputs: i64, kernel: i64, dilation: i64) -> nn::Conv1D {
    let bound = 1.0 / ((inputs * kernel) as f64).sqrt();
    let init = nn::Init::Uniform { lo: -bound, up: bound };
    nn::conv1d(p, inputs, outputs, kernel, nn::ConvConfig { padding: dilation * (kernel / 2), dilation, ws_init: init, bs_init: init, ..Default::default() })
}

impl Stage {
    fn new(p: nn::Path, layers: usize, channels: i64, classes: i64) -> Self {
        let conv_in = conv(&p / "conv_1x1", classes, channels, 1, 1);
        let layers = (0..layers)
            .map(|i| {
                let l = &p / "layers" / i;
                (conv(&l / "conv_dilated", channels, channels, 3, 1i64 << i), conv(&l / "conv_1x1", channels, channels, 1, 1))
            })
            .collect();
        let conv_out = conv(&p / "conv_out", channels, classes, 1, 1);
        Self { conv_in, layers, conv_out }
    }

    // `a = a + b`, not `a += b`: tch's `+=` adds in place, which autograd refuses on a tensor
    // that a convolution keeps for its backward pass.
    #[allow(clippy::assign_op_pattern)]
    fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        let mut out = self.conv_in.forward(x);
        for (dilated, one) in &self.layers {
            let h = one.forward(&dilated.forward(&out).relu()).dropout(0.5, train);
            out = out + h;
        }
        self.conv_out.forward(&out)
    }
}

/// The refinement stages of a run.
pub struct Refiner {
    pub vs: nn::VarStore,
    stages: Vec<Stage>,
    pub classes: usize,
    pub settings: RefineSettings,
}

/// What `refine.json` holds beside the weights: the shape, the training and its inputs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RefineInfo {
    pub settings: RefineSettings,
    pub classes: Vec<String>,
    /// The windows whose probabilities it was trained on (frames per window, stride).
    pub window: usize,
    pub stride: usize,
    pub recordings: Vec<String>,
    /// The mean loss of each epoch.
    pub losses: Vec<f64>,
    pub seconds: f64,
}

/// Where a run keeps its refinement stage.
pub fn paths(run: &Path) -> (PathBuf, PathBuf) {
    crate::run::dir::RunDir::new(run).refinement()
}

impl Refiner {
    pub fn new(classes: usize, settings: RefineSettings, device: Device) -> Result<Self> {
        settings.check()?;
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let stages = (0..settings.stages).map(|k| Stage::new(&root / "stages" / k, settings.layers, settings.channels as i64, classes as i64)).collect();
        Ok(Self { vs, stages, classes, settings })
    }

    /// The logits `[1, classes, T]` of every stage for per-frame probabilities `x` `[1, classes, T]`.
    pub fn forward_all(&self, x: &Tensor, train: bool) -> Vec<Tensor> {
        let mut outs: Vec<Tensor> = Vec::with_capacity(self.stages.len());
        for s in &self.stages {
            let input = match outs.last() {
                Some(prev) => prev.softmax(1, Kind::Float),
                None => x.shallow_clone(),
            };
            outs.push(s.forward(&input, train));
        }
        outs
    }

    /// The refined per-frame probabilities of per-frame probabilities `probs` `[T][classes]`.
    pub fn refine(&self, probs: &[Vec<f32>]) -> Result<Vec<Vec<f32>>> {
        let x = input_tensor(probs, self.classes, self.vs.device())?;
        let out = tch::no_grad(|| self.forward_all(&x, false).pop().expect("at least one stage").softmax(1, Kind::Float));
        let flat: Vec<f32> = Vec::<f32>::try_from(out.squeeze_dim(0).transpose(0, 1).contiguous().view([-1]).to_device(Device::Cpu))?;
        Ok(flat.chunks(self.classes).map(<[f32]>::to_vec).collect())
    }

    /// Writes the weights and `info` into the run (each to a temporary name, then renamed).
    pub fn save(&self, run: &Path, info: &RefineInfo) -> Result<()> {
        let (weights, meta) = paths(run);
        let tmp = run.join("refine.tmp.safetensors");
        self.vs.save(&tmp)?;
        std::fs::rename(&tmp, &weights).map_err(|e| NnError::File { path: weights.clone(), msg: e.to_string() })?;
        let text = serde_json::to_string_pretty(info).map_err(|e| NnError::Config(e.to_string()))?;
        let tmp = run.join("refine.json.tmp");
        std::fs::write(&tmp, text).and_then(|_| std::fs::rename(&tmp, &meta)).map_err(|e| NnError::File { path: meta, msg: e.to_string() })
    }

    /// The run's refinement stage, where it has one.
    pub fn load(run: &Path, device: Device) -> Result<Option<(Self, RefineInfo)>> {
        let (weights, meta) = paths(run);
        if !meta.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&meta).map_err(|e| NnError::File { path: meta.clone(), msg: e.to_string() })?;
        let info: RefineInfo = serde_json::from_str(&text).map_err(|e| NnError::File { path: meta.clone(), msg: e.to_string() })?;
        let mut r = Self::new(info.classes.len(), info.settings, device)?;
        r.vs.load(&weights).map_err(|e| NnError::File { path: weights, msg: e.to_string() })?;
        Ok(Some((r, info)))
    }
}

/// Per-frame probabilities `[T][classes]` as the stages' input `[1, classes, T]`.
pub(crate) fn input_tensor(probs: &[Vec<f32>], classes: usize, device: Device) -> Result<Tensor> {
    if probs.is_empty() {
        return Err(NnError::Config("refinement: a recording of no frames".into()));
    }
    if let Some(t) = probs.iter().position(|p| p.len() != classes) {
        return Err(NnError::Config(format!("refinement: frame {t} has {} probabilities for {classes} classes", probs[t].len())));
    }
    let flat: Vec<f32> = probs.iter().flatten().copied().collect();
    Ok(Tensor::from_slice(&flat).view([probs.len() as i64, classes as i64]).transpose(0, 1).unsqueeze(0).contiguous().to_device(device))
}
