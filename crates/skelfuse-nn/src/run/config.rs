//! A training run's configuration (one TOML file per experiment), typed: the fusion, the
//! architecture, the device and the selection are values parsed once, with one spelling in
//! TOML, on the command line, in run ids and in JSON.

use crate::error::{NnError, Result};
use crate::models::settings::Arch;
pub use crate::models::settings::InitRule;
use crate::models::settings::{AdamImpl, MemoryFormat, Precision};
use crate::train::schedule::OneCycle;
use serde::{Deserialize, Serialize};
use skelfuse_core::encode::{Fusion, ValueRange};
use skelfuse_core::graph_input::{FrameSampling, GraphNorm};
use skelfuse_data::windows::WindowSpec;
use skelfuse_data::Selection;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Which data a run trains on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Dataset directory.
    pub dir: PathBuf,
    /// Views to encode (`body3d`, `body3d+hands2d`, ...); default: the dataset's default for
    /// the fusion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub select: Option<Selection>,
    /// Train on windows cut from the dataset's continuous recordings instead of on its clips:
    /// `{ length = 48, stride = 8, label = "last" }` (`label`: the window's `last` frame's, what
    /// an online model must say, or its `centre` frame's, for offline labelling; `balanced =
    /// true` draws every class, the background included, about equally often). The background
    /// becomes the run's last class.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub windows: Option<WindowSpec>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncodingConfig {
    /// `body`, `naive`, `stacked-s1` .. `stacked-s8`, `multi2`, `multi3`; for the graph models
    /// `graph-body` or `graph-fused`.
    pub fusion: Fusion,
    /// Model input size (H = W); for a graph encoding, the frames a sequence is resampled to.
    pub size: usize,
    /// `byte` (0-255, ResNet) or `unit` (0-1, Swin).
    #[serde(default)]
    pub range: ValueRange,
    /// Graph encodings: `resample` (default: the frames resampled to `size`) or `uniform`
    /// (MMAction2's UniformSampleFrames: one frame drawn from each of `size` equal segments,
    /// anew every training epoch; evaluation takes one fixed draw).
    #[serde(default, skip_serializing_if = "FrameSampling::is_default")]
    pub sample: FrameSampling,
    /// Graph encodings: `stats` (default: the dataset's min-max statistics) or `pre-normalize`
    /// (MMAction2's PreNormalize2D/3D: image coordinates to [-1, 1]; a 3D body centred on its
    /// spine and turned to its spine and shoulders, in metres).
    #[serde(default, skip_serializing_if = "GraphNorm::is_default")]
    pub normalize: GraphNorm,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// `resnet18`, `resnet50`, `swinv2_t`; the graph models `stgcn`, `stgcn++`, `aagcn`.
    pub arch: Arch,
    /// Weights to start from (none: random initialization): a local torchvision / timm
    /// checkpoint (safetensors, torch.save .pth, libtorch archive), `hf-hub:ORG/NAME[@REVISION]`,
    /// a torchvision URL or `torchvision:ARCH.WEIGHTS` ([`crate::models::hub`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<String>,
    /// How fresh weights are drawn: `pytorch` (default: torchvision's, timm's or MMAction2's
    /// rules) or `tch` (tch's layer defaults).
    #[serde(default, skip_serializing_if = "InitRule::is_default")]
    pub init: InitRule,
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
    /// Stop after this many optimizer steps (smoke runs, benchmarks), then validate, test and
    /// write the results as usual; the schedule keeps the length of `epochs`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<usize>,
    /// How the Adam step is computed: `fused` (one libtorch call for all parameters, as
    /// `torch.optim.Adam(fused=True)`) or `per-tensor`; the same update either way.
    #[serde(default)]
    pub adam: AdamImpl,
}

fn default_epochs() -> usize {
    100
}

fn default_divergence_loss() -> f64 {
    100.0
}

/// Where a run trains: `cpu`, `cuda` (an error where libtorch sees no GPU) or `auto` (the GPU
/// where present).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    Cpu,
    Cuda,
    #[default]
    Auto,
}

impl DeviceChoice {
    /// Every spelling (what `--help` and a parse error list).
    pub const NAMES: &'static [&'static str] = &["cpu", "cuda", "auto"];

    pub fn name(self) -> &'static str {
        match self {
            DeviceChoice::Cpu => "cpu",
            DeviceChoice::Cuda => "cuda",
            DeviceChoice::Auto => "auto",
        }
    }

    /// The libtorch device; [`NnError::NoCuda`] for `cuda` where libtorch sees no GPU. `cuda`
    /// and `auto` load libtorch's CUDA libraries first ([`crate::compute::load_cuda`]).
    #[cfg(feature = "torch")]
    pub fn resolve(self) -> Result<tch::Device> {
        if self != DeviceChoice::Cpu {
            crate::compute::load_cuda();
        }
        match self {
            DeviceChoice::Cpu => Ok(tch::Device::Cpu),
            DeviceChoice::Cuda if tch::Cuda::is_available() => Ok(tch::Device::Cuda(0)),
            DeviceChoice::Cuda => Err(NnError::NoCuda),
            DeviceChoice::Auto => Ok(tch::Device::cuda_if_available()),
        }
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for DeviceChoice {
    type Err = NnError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(DeviceChoice::Cpu),
            "cuda" => Ok(DeviceChoice::Cuda),
            "auto" => Ok(DeviceChoice::Auto),
            other => Err(NnError::Config(format!("unknown device {other:?}; valid: cpu, cuda, auto"))),
        }
    }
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
    #[serde(default)]
    pub device: DeviceChoice,
    /// `fp32`, or `bf16` (autocast of the forward pass; a device without native bfloat16 is
    /// refused when the run starts).
    #[serde(default, skip_serializing_if = "Precision::is_default")]
    pub precision: Precision,
    /// `contiguous`, or `channels-last` for images and convolution weights.
    #[serde(default, skip_serializing_if = "MemoryFormat::is_default")]
    pub memory_format: MemoryFormat,
}

impl TrainConfig {
    /// Reads a config file; an old-style one (`encoding.scale`, or `fusion` as a table) is
    /// refused with what to write instead.
    pub fn from_toml(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })?;
        Self::from_toml_str(&text).map_err(|msg| NnError::File { path: path.to_path_buf(), msg })
    }

    /// Parses a config's text; the error says what is wrong and, for an old-style config, what
    /// to write instead.
    pub fn from_toml_str(text: &str) -> std::result::Result<Self, String> {
        if let Ok(table) = toml::from_str::<toml::Table>(text) {
            if let Some(enc) = table.get("encoding").and_then(|e| e.as_table()) {
                if let Some(scale) = enc.get("scale") {
                    let fusion = enc.get("fusion").and_then(|f| f.as_str()).unwrap_or("stacked");
                    return Err(format!(
                        "invalid config: encoding.scale is not read any more; name the scale in the fusion: fusion = \"{fusion}-s{scale}\" and remove scale"
                    ));
                }
            }
        }
        toml::from_str(text).map_err(|e| format!("invalid config: {e}"))
    }

    /// Checks every setting that the types alone do not, before any work starts.
    pub fn validate(&self) -> Result<()> {
        let (fusion, arch) = (self.encoding.fusion, self.model.arch);
        match (arch.graph(), fusion.is_graph()) {
            (Some(g), false) => {
                return Err(NnError::Config(format!("{g} is a graph model; it reads the graph encodings graph-body or graph-fused, not fusion {fusion}")))
            }
            (None, true) => return Err(NnError::Config(format!("fusion {fusion} is a graph encoding, for stgcn, stgcn++ or aagcn; {arch} reads images"))),
            _ => {}
        }
        skelfuse_core::graph_input::check_fusion(fusion, self.encoding.sample, self.encoding.normalize)?;
        if fusion.image_names().len() > 1 && arch != Arch::Swinv2T {
            return Err(NnError::Config(format!("fusion {fusion} feeds several images, which only swinv2_t takes (not {arch})")));
        }
        if let Some(sel) = self.data.select {
            if fusion.uses_hands() && sel.hand_dims.is_none() {
                return Err(NnError::Config(format!("fusion {fusion} encodes hands; data.select = {sel} has none")));
            }
        }
        if let Some(w) = &self.data.windows {
            w.check()?;
        }
        let o = &self.optim;
        if o.max_steps == Some(0) {
            return Err(NnError::Config("max_steps must be at least 1".into()));
        }
        if o.epochs == 0 || o.batch_size < 2 {
            return Err(NnError::Config(format!("epochs {} and batch_size {} must be at least 1 and 2", o.epochs, o.batch_size)));
        }
        let s = &o.schedule;
        let lr_ok = s.max_lr.is_finite() && s.max_lr > 0.0;
        if !lr_ok || !(0.0..1.0).contains(&s.pct_start) {
            return Err(NnError::Config(format!("max_lr {} must be positive and pct_start {} in [0, 1)", s.max_lr, s.pct_start)));
        }
        if fusion.is_graph() && self.encoding.size < 4 {
            return Err(NnError::Config(format!(
                "encoding size {} (the frames of a graph encoding) is below 4 (the graph models halve time twice)",
                self.encoding.size
            )));
        }
        if !fusion.is_graph() && self.encoding.size < 32 {
            return Err(NnError::Config(format!("encoding size {} is below 32 (ResNet's downsampling)", self.encoding.size)));
        }
        if let Some(w) = &self.model.weights {
            crate::models::hub::Source::parse(w)?;
        }
        Ok(())
    }
}
