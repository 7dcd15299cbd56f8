//! Models by architecture name, and running them on encoded images.

use crate::compute::{self, MemoryFormat, Precision};
use crate::error::{NnError, Result};
use crate::init::{self, InitRule, Scheme};
use crate::resnet::{ResNet, ResNetConfig};
pub use crate::settings::Arch;
use crate::swin::{split_patch_embed, SwinConfig, SwinV2};
use crate::weights::{self, LoadReport};
use std::path::Path;
use tch::nn::{self, ModuleT};

use tch::{Device, Tensor};

/// A model on its own variable store.
pub struct Model {
    pub arch: Arch,
    pub vs: nn::VarStore,
    net: Net,
    /// Number of images per sample (1, or 2/3 for the multi-image embeddings).
    pub images: usize,
    precision: Precision,
    format: MemoryFormat,
}

enum Net {
    ResNet(ResNet),
    Swin(SwinV2),
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Model({}, {} images)", self.arch.name(), self.images)
    }
}

impl Model {
    /// A freshly initialized model with tch's layer defaults ([`InitRule::Tch`]; seed the
    /// generator with `tch::manual_seed` first).
    pub fn new(arch: Arch, in_channels: i64, num_classes: i64, images: usize, device: Device) -> Result<Self> {
        Self::with_init(arch, in_channels, num_classes, images, device, InitRule::default())
    }

    /// [`Model::new`] with its weights drawn by `init`: [`InitRule::Pytorch`] draws them as
    /// torchvision (ResNet) or timm (SwinV2) does ([`crate::init`]).
    pub fn with_init(arch: Arch, in_channels: i64, num_classes: i64, images: usize, device: Device, init: InitRule) -> Result<Self> {
        if !(2..=3).contains(&in_channels) {
            return Err(NnError::Config(format!("{in_channels} input channels; 2 or 3 are supported")));
        }
        let vs = nn::VarStore::new(device);
        let net = match arch {
            Arch::Resnet18 | Arch::Resnet50 => {
                if images != 1 {
                    return Err(NnError::Config(format!("{} takes one image; the multi-image fusions need swinv2_t", arch.name())));
                }
                let cfg =
                    if arch == Arch::Resnet18 { ResNetConfig::resnet18(in_channels, num_classes) } else { ResNetConfig::resnet50(in_channels, num_classes) };
                let net = ResNet::new(&vs.root(), cfg);
                if init == InitRule::Pytorch {
                    init::apply(&vs, Scheme::Torchvision)?;
                }
                Net::ResNet(net)
            }
            Arch::Swinv2T => {
                if !(1..=3).contains(&images) {
                    return Err(NnError::Config(format!("{images} images; swinv2_t takes 1, 2 or 3")));
                }
                let net = SwinV2::new(&vs.root(), SwinConfig::tiny(in_channels, num_classes, images));
                if init == InitRule::Pytorch {
                    init::apply(&vs, Scheme::Timm)?;
                }
                Net::Swin(net)
            }
        };
        Ok(Self { arch, vs, net, images, precision: Precision::Fp32, format: MemoryFormat::Contiguous })
    }

    /// Sets how the model computes: `format` is applied to its 4-D weights now and to every
    /// input of [`Model::forward_t`], which runs under `precision` (see [`crate::compute`]).
    /// Refused where the model's device cannot run it ([`compute::check`]).
    pub fn set_compute(&mut self, precision: Precision, format: MemoryFormat) -> Result<()> {
        compute::check(self.vs.device(), precision, format)?;
        compute::apply_format(&self.vs, format)?;
        self.precision = precision;
        self.format = format;
        Ok(())
    }

    /// Loads a torchvision / timm state dict (see [`crate::weights`]).
    pub fn load(&mut self, path: &Path) -> Result<LoadReport> {
        self.load_read(path, weights::read(path)?)
    }

    /// [`Model::load`] of the tensors `w` already read from `path` (named in errors).
    pub fn load_read(&mut self, path: &Path, mut w: std::collections::BTreeMap<String, Tensor>) -> Result<LoadReport> {
        if let Net::Swin(s) = &self.net {
            split_patch_embed(&mut w, &s.config.embed_split());
        }
        let arch = self.arch;
        weights::load_into(&self.vs, path, w, &|n| arch.is_first_conv(n), None)
    }

    /// Logits `[batch, classes]` (float32) for `images` (one `[batch, C, H, W]` tensor per
    /// image, on the model's device), computed in the model's precision and memory format.
    pub fn forward_t(&self, images: &[Tensor], train: bool) -> Result<Tensor> {
        if images.len() != self.images {
            return Err(NnError::Config(format!("{} input images for a {}-image model", images.len(), self.images)));
        }
        let images: Vec<Tensor> = images.iter().map(|t| compute::in_format(t, self.format)).collect::<Result<_>>()?;
        let logits = compute::autocast(self.vs.device(), self.precision, || match &self.net {
            Net::ResNet(r) => r.forward_t(&images[0], train),
            Net::Swin(s) => s.forward_t(&images, train),
        });
        Ok(if self.precision == Precision::Fp32 { logits } else { logits.to_kind(tch::Kind::Float) })
    }
}

/// The class count of a checkpoint (the first dimension of its classifier weight).
pub fn classes_in(path: &Path, arch: Arch) -> Result<i64> {
    classes_of(&weights::read(path)?, path, arch)
}

/// [`classes_in`] of the tensors `w` already read from `path` (named in errors).
pub fn classes_of(w: &std::collections::BTreeMap<String, Tensor>, path: &Path, arch: Arch) -> Result<i64> {
    let head = w.get(arch.head_weight()).ok_or_else(|| NnError::File { path: path.to_path_buf(), msg: format!("no {} tensor", arch.head_weight()) })?;
    Ok(head.size()[0])
}
