//! SwinV2-T in timm's `swinv2_tiny_window8_256` layout: parameter paths are timm's
//! `state_dict` keys (`patch_embed.proj`, `patch_embed.norm`, `layers.{s}.downsample.{reduction,norm}`,
//! `layers.{s}.blocks.{b}.{norm1, attn.{logit_scale, q_bias, v_bias, qkv, proj, cpb_mlp.0, cpb_mlp.2}, norm2, mlp.fc1, mlp.fc2}`,
//! `norm`, `head.fc`).
//!
//! Differences from timm, all documented choices:
//! - **Input sizes**: the image is padded with zeros at the bottom and right, each axis to the
//!   smallest length at which every stage's map either splits into whole windows or is not larger
//!   than the window ([`SwinConfig::padded_len`]): with patch 4, three 2x merges and window 8
//!   that is 32, 64, 128 or 256 up to 256, and multiples of 256 above. A 256 x 256 input is
//!   unchanged, a stacked (256 + 42 s) x 256 input becomes 512 x 256, a 64 x 64 one stays
//!   64 x 64. As in timm, a stage whose map is not larger than the window along an axis uses the
//!   map size as window there and no shift.
//! - **Multi-image embedding** (`images` = 2 or 3): one patch-embedding convolution per image,
//!   `patch_embed.proj.{i}`, whose outputs are concatenated to the 96 channels: multi2 maps the
//!   body image to channels 0-63 and the hands image to 64-95; multi3 maps body, left hand and
//!   right hand to 32 channels each. A timm checkpoint's `patch_embed.proj` is split along its
//!   output channels in the same way (see [`split_patch_embed`]).
//!
//! # Shapes
//! Input: `images` tensors `[batch, C, H, W]` (C = 2 or 3); output `[batch, classes]`.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SwinConfig {
    pub in_channels: i64,
    pub num_classes: i64,
    pub embed_dim: i64,
    pub depths: Vec<i64>,
    pub heads: Vec<i64>,
    pub window: i64,
    pub mlp_ratio: i64,
    pub drop_path: f64,
    /// Input images (1, or 2/3 for the multi-image embeddings).
    pub images: usize,
}

impl SwinConfig {
    /// timm `swinv2_tiny_window8_256`.
    pub fn tiny(in_channels: i64, num_classes: i64, images: usize) -> Self {
        Self { in_channels, num_classes, embed_dim: 96, depths: vec![2, 2, 6, 2], heads: vec![3, 6, 12, 24], window: 8, mlp_ratio: 4, drop_path: 0.1, images }
    }

    /// Output channels of each image's patch embedding.
    pub fn embed_split(&self) -> Vec<i64> {
        match self.images {
            1 => vec![self.embed_dim],
            2 => vec![self.embed_dim * 2 / 3, self.embed_dim / 3],
            _ => vec![self.embed_dim / 3; 3],
        }
    }

    /// The length an input axis of `len` pixels is zero-padded to: the smallest `L >= len`, a
    /// multiple of `unit` = patch x 2^merges, whose stage maps `L / patch / 2^s` are each a
    /// multiple of the window or at most the window. With `k = L / unit` the last stage has `k`
    /// cells and stage `s` has `k * 2^(merges - s)`, so `k` must be a power of two up to the
    /// window, or a multiple of the window.
    pub fn padded_len(&self, len: i64) -> i64 {
        let unit = 4 * (1 << (self.depths.len() - 1));
        let k = (len.max(1) + unit - 1) / unit;
        let k = if k <= self.window { (k as u64).next_power_of_two() as i64 } else { (k + self.window - 1) / self.window * self.window };
        k * unit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padding_gives_whole_windows_or_small_maps_at_every_stage() {
        let c = SwinConfig::tiny(3, 2, 1);
        let cases =
            [(1, 32), (32, 32), (33, 64), (64, 64), (65, 128), (106, 128), (129, 256), (232, 256), (256, 256), (257, 512), (424, 512), (512, 512), (600, 768)];
        for (len, want) in cases {
            assert_eq!(c.padded_len(len), want, "{len}");
        }
        for len in 1..2000 {
            let l = c.padded_len(len);
            assert!(l >= len);
            for s in 0..4 {
                let cells = l / 4 / (1 << s);
                assert!(cells % 8 == 0 || cells <= 8, "{len} -> {l}: stage {s} has {cells}");
            }
            // Smallest such length.
            let smaller_ok = (len..l).filter(|m| m % 32 == 0).any(|m| {
                (0..4).all(|s| {
                    let cells = m / 4 / (1 << s);
                    cells % 8 == 0 || cells <= 8
                })
            });
            assert!(!smaller_ok, "{len} -> {l} is not the smallest");
        }
    }
}

fn layer_norm(p: nn::Path, d: i64) -> nn::LayerNorm {
    nn::layer_norm(p, vec![d], nn::LayerNormConfig { eps: 1e-5, ..Default::default() })
}

fn linear(p: nn::Path, i: i64, o: i64, bias: bool) -> nn::Linear {
    nn::linear(p, i, o, nn::LinearConfig { bias, ..Default::default() })
}

/// Per-axis window and shift for a map of `res`, as timm's `_calc_window_shift`.
fn window_shift(res: (i64, i64), window: i64, shift: i64) -> ((i64, i64), (i64, i64)) {
    let w = (res.0.min(window), res.1.min(window));
    let s = (if res.0 <= window { 0 } else { shift }, if res.1 <= window { 0 } else { shift });
    (w, s)
}

#[derive(Debug)]
struct Attention {
    heads: i64,
    logit_scale: Tensor,
    q_bias: Tensor,
    v_bias: Tensor,
    qkv: nn::Linear,
    proj: nn::Linear,
    cpb0: nn::Linear,
    cpb2: nn::Linear,
}

impl Attention {
    fn new(p: nn::Path, dim: i64, heads: i64) -> Self {
        let logit_scale = p.var("logit_scale", &[heads, 1, 1], nn::Init::Const(10f64.ln()));
        let q_bias = p.var("q_bias", &[dim], nn::Init::Const(0.0));
        let v_bias = p.var("v_bias", &[dim], nn::Init::Const(0.0));
        let qkv = linear(&p / "qkv", dim, dim * 3, false);
        let proj = linear(&p / "proj", dim, dim, true);
        let cpb = &p / "cpb_mlp";
        let cpb0 = linear(&cpb / "0", 2, 512, true);
        let cpb2 = linear(&cpb / "2", 512, heads, false);
        Self { heads, logit_scale, q_bias, v_bias, qkv, proj, cpb0, cpb2 }
    }

    /// The continuous position bias `[heads, N, N]` of a `w`-sized window.
    fn position_bias(&self, w: (i64, i64)) -> Tensor {
        let dev = self.logit_scale.device();
        let (wh, ww) = w;
        let norm = |n: i64| if n > 1 { (n - 1) as f64 } else { 1.0 };
        let ch = Tensor::arange_start(-(wh - 1), wh, (Kind::Float, dev)) / norm(wh);
        let cw = Tensor::arange_start(-(ww - 1), ww, (Kind::Float, dev)) / norm(ww);
        let grid = Tensor::meshgrid_indexing(&[ch, cw], "ij");
        // [2wh-1, 2ww-1, 2], scaled to [-8, 8] then log-spaced.
        let table = Tensor::stack(&grid, -1) * 8.0;
        let table = table.sign() * (table.abs() + 1.0).log2() / 3.0;
        let bias_table = table.apply(&self.cpb0).relu().apply(&self.cpb2).view([-1, self.heads]);
        // Pair-wise relative position index.
        let ih = Tensor::arange(wh, (Kind::Int64, dev)).repeat_interleave_self_int(ww, 0, None);
        let iw = Tensor::arange(ww, (Kind::Int64, dev)).repeat([wh]);
        let dh = ih.unsqueeze(1) - ih.unsqueeze(0) + (wh - 1);
        let dw = iw.unsqueeze(1) - iw.unsqueeze(0) + (ww - 1);
        let index = dh * (2 * ww - 1) + dw;
        let n = wh * ww;
        let bias = bias_table.index_select(0, &index.view([-1])).view([n, n, self.heads]).permute([2, 0, 1]);
        bias.sigmoid() * 16.0
    }

    /// `x`: `[windows * batch, N, C]`; `mask`: `[windows, N, N]`.
    fn forward(&self, x: &Tensor, w: (i64, i64), mask: Option<&Tensor>) -> Tensor {
        let (b, n, c) = x.size3().expect("[B, N, C]");
        let bias = Tensor::cat(&[&self.q_bias, &self.q_bias.zeros_like(), &self.v_bias], 0);
        let qkv = x.linear(&self.qkv.ws, Some(&bias)).reshape([b, n, 3, self.heads, -1]).permute([2, 0, 3, 1, 4]);
        let (q, k, v) = (qkv.get(0), qkv.get(1), qkv.get(2));
        let normalize = |t: &Tensor| t / t.norm_scalaropt_dim(2, &[-1i64][..], true).clamp_min(1e-12);
        let attn = normalize(&q).matmul(&normalize(&k).transpose(-2, -1));
        let scale = self.logit_scale.clamp_max(100f64.ln()).exp();
        let mut attn = attn * scale + self.position_bias(w).unsqueeze(0);
        if let Some(m) = mask {
            let nw = m.size()[0];
            attn = (attn.view([-1, nw, self.heads, n, n]) + m.unsqueeze(1).unsqueeze(0)).view([-1, self.heads, n, n]);
        }
        let attn = attn.softmax(-1, Kind::Float);
        attn.matmul(&v).transpose(1, 2).reshape([b, n, c]).apply(&self.proj)
    }
}

#[derive(Debug)]
struct Block {
    attn: Attention,
    norm1: nn::LayerNorm,
    fc1: nn::Linear,
    fc2: nn::Linear,
    norm2: nn::LayerNorm,
    window: i64,
    shift: i64,
    drop_path: f64,
}

fn window_partition(x: &Tensor, w: (i64, i64)) -> Tensor {
    let (b, h, wd, c) = x.size4().expect("[B, H, W, C]");
    x.view([b, h / w.0, w.0, wd / w.1, w.1, c]).permute([0, 1, 3, 2, 4, 5]).reshape([-1, w.0 * w.1, c])
}

fn window_reverse(x: &Tensor, w: (i64, i64), h: i64, wd: i64) -> Tensor {
    let c = x.size()[2];
    x.view([-1, h / w.0, wd / w.1, w.0, w.1, c]).permute([0, 1, 3, 2, 4, 5]).reshape([-1, h, wd, c])
}

/// The shifted-window mask `[windows, N, N]` (0 within a region, -100 across), as timm's.
fn shift_mask(h: i64, wd: i64, w: (i64, i64), s: (i64, i64), device: tch::Device) -> Tensor {
    let mut img = vec![0f32; (h * wd) as usize];
    let ranges = |n: i64, win: i64, sh: i64| [(0, n - win), (n - win, n - sh), (n - sh, n)];
    let mut cnt = 0.0;
    for (h0, h1) in ranges(h, w.0, s.0) {
        for (w0, w1) in ranges(wd, w.1, s.1) {
            for y in h0.max(0)..h1 {
                for x in w0.max(0)..w1 {
                    img[(y * wd + x) as usize] = cnt;
                }
            }
            cnt += 1.0;
        }
    }
    let m = window_partition(&Tensor::from_slice(&img).view([1, h, wd, 1]), w).squeeze_dim(-1);
    let d = m.unsqueeze(1) - m.unsqueeze(2);
    d.ne(0.0).to_kind(Kind::Float).to_device(device) * -100.0
}

impl Block {
    fn new(p: nn::Path, dim: i64, heads: i64, window: i64, shift: i64, mlp_ratio: i64, drop_path: f64) -> Self {
        Self {
            attn: Attention::new(&p / "attn", dim, heads),
            norm1: layer_norm(&p / "norm1", dim),
            fc1: linear(&p / "mlp" / "fc1", dim, dim * mlp_ratio, true),
            fc2: linear(&p / "mlp" / "fc2", dim * mlp_ratio, dim, true),
            norm2: layer_norm(&p / "norm2", dim),
            window,
            shift,
            drop_path,
        }
    }

    fn drop(&self, x: Tensor, train: bool) -> Tensor {
        if !train || self.drop_path == 0.0 {
            return x;
        }
        let keep = 1.0 - self.drop_path;
        let b = x.size()[0];
        let mut shape = vec![b];
        shape.extend(std::iter::repeat_n(1, x.dim() - 1));
        let mut m = Tensor::empty(&shape[..], (x.kind(), x.device()));
        let _ = m.bernoulli_float_(keep);
        x * m / keep
    }

    /// `x`: `[B, H, W, C]`.
    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let (b, h, wd, c) = x.size4().expect("[B, H, W, C]");
        let (w, s) = window_shift((h, wd), self.window, self.shift);
        let shifted = if s != (0, 0) { x.roll([-s.0, -s.1], [1, 2]) } else { x.shallow_clone() };
        let windows = window_partition(&shifted, w);
        let mask = (s != (0, 0)).then(|| shift_mask(h, wd, w, s, x.device()));
        let attn = self.attn.forward(&windows, w, mask.as_ref());
        let mut y = window_reverse(&attn, w, h, wd);
        if s != (0, 0) {
            y = y.roll([s.0, s.1], [1, 2]);
        }
        let x = x + self.drop(y.apply(&self.norm1), train);
        let m = x.reshape([b, -1, c]).apply(&self.fc1).gelu("none").apply(&self.fc2).apply(&self.norm2);
        &x + self.drop(m.reshape([b, h, wd, c]), train)
    }
}

#[derive(Debug)]
struct Merge {
    reduction: nn::Linear,
    norm: nn::LayerNorm,
}

impl Merge {
    /// `[B, H, W, C]` -> `[B, H/2, W/2, 2C]`, concatenating the 2x2 neighbours in timm's order
    /// (row offset fastest).
    fn forward(&self, x: &Tensor) -> Tensor {
        let (b, h, w, c) = x.size4().expect("[B, H, W, C]");
        let x = x.constant_pad_nd([0, 0, 0, w % 2, 0, h % 2]);
        let (h, w) = ((h + 1) / 2, (w + 1) / 2);
        x.reshape([b, h, 2, w, 2, c]).permute([0, 1, 3, 4, 2, 5]).flatten(3, -1).apply(&self.reduction).apply(&self.norm)
    }
}

/// SwinV2 (tiny by default).
#[derive(Debug)]
pub struct SwinV2 {
    pub config: SwinConfig,
    proj: Vec<nn::Conv2D>,
    patch_norm: nn::LayerNorm,
    stages: Vec<(Option<Merge>, Vec<Block>)>,
    norm: nn::LayerNorm,
    head: nn::Linear,
}

impl SwinV2 {
    pub fn new(p: &nn::Path, config: SwinConfig) -> Self {
        let pe = p / "patch_embed";
        let conv = |q: nn::Path, o: i64| nn::conv2d(q, config.in_channels, o, 4, nn::ConvConfig { stride: 4, ..Default::default() });
        let proj = if config.images == 1 {
            vec![conv(&pe / "proj", config.embed_dim)]
        } else {
            config.embed_split().iter().enumerate().map(|(i, &o)| conv(&pe / "proj" / i.to_string(), o)).collect()
        };
        let patch_norm = layer_norm(&pe / "norm", config.embed_dim);
        let total: i64 = config.depths.iter().sum();
        let mut k = 0;
        let mut stages = Vec::new();
        let mut dim = config.embed_dim;
        for (s, (&depth, &heads)) in config.depths.iter().zip(&config.heads).enumerate() {
            let sp = p / "layers" / s.to_string();
            let merge = (s > 0).then(|| {
                let d = &sp / "downsample";
                let m = Merge { reduction: linear(&d / "reduction", dim * 4, dim * 2, false), norm: layer_norm(&d / "norm", dim * 2) };
                dim *= 2;
                m
            });
            let blocks = (0..depth)
                .map(|b| {
                    let dp = if total > 1 { config.drop_path * k as f64 / (total - 1) as f64 } else { 0.0 };
                    k += 1;
                    let shift = if b % 2 == 1 { config.window / 2 } else { 0 };
                    Block::new(&sp / "blocks" / b.to_string(), dim, heads, config.window, shift, config.mlp_ratio, dp)
                })
                .collect();
            stages.push((merge, blocks));
        }
        let norm = layer_norm(p / "norm", dim);
        let head = linear(p / "head" / "fc", dim, config.num_classes, true);
        Self { config, proj, patch_norm, stages, norm, head }
    }

    pub fn forward_t(&self, images: &[Tensor], train: bool) -> Tensor {
        let embedded: Vec<Tensor> = images
            .iter()
            .zip(&self.proj)
            .map(|(x, conv)| {
                let (h, w) = (x.size()[2], x.size()[3]);
                let ph = self.config.padded_len(h) - h;
                let pw = self.config.padded_len(w) - w;
                x.constant_pad_nd([0, pw, 0, ph]).apply(conv)
            })
            .collect();
        // [B, 96, H/4, W/4] -> [B, H/4, W/4, 96]
        let mut x = Tensor::cat(&embedded, 1).permute([0, 2, 3, 1]).apply(&self.patch_norm);
        for (merge, blocks) in &self.stages {
            if let Some(mg) = merge {
                x = mg.forward(&x);
            }
            for b in blocks {
                x = b.forward_t(&x, train);
            }
        }
        x.apply(&self.norm).mean_dim(&[1i64, 2][..], false, Kind::Float).apply(&self.head)
    }
}

/// Splits a timm checkpoint's `patch_embed.proj.{weight,bias}` along the output channels into
/// `patch_embed.proj.{i}.*` for the multi-image embedding (multi2: 64 + 32, multi3: 32 x 3).
pub fn split_patch_embed(weights: &mut BTreeMap<String, Tensor>, split: &[i64]) {
    if split.len() < 2 {
        return;
    }
    for suffix in ["weight", "bias"] {
        if let Some(t) = weights.remove(&format!("patch_embed.proj.{suffix}")) {
            let mut start = 0;
            for (i, &n) in split.iter().enumerate() {
                weights.insert(format!("patch_embed.proj.{i}.{suffix}"), t.narrow(0, start, n));
                start += n;
            }
        }
    }
}

impl Module for SwinV2 {
    fn forward(&self, xs: &Tensor) -> Tensor {
        self.forward_t(&[xs.shallow_clone()], false)
    }
}
