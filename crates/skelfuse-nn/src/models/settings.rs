//! The settings a training config and the command line name that need no libtorch: the
//! architecture, the Adam implementation, the forward pass's precision and memory format, the
//! rule of fresh weights. Their modules (`model`, `adam`, `compute`, `init`) re-export them.

use crate::error::{NnError, Result};
use serde::{Deserialize, Serialize};

/// Supported architectures: the image models (names as in torchvision / timm) and the graph
/// models (as MMAction2 names them, see [`GraphArch`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arch {
    Resnet18,
    Resnet50,
    #[serde(rename = "swinv2_t")]
    Swinv2T,
    #[serde(rename = "stgcn")]
    Stgcn,
    #[serde(rename = "stgcn++")]
    StgcnPlusPlus,
    #[serde(rename = "aagcn")]
    Aagcn,
}

impl Arch {
    /// Every spelling (what `--help` and a parse error list).
    pub const NAMES: &'static [&'static str] = &["resnet18", "resnet50", "swinv2_t", "stgcn", "stgcn++", "aagcn"];

    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "resnet18" => Ok(Arch::Resnet18),
            "resnet50" => Ok(Arch::Resnet50),
            "swinv2_t" => Ok(Arch::Swinv2T),
            "stgcn" => Ok(Arch::Stgcn),
            "stgcn++" => Ok(Arch::StgcnPlusPlus),
            "aagcn" => Ok(Arch::Aagcn),
            other => Err(NnError::Config(format!("unknown architecture {other:?}; valid: {}", Self::NAMES.join(", ")))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Arch::Resnet18 => "resnet18",
            Arch::Resnet50 => "resnet50",
            Arch::Swinv2T => "swinv2_t",
            Arch::Stgcn => "stgcn",
            Arch::StgcnPlusPlus => "stgcn++",
            Arch::Aagcn => "aagcn",
        }
    }

    /// The graph model this is, if it is one (it then reads a graph encoding, not images).
    pub fn graph(self) -> Option<GraphArch> {
        match self {
            Arch::Stgcn => Some(GraphArch::Stgcn),
            Arch::StgcnPlusPlus => Some(GraphArch::StgcnPlusPlus),
            Arch::Aagcn => Some(GraphArch::Aagcn),
            _ => None,
        }
    }

    /// Whether `name` is a first-convolution weight (input channels adapt there; a graph
    /// model has none that adapts).
    pub fn is_first_conv(self, name: &str) -> bool {
        match self {
            Arch::Resnet18 | Arch::Resnet50 => name == "conv1.weight",
            Arch::Swinv2T => name.starts_with("patch_embed.proj") && name.ends_with("weight"),
            Arch::Stgcn | Arch::StgcnPlusPlus | Arch::Aagcn => false,
        }
    }

    /// The classifier weight, whose first dimension is the class count.
    pub fn head_weight(self) -> &'static str {
        match self {
            Arch::Swinv2T => "head.fc.weight",
            Arch::Stgcn | Arch::StgcnPlusPlus | Arch::Aagcn => "cls_head.fc.weight",
            Arch::Resnet18 | Arch::Resnet50 => "fc.weight",
        }
    }
}

impl std::fmt::Display for Arch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Arch {
    type Err = NnError;
    fn from_str(s: &str) -> Result<Self> {
        Arch::parse(s)
    }
}

/// Which graph model ([`crate::models::gcn`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum GraphArch {
    #[serde(rename = "stgcn")]
    Stgcn,
    #[serde(rename = "stgcn++")]
    StgcnPlusPlus,
    #[serde(rename = "aagcn")]
    Aagcn,
}

impl GraphArch {
    pub const NAMES: &'static [&'static str] = &["stgcn", "stgcn++", "aagcn"];

    pub fn name(self) -> &'static str {
        self.arch().name()
    }

    /// The same model as an [`Arch`].
    pub fn arch(self) -> Arch {
        match self {
            Self::Stgcn => Arch::Stgcn,
            Self::StgcnPlusPlus => Arch::StgcnPlusPlus,
            Self::Aagcn => Arch::Aagcn,
        }
    }

    /// The graph mode MMAction2's configs give it.
    pub fn default_mode(self) -> crate::models::graph::GraphMode {
        match self {
            Self::Stgcn => crate::models::graph::GraphMode::StgcnSpatial,
            Self::StgcnPlusPlus | Self::Aagcn => crate::models::graph::GraphMode::Spatial,
        }
    }
}

impl std::fmt::Display for GraphArch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How the Adam step is computed (`optim.adam` in a training config).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AdamImpl {
    /// One libtorch `_fused_adam_` call for all parameters.
    #[default]
    Fused,
    /// Separate tch ops for each parameter tensor.
    PerTensor,
}

impl AdamImpl {
    pub const NAMES: &'static [&'static str] = &["fused", "per-tensor"];
}

impl std::fmt::Display for AdamImpl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            AdamImpl::Fused => "fused",
            AdamImpl::PerTensor => "per-tensor",
        })
    }
}

impl std::str::FromStr for AdamImpl {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "fused" => Ok(AdamImpl::Fused),
            "per-tensor" => Ok(AdamImpl::PerTensor),
            _ => Err(format!("unknown Adam implementation {s:?}; valid: {}", AdamImpl::NAMES.join(", "))),
        }
    }
}

/// The precision of the forward pass (`precision` in a training config).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// Everything in float32.
    #[default]
    Fp32,
    /// bfloat16 autocast of the forward pass and the loss; weights, gradients and the optimizer
    /// stay float32.
    Bf16,
}

impl Precision {
    pub const NAMES: &'static [&'static str] = &["fp32", "bf16"];

    pub fn name(self) -> &'static str {
        match self {
            Precision::Fp32 => "fp32",
            Precision::Bf16 => "bf16",
        }
    }

    pub fn is_default(&self) -> bool {
        *self == Precision::Fp32
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Precision {
    type Err = NnError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "fp32" => Ok(Precision::Fp32),
            "bf16" => Ok(Precision::Bf16),
            other => Err(NnError::Config(format!("unknown precision {other:?}; valid: fp32, bf16"))),
        }
    }
}

/// The memory format of image batches and 4-D (convolution) weights (`memory_format` in a
/// training config). Numbers are the same either way up to float rounding; channels-last lets
/// cuDNN and oneDNN pick faster convolution kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MemoryFormat {
    /// `[N, C, H, W]` rows (libtorch's default).
    #[default]
    Contiguous,
    /// `[N, H, W, C]` in memory (`torch.channels_last`).
    ChannelsLast,
}

impl MemoryFormat {
    pub const NAMES: &'static [&'static str] = &["contiguous", "channels-last"];

    pub fn name(self) -> &'static str {
        match self {
            MemoryFormat::Contiguous => "contiguous",
            MemoryFormat::ChannelsLast => "channels-last",
        }
    }

    pub fn is_default(&self) -> bool {
        *self == MemoryFormat::Contiguous
    }
}

impl std::fmt::Display for MemoryFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for MemoryFormat {
    type Err = NnError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "contiguous" => Ok(MemoryFormat::Contiguous),
            "channels-last" => Ok(MemoryFormat::ChannelsLast),
            other => Err(NnError::Config(format!("unknown memory format {other:?}; valid: contiguous, channels-last"))),
        }
    }
}

/// How a fresh model's weights are drawn (`model.init` in a training config, `train --init`):
/// `pytorch` (the default), the torchvision / timm / MMAction2 rules of [`crate::models::init`], or
/// `tch`, tch's layer defaults (what RESULTS.md's image runs used).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitRule {
    Tch,
    #[default]
    Pytorch,
}

impl InitRule {
    pub const NAMES: &'static [&'static str] = &["tch", "pytorch"];

    pub fn is_default(&self) -> bool {
        *self == InitRule::Pytorch
    }
}

impl std::str::FromStr for InitRule {
    type Err = NnError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "tch" => Ok(InitRule::Tch),
            "pytorch" => Ok(InitRule::Pytorch),
            other => Err(NnError::Config(format!("unknown init {other:?}; valid: tch, pytorch"))),
        }
    }
}

impl std::fmt::Display for InitRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            InitRule::Tch => "tch",
            InitRule::Pytorch => "pytorch",
        })
    }
}
