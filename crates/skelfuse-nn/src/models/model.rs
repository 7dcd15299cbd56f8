//! Models by architecture name, and running them on encoded input: images for the image
//! models, a graph encoding's `[C, V, T]` skeleton sequence for the graph models (one person a
//! clip, given to them as `[N, 1, T, V, C]`).

use crate::compute::{self, MemoryFormat, Precision};
use crate::error::{NnError, Result};
use crate::models::gcn::{GcnConfig, GraphArch};
use crate::models::graph::{Graph, GraphMode};
use crate::models::init::{self, InitRule, Scheme};
use crate::models::resnet::{ResNet, ResNetConfig};
pub use crate::models::settings::Arch;
use crate::models::swin::{split_patch_embed, SwinConfig, SwinV2};
use crate::models::weights::{self, LoadReport};
use crate::run::encoder::EncoderState;
use skelfuse_core::encode::Fusion;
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
    Gcn(crate::models::gcn::GcnNet),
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
    /// torchvision (ResNet) or timm (SwinV2) does ([`crate::models::init`]).
    pub fn with_init(arch: Arch, in_channels: i64, num_classes: i64, images: usize, device: Device, init: InitRule) -> Result<Self> {
        if let Some(g) = arch.graph() {
            return Err(NnError::Config(format!("{g} is a graph model: it is built on a skeleton graph (its layouts), not for images")));
        }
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
            Arch::Stgcn | Arch::StgcnPlusPlus | Arch::Aagcn => unreachable!("graph models are refused above"),
        };
        Ok(Self { arch, vs, net, images, precision: Precision::Fp32, format: MemoryFormat::Contiguous })
    }

    /// A graph model on `graph`, for one person a clip with `in_channels` coordinates a joint,
    /// its weights drawn by `init`: [`InitRule::Pytorch`] draws them as MMAction2 does
    /// ([`crate::models::init`]).
    pub fn graph(arch: GraphArch, graph: &Graph, mode: GraphMode, in_channels: i64, num_classes: i64, device: Device, init: InitRule) -> Result<Self> {
        let vs = nn::VarStore::new(device);
        let config = GcnConfig { mode, ..GcnConfig::new(arch, in_channels, num_classes, 1) };
        let net = crate::models::gcn::GcnNet::new(&vs.root(), config, graph)?;
        if init == InitRule::Pytorch {
            init::apply(&vs, Scheme::Mmaction2 { aagcn: arch == GraphArch::Aagcn })?;
        }
        Ok(Self { arch: arch.arch(), vs, net: Net::Gcn(net), images: 1, precision: Precision::Fp32, format: MemoryFormat::Contiguous })
    }

    /// The model `arch` for the input `enc` encodes: an image model for its images, or a graph
    /// model on the graph of its views' layouts ([`graph_of_encoder`]).
    pub fn for_encoder(arch: Arch, enc: &EncoderState, device: Device, init: InitRule) -> Result<Self> {
        let classes = enc.classes.len() as i64;
        match arch.graph() {
            None => Self::with_init(arch, enc.channels, classes, enc.encode.fusion.image_names().len(), device, init),
            Some(g) => Self::graph(g, &graph_of_encoder(enc)?, g.default_mode(), enc.channels, classes, device, init),
        }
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

    /// Loads a torchvision / timm state dict (see [`crate::models::weights`]).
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
        let logits = if let Net::Gcn(g) = &self.net {
            // [N, C, V, T] -> [N, 1, T, V, C]: one person a clip.
            let x = images[0].permute([0, 3, 2, 1]).unsqueeze(1).contiguous();
            g.check_input(&x.size())?;
            compute::autocast(self.vs.device(), self.precision, || g.forward_t(&x, train))
        } else {
            let images: Vec<Tensor> = images.iter().map(|t| compute::in_format(t, self.format)).collect::<Result<_>>()?;
            compute::autocast(self.vs.device(), self.precision, || match &self.net {
                Net::ResNet(r) => r.forward_t(&images[0], train),
                Net::Swin(s) => s.forward_t(&images, train),
                Net::Gcn(_) => unreachable!("the graph models are the branch above"),
            })
        };
        Ok(if self.precision == Precision::Fp32 { logits } else { logits.to_kind(tch::Kind::Float) })
    }
}

/// The graph of the views `enc` encodes: its body layout's, or with `graph-fused` the body's
/// and both hands' ([`Graph::fused`]), in the graph encoding's joint order.
pub fn graph_of_encoder(enc: &EncoderState) -> Result<Graph> {
    use skelfuse_core::Part;
    use skelfuse_data::ViewKey;
    let sel = enc.selection;
    let layout = |part: Part, dims: usize| {
        enc.views
            .get(&ViewKey::new(part, dims))
            .map(|v| v.layout)
            .ok_or_else(|| NnError::Config(format!("the encoder of {sel} has no {part:?} view of {dims} dimensions, which a graph model is built on")))
    };
    let body = layout(Part::Body, sel.body_dims)?;
    match (enc.encode.fusion, sel.hand_dims) {
        (Fusion::GraphBody, _) => Graph::of_layout(body),
        (Fusion::GraphFused, Some(d)) => Ok(Graph::fused(body, layout(Part::LeftHand, d).or_else(|_| layout(Part::RightHand, d))?)?.0),
        (Fusion::GraphFused, None) => Err(NnError::Config(format!("graph-fused needs hands; the views {sel} have none"))),
        (other, _) => Err(NnError::Config(format!("fusion {other} makes images; a graph model reads graph-body or graph-fused"))),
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
