//! ResNet-18 and ResNet-50 in torchvision's layout: the parameter paths are torchvision's
//! `state_dict` keys (`conv1`, `bn1`, `layer{1-4}.{i}.conv{1-3}`, `bn{1-3}`,
//! `downsample.{0,1}`, `fc`), so torchvision checkpoints load by name.
//!
//! # Shapes
//! Input `[batch, in_channels, H, W]` (any H, W of at least 32; 2 or 3 channels), output
//! `[batch, num_classes]` logits.

use serde::{Deserialize, Serialize};
use tch::nn::{self, ModuleT};
use tch::Tensor;

/// Which ResNet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResNetDepth {
    R18,
    R50,
}

/// A ResNet's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ResNetConfig {
    pub depth: ResNetDepth,
    pub in_channels: i64,
    pub num_classes: i64,
}

impl ResNetConfig {
    pub fn resnet18(in_channels: i64, num_classes: i64) -> Self {
        Self { depth: ResNetDepth::R18, in_channels, num_classes }
    }
    pub fn resnet50(in_channels: i64, num_classes: i64) -> Self {
        Self { depth: ResNetDepth::R50, in_channels, num_classes }
    }
    fn blocks(&self) -> [i64; 4] {
        match self.depth {
            ResNetDepth::R18 => [2, 2, 2, 2],
            ResNetDepth::R50 => [3, 4, 6, 3],
        }
    }
    fn expansion(&self) -> i64 {
        match self.depth {
            ResNetDepth::R18 => 1,
            ResNetDepth::R50 => 4,
        }
    }
    /// Channels into the classifier.
    pub fn features(&self) -> i64 {
        512 * self.expansion()
    }
}

fn conv(p: nn::Path, cin: i64, cout: i64, k: i64, stride: i64, padding: i64) -> nn::Conv2D {
    nn::conv2d(p, cin, cout, k, nn::ConvConfig { stride, padding, bias: false, ..Default::default() })
}

fn bn(p: nn::Path, c: i64) -> nn::BatchNorm {
    // torchvision: eps 1e-5, momentum 0.1.
    nn::batch_norm2d(p, c, nn::BatchNormConfig { eps: 1e-5, momentum: 0.1, ..Default::default() })
}

#[derive(Debug)]
struct Block {
    convs: Vec<(nn::Conv2D, nn::BatchNorm)>,
    downsample: Option<(nn::Conv2D, nn::BatchNorm)>,
}

impl Block {
    fn new(p: nn::Path, cfg: &ResNetConfig, cin: i64, planes: i64, stride: i64) -> Self {
        let exp = cfg.expansion();
        let convs = match cfg.depth {
            ResNetDepth::R18 => vec![
                (conv(&p / "conv1", cin, planes, 3, stride, 1), bn(&p / "bn1", planes)),
                (conv(&p / "conv2", planes, planes, 3, 1, 1), bn(&p / "bn2", planes)),
            ],
            // torchvision's ResNet v1.5: the stride sits on the 3x3 convolution.
            ResNetDepth::R50 => vec![
                (conv(&p / "conv1", cin, planes, 1, 1, 0), bn(&p / "bn1", planes)),
                (conv(&p / "conv2", planes, planes, 3, stride, 1), bn(&p / "bn2", planes)),
                (conv(&p / "conv3", planes, planes * exp, 1, 1, 0), bn(&p / "bn3", planes * exp)),
            ],
        };
        let downsample = (stride != 1 || cin != planes * exp).then(|| {
            let d = &p / "downsample";
            (conv(&d / "0", cin, planes * exp, 1, stride, 0), bn(&d / "1", planes * exp))
        });
        Self { convs, downsample }
    }

    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        let n = self.convs.len();
        let mut y = xs.shallow_clone();
        for (i, (c, b)) in self.convs.iter().enumerate() {
            y = y.apply(c).apply_t(b, train);
            if i + 1 < n {
                y = y.relu();
            }
        }
        let shortcut = match &self.downsample {
            Some((c, b)) => xs.apply(c).apply_t(b, train),
            None => xs.shallow_clone(),
        };
        (y + shortcut).relu()
    }
}

/// ResNet-18/50.
#[derive(Debug)]
pub struct ResNet {
    pub config: ResNetConfig,
    conv1: nn::Conv2D,
    bn1: nn::BatchNorm,
    layers: Vec<Vec<Block>>,
    fc: nn::Linear,
}

impl ResNet {
    pub fn new(p: &nn::Path, config: ResNetConfig) -> Self {
        let conv1 = conv(p / "conv1", config.in_channels, 64, 7, 2, 3);
        let bn1 = bn(p / "bn1", 64);
        let mut cin = 64;
        let mut layers = Vec::new();
        for (li, (&n, planes)) in config.blocks().iter().zip([64, 128, 256, 512]).enumerate() {
            let lp = p / format!("layer{}", li + 1);
            let mut blocks = Vec::new();
            for b in 0..n {
                let stride = if b == 0 && li > 0 { 2 } else { 1 };
                blocks.push(Block::new(&lp / b.to_string(), &config, cin, planes, stride));
                cin = planes * config.expansion();
            }
            layers.push(blocks);
        }
        let fc = nn::linear(p / "fc", config.features(), config.num_classes, Default::default());
        Self { config, conv1, bn1, layers, fc }
    }

    /// Pooled features `[batch, features]`.
    pub fn features_t(&self, xs: &Tensor, train: bool) -> Tensor {
        // [b, c, h, w] -> [b, 64, h/4, w/4]
        let mut y = xs.apply(&self.conv1).apply_t(&self.bn1, train).relu().max_pool2d([3, 3], [2, 2], [1, 1], [1, 1], false);
        for layer in &self.layers {
            for block in layer {
                y = block.forward_t(&y, train);
            }
        }
        // [b, C, h/32, w/32] -> [b, C]
        y.adaptive_avg_pool2d([1, 1]).flatten(1, -1)
    }
}

impl ModuleT for ResNet {
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        self.features_t(xs, train).apply(&self.fc)
    }
}
