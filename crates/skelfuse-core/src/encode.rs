//! The skeleton-to-image encoding (paper section 4) and its fusion variants (paper Fig. 3).
//!
//! A part (body, or a hand) becomes a `[C, J, T]` array: rows are joints in layout order,
//! columns are frames, channels are the normalized coordinates (x, y, z -> R, G, B). Missing
//! joints are first filled from the last earlier frame where they were present (before the
//! first sighting: from the first later one); a joint never present in the clip is 0 after
//! normalization. Hands are stacked right hand first, then left hand (the paper's order).
//!
//! Channels: an image has as many channels as the largest part it holds (3 for any 3D part, 2
//! when all parts are 2D). A 2D part inside a 3-channel image gets a zero third channel. A
//! 2-channel image goes to the model as 2 channels (its first convolution is adapted); PNG
//! previews show it with a zero blue channel.
//!
//! Every image is resized with [`crate::resize::resize_bilinear`] and scaled to the output
//! range; an encoded image never holds NaN or infinity.

use crate::error::{CoreError, Result};
use crate::graph_input::{uniform_sample, FrameSampling, GraphNorm, PreNorm};
use crate::normalize::{NormStats, PartStats};
use crate::resize::resize_bilinear_into;
use crate::sequence::{Clip, Sequence};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Number of hand rows per hand-image with two MediaPipe hands (21 + 21).
pub const HAND_ROWS_MEDIAPIPE: usize = 42;

/// How body and hands are combined into model input images (H x W = model input size).
///
/// One spelling everywhere (command line, TOML, run ids, JSON): `body`, `naive`,
/// `stacked-s1` .. `stacked-s8`, `multi2`, `multi3`, and for the graph models `graph-body`,
/// `graph-fused` ([`Fusion::NAMES`]); `stacked` alone means `stacked-s8`. Serialized as that
/// string.
///
/// The two graph encodings are not images: their rows are the joints, unresized (the body's,
/// then with `graph-fused` the left hand's and the right hand's, the order of a fused graph),
/// and their columns the frames, resampled to the width; the values are normalized as in the
/// image encodings. Their config can instead draw the frames and pre-normalize the coordinates
/// as MMAction2 does ([`crate::graph_input`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Fusion {
    /// Body only, resized to H x W (the baseline).
    Body,
    /// Body rows, then right hand, then left hand; the whole stack resized to H x W.
    Naive,
    /// Body resized to H x W; hands (2 x hand joints rows) resized to (hand rows * scale) x W and
    /// placed below: an (H + rows * scale) x W image. `scale` in 1..=8.
    Stacked { scale: u8 },
    /// Two images of H x W: body, hands (right then left).
    Multi2,
    /// Three images of H x W: body, left hand, right hand.
    Multi3,
    /// A skeleton sequence for a graph model: `[C, body joints, W]`.
    GraphBody,
    /// A skeleton sequence of the body and both hands for a fused graph:
    /// `[C, body joints + 2 x hand joints, W]`, body, left hand, right hand.
    GraphFused,
}

impl Fusion {
    /// Every accepted spelling (what `--help` and a parse error list).
    pub const NAMES: &'static [&'static str] = &[
        "body",
        "naive",
        "stacked",
        "stacked-s1",
        "stacked-s2",
        "stacked-s3",
        "stacked-s4",
        "stacked-s5",
        "stacked-s6",
        "stacked-s7",
        "stacked-s8",
        "multi2",
        "multi3",
        "graph-body",
        "graph-fused",
    ];

    /// Builds a fusion from its name and, for `stacked`, a scale in 1..=8.
    pub fn from_name(name: &str, scale: Option<u8>) -> Result<Self> {
        let f = match name {
            "body" => Fusion::Body,
            "naive" => Fusion::Naive,
            "stacked" => Fusion::Stacked { scale: scale.unwrap_or(8) },
            "multi2" => Fusion::Multi2,
            "multi3" => Fusion::Multi3,
            "graph-body" => Fusion::GraphBody,
            "graph-fused" => Fusion::GraphFused,
            other => {
                return Err(CoreError::Config(format!(
                    "unknown fusion {other:?}; valid: body, naive, stacked-s1 .. stacked-s8 (stacked = stacked-s8), multi2, multi3, graph-body, graph-fused"
                )))
            }
        };
        if scale.is_some() && !matches!(f, Fusion::Stacked { .. }) {
            return Err(CoreError::Config(format!("a scale applies to stacked only, not {name}")));
        }
        f.validate()?;
        Ok(f)
    }

    pub fn validate(&self) -> Result<()> {
        if let Fusion::Stacked { scale } = self {
            if !(1..=8).contains(scale) {
                return Err(CoreError::Config(format!("stacked scale {scale} is not in 1..=8")));
            }
        }
        Ok(())
    }

    pub fn name(&self) -> &'static str {
        match self {
            Fusion::Body => "body",
            Fusion::Naive => "naive",
            Fusion::Stacked { .. } => "stacked",
            Fusion::Multi2 => "multi2",
            Fusion::Multi3 => "multi3",
            Fusion::GraphBody => "graph-body",
            Fusion::GraphFused => "graph-fused",
        }
    }

    /// Whether the variant encodes hands.
    pub fn uses_hands(&self) -> bool {
        !matches!(self, Fusion::Body | Fusion::GraphBody)
    }

    /// Whether the variant is a skeleton sequence for a graph model rather than images.
    pub fn is_graph(&self) -> bool {
        matches!(self, Fusion::GraphBody | Fusion::GraphFused)
    }

    /// Names of the images this variant produces, in order.
    pub fn image_names(&self) -> &'static [&'static str] {
        match self {
            Fusion::Body | Fusion::Naive | Fusion::Stacked { .. } => &["image"],
            Fusion::Multi2 => &["body", "hands"],
            Fusion::Multi3 => &["body", "left", "right"],
            Fusion::GraphBody | Fusion::GraphFused => &["skeleton"],
        }
    }

    /// The graph encodings.
    pub const GRAPH: [Fusion; 2] = [Fusion::GraphBody, Fusion::GraphFused];

    /// Every image variant, with stacked at each scale 1..=8 (not the graph encodings).
    pub fn all() -> Vec<Fusion> {
        let mut v = vec![Fusion::Body, Fusion::Naive];
        v.extend((1..=8).map(|scale| Fusion::Stacked { scale }));
        v.extend([Fusion::Multi2, Fusion::Multi3]);
        v
    }
}

impl fmt::Display for Fusion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fusion::Stacked { scale } => write!(f, "stacked-s{scale}"),
            other => f.write_str(other.name()),
        }
    }
}

impl FromStr for Fusion {
    type Err = CoreError;
    /// Parses `body`, `naive`, `stacked` (scale 8), `stacked-sN`, `multi2`, `multi3`.
    fn from_str(s: &str) -> Result<Self> {
        match s.strip_prefix("stacked-s") {
            Some(n) => {
                let scale = n.parse().map_err(|_| CoreError::Config(format!("bad stacked scale in {s:?}; valid: stacked-s1 .. stacked-s8")))?;
                Fusion::from_name("stacked", Some(scale))
                    .map_err(|_| CoreError::Config(format!("fusion {s:?}: the stacked scale must be in 1..=8 (stacked-s1 .. stacked-s8)")))
            }
            None => Fusion::from_name(s, None),
        }
    }
}

impl Serialize for Fusion {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Fusion {
    /// A fusion string; the object form `{"fusion": "stacked", "scale": 4}` of earlier run
    /// directories is refused with the string to write instead.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Repr {
            Name(String),
            Old { fusion: String, scale: Option<u8> },
        }
        match Repr::deserialize(d)? {
            Repr::Name(s) => s.parse().map_err(serde::de::Error::custom),
            Repr::Old { fusion, scale } => {
                let hint = match scale {
                    Some(s) => format!("{fusion}-s{s}"),
                    None => fusion,
                };
                Err(serde::de::Error::custom(format!(
                    "fusion written as an object {{fusion, scale}} (an older run directory or config); write the string \"{hint}\" instead"
                )))
            }
        }
    }
}

/// The value range of encoded pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueRange {
    /// 0-255, for ResNet (the paper's setting).
    #[default]
    Byte,
    /// 0-1, for Swin.
    Unit,
}

impl ValueRange {
    pub fn max(self) -> f32 {
        match self {
            ValueRange::Byte => 255.0,
            ValueRange::Unit => 1.0,
        }
    }
}

/// Everything that decides how a clip becomes images.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EncodeConfig {
    pub fusion: Fusion,
    /// Model input height H.
    pub height: usize,
    /// Model input width W.
    pub width: usize,
    pub range: ValueRange,
    /// Graph encodings: how the `width` frames are taken ([`crate::graph_input`]).
    #[serde(default, skip_serializing_if = "FrameSampling::is_default")]
    pub sample: FrameSampling,
    /// Graph encodings: how coordinates are normalized ([`crate::graph_input`]).
    #[serde(default, skip_serializing_if = "GraphNorm::is_default")]
    pub normalize: GraphNorm,
}

impl EncodeConfig {
    pub fn new(fusion: Fusion, size: usize, range: ValueRange) -> Result<Self> {
        let c = Self { fusion, height: size, width: size, range, sample: FrameSampling::default(), normalize: GraphNorm::default() };
        c.validate()?;
        Ok(c)
    }

    pub fn validate(&self) -> Result<()> {
        self.fusion.validate()?;
        if self.height == 0 || self.width == 0 {
            return Err(CoreError::Config(format!("image size {}x{} has a zero side", self.height, self.width)));
        }
        crate::graph_input::check_fusion(self.fusion, self.sample, self.normalize)
    }

    /// This encoding with a graph encoding's frame sampling and normalization, checked.
    pub fn with_graph_input(self, sample: FrameSampling, normalize: GraphNorm) -> Result<Self> {
        let c = Self { sample, normalize, ..self };
        c.validate()?;
        Ok(c)
    }
}

/// One encoded image, `[channels, height, width]` row-major, values in the configured range.
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedImage {
    /// `image` for single-image variants; `body`, `hands`, `left`, `right` for multi variants.
    pub name: &'static str,
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    pub data: Vec<f32>,
}

/// A part as a normalized `[channels, joints, frames]` array in [0, 1].
#[derive(Debug, Clone)]
struct PartMatrix {
    channels: usize,
    rows: usize,
    cols: usize,
    data: Vec<f32>,
}

/// How a part's coordinates become values: the dataset's statistics, or a `PreNormalize`.
#[derive(Clone, Copy)]
enum PartNorm<'a> {
    Stats(&'a PartStats),
    Pre(PreNorm),
}

impl PartMatrix {
    fn from_sequence(seq: &Sequence, norm: PartNorm, channels: usize) -> Result<Self> {
        if let PartNorm::Stats(stats) = norm {
            if stats.dims() != seq.dims() {
                return Err(CoreError::Incompatible(format!("{}: {}D joints with {}D statistics", seq.layout, seq.dims(), stats.dims())));
            }
        }
        let (t_n, j_n, d) = (seq.frames(), seq.joints(), seq.dims());
        let (mut filled, seen) = seq.filled();
        if let PartNorm::Pre(t) = norm {
            filled.chunks_exact_mut(d).for_each(|v| t.apply(v));
        }
        let mut data = vec![0.0; channels * j_n * t_n];
        for c in 0..d {
            for j in 0..j_n {
                if !seen[j] {
                    continue;
                }
                let row = &mut data[(c * j_n + j) * t_n..(c * j_n + j + 1) * t_n];
                for (t, v) in row.iter_mut().enumerate() {
                    let x = filled[(t * j_n + j) * d + c];
                    *v = match norm {
                        PartNorm::Stats(stats) => stats.apply(c, x),
                        PartNorm::Pre(_) => x,
                    };
                }
            }
        }
        Ok(Self { channels, rows: j_n, cols: t_n, data })
    }

    fn zeros(channels: usize, rows: usize, cols: usize) -> Self {
        Self { channels, rows, cols, data: vec![0.0; channels * rows * cols] }
    }

    /// Stacks parts top to bottom (same channels and columns).
    fn vstack(parts: &[&PartMatrix]) -> Self {
        let channels = parts[0].channels;
        let cols = parts[0].cols;
        let rows = parts.iter().map(|p| p.rows).sum();
        let mut data = Vec::with_capacity(channels * rows * cols);
        for c in 0..channels {
            for p in parts {
                data.extend_from_slice(&p.data[c * p.rows * cols..(c + 1) * p.rows * cols]);
            }
        }
        Self { channels, rows, cols, data }
    }

    /// Resizes into `dst` (channel planes `stride` apart), scaled to `range`.
    fn resize_into(&self, h: usize, w: usize, range: ValueRange, dst: &mut [f32], stride: usize) {
        let m = range.max();
        resize_bilinear_into(&self.data, self.channels, self.rows, self.cols, h, w, dst, stride, |v| (v * m).clamp(0.0, m));
    }
}

/// A clip's parts, normalized, before resizing.
struct Parts {
    body: PartMatrix,
    /// Right and left hand (zeros where a hand is absent); `None` for the body fusion.
    hands: Option<(PartMatrix, PartMatrix)>,
}

fn parts(clip: &Clip, stats: &NormStats, cfg: &EncodeConfig) -> Result<Parts> {
    cfg.validate()?;
    clip.validate()?;
    let body_pre = match cfg.normalize {
        GraphNorm::PreNormalize => Some(PreNorm::of_body(&clip.body).map_err(|e| CoreError::Incompatible(format!("clip {}: {e}", clip.id)))?),
        GraphNorm::Stats => None,
    };
    let body_norm = body_pre.map_or(PartNorm::Stats(&stats.body), PartNorm::Pre);
    if !cfg.fusion.uses_hands() {
        return Ok(Parts { body: PartMatrix::from_sequence(&clip.body, body_norm, clip.body.dims())?, hands: None });
    }
    let hand_stats = match body_pre {
        Some(_) => None,
        None => Some(stats.hands.as_ref().ok_or_else(|| CoreError::Incompatible(format!("fusion {} needs hand statistics", cfg.fusion)))?),
    };
    let reference_hand = clip
        .right_hand
        .as_ref()
        .or(clip.left_hand.as_ref())
        .ok_or_else(|| CoreError::Incompatible(format!("fusion {} needs hands; clip {} has none", cfg.fusion, clip.id)))?;
    let hand_dims = reference_hand.dims();
    let channels = clip.body.dims().max(hand_dims);
    let hand_joints = reference_hand.joints();
    let t = clip.frames();
    let hand = |s: &Option<Sequence>| -> Result<PartMatrix> {
        match s {
            Some(s) if s.joints() != hand_joints || s.dims() != hand_dims => {
                Err(CoreError::Incompatible(format!("clip {}: left and right hands differ in layout or dims", clip.id)))
            }
            Some(s) => {
                let norm = match (body_pre, hand_stats) {
                    (Some(b), _) => PartNorm::Pre(PreNorm::of_hand(s, &clip.body, b)),
                    (None, Some(st)) => PartNorm::Stats(st),
                    (None, None) => unreachable!("hand statistics are looked up without a PreNormalize"),
                };
                PartMatrix::from_sequence(s, norm, channels)
            }
            None => Ok(PartMatrix::zeros(channels, hand_joints, t)),
        }
    };
    let body = PartMatrix::from_sequence(&clip.body, body_norm, channels)?;
    let right = hand(&clip.right_hand)?;
    let left = hand(&clip.left_hand)?;
    Ok(Parts { body, hands: Some((right, left)) })
}

impl Parts {
    fn shapes(&self, cfg: &EncodeConfig) -> Vec<(usize, usize, usize)> {
        let hand_joints = self.hands.as_ref().map_or(0, |(r, _)| r.rows);
        output_shapes(cfg, self.body.channels, self.body.channels, self.body.rows, hand_joints)
    }

    /// Writes the images into `out` (one `[C, H, W]` slice per image, of [`Self::shapes`]);
    /// `seed` seeds a graph encoding's training draw of frames (none: evaluation's).
    fn write(&self, cfg: &EncodeConfig, out: &mut [&mut [f32]], seed: Option<u64>) {
        if cfg.fusion.is_graph() {
            return self.write_graph(cfg, out, seed);
        }
        let (h, w, range) = (cfg.height, cfg.width, cfg.range);
        let body = &self.body;
        let Some((right, left)) = &self.hands else {
            body.resize_into(h, w, range, out[0], h * w);
            return;
        };
        let both = || PartMatrix::vstack(&[right, left]);
        match cfg.fusion {
            Fusion::Body | Fusion::GraphBody | Fusion::GraphFused => unreachable!("the body and graph fusions have no hand images"),
            Fusion::Naive => PartMatrix::vstack(&[body, right, left]).resize_into(h, w, range, out[0], h * w),
            Fusion::Stacked { scale } => {
                let hands = both();
                let hand_h = hands.rows * scale as usize;
                let stride = (h + hand_h) * w;
                body.resize_into(h, w, range, out[0], stride);
                hands.resize_into(hand_h, w, range, &mut out[0][h * w..], stride);
            }
            Fusion::Multi2 => {
                body.resize_into(h, w, range, out[0], h * w);
                both().resize_into(h, w, range, out[1], h * w);
            }
            Fusion::Multi3 => {
                body.resize_into(h, w, range, out[0], h * w);
                left.resize_into(h, w, range, out[1], h * w);
                right.resize_into(h, w, range, out[2], h * w);
            }
        }
    }

    /// A graph encoding: the joints stay rows (body, then left and right hand), the frames are
    /// resampled or drawn to the width; statistics-normalized values are scaled to the range.
    fn write_graph(&self, cfg: &EncodeConfig, out: &mut [&mut [f32]], seed: Option<u64>) {
        let all = match &self.hands {
            Some((right, left)) => PartMatrix::vstack(&[&self.body, left, right]),
            None => self.body.clone(),
        };
        let (rows, cols, w) = (all.rows, all.cols, cfg.width);
        let m = cfg.range.max();
        let pre = cfg.normalize == GraphNorm::PreNormalize;
        let post = move |v: f32| if pre { v } else { (v * m).clamp(0.0, m) };
        match cfg.sample {
            FrameSampling::Resample => resize_bilinear_into(&all.data, all.channels, rows, cols, rows, w, out[0], rows * w, post),
            FrameSampling::Uniform => {
                let idx = uniform_sample(cols, w, seed);
                for (dst, src) in out[0].chunks_exact_mut(w).zip(all.data.chunks_exact(cols)) {
                    for (v, &t) in dst.iter_mut().zip(&idx) {
                        *v = post(src[t]);
                    }
                }
            }
        }
    }
}

/// Encodes one clip into the images of `cfg.fusion`, with statistics fitted on training data.
///
/// Errors where the clip has no frames, where a hand variant meets a clip without hands or
/// statistics without hand statistics, or where dims and statistics disagree.
pub fn encode(clip: &Clip, stats: &NormStats, cfg: &EncodeConfig) -> Result<Vec<EncodedImage>> {
    encode_drawn(clip, stats, cfg, None)
}

/// [`encode`] with a training draw of a graph encoding's frames seeded `seed` (none:
/// evaluation's fixed draw; [`encode_into_drawn`]).
pub fn encode_drawn(clip: &Clip, stats: &NormStats, cfg: &EncodeConfig, seed: Option<u64>) -> Result<Vec<EncodedImage>> {
    let p = parts(clip, stats, cfg)?;
    let shapes = p.shapes(cfg);
    let mut data: Vec<Vec<f32>> = shapes.iter().map(|(c, h, w)| vec![0.0; c * h * w]).collect();
    p.write(cfg, &mut data.iter_mut().map(|d| d.as_mut_slice()).collect::<Vec<_>>(), seed);
    Ok(data
        .into_iter()
        .zip(shapes)
        .zip(cfg.fusion.image_names())
        .map(|((data, (channels, height, width)), name)| EncodedImage { name, channels, height, width, data })
        .collect())
}

/// [`encode`] written straight into `out`, one `[C, H, W]` slice per image of the fusion (of
/// the lengths [`output_shapes`] gives), without intermediate images. Returns the shapes.
pub fn encode_into(clip: &Clip, stats: &NormStats, cfg: &EncodeConfig, out: &mut [&mut [f32]]) -> Result<Vec<(usize, usize, usize)>> {
    encode_into_drawn(clip, stats, cfg, out, None)
}

/// [`encode_into`] with a training draw: `seed` seeds the frames a graph encoding with
/// `sample = "uniform"` takes ([`crate::graph_input::uniform_sample`]; none: evaluation's fixed
/// draw). Every other encoding ignores it.
pub fn encode_into_drawn(clip: &Clip, stats: &NormStats, cfg: &EncodeConfig, out: &mut [&mut [f32]], seed: Option<u64>) -> Result<Vec<(usize, usize, usize)>> {
    let p = parts(clip, stats, cfg)?;
    let shapes = p.shapes(cfg);
    if out.len() != shapes.len() || out.iter().zip(&shapes).any(|(o, (c, h, w))| o.len() != c * h * w) {
        return Err(CoreError::Shape(format!(
            "clip {}: output buffers of {:?} values for images {shapes:?}",
            clip.id,
            out.iter().map(|o| o.len()).collect::<Vec<_>>()
        )));
    }
    p.write(cfg, out, seed);
    Ok(shapes)
}

/// The `(channels, height, width)` of each image `encode` returns for a clip whose body has
/// `body_dims` and `body_joints`, hands `hand_dims` and `hand_joints` joints per hand.
pub fn output_shapes(cfg: &EncodeConfig, body_dims: usize, hand_dims: usize, body_joints: usize, hand_joints: usize) -> Vec<(usize, usize, usize)> {
    let (h, w) = (cfg.height, cfg.width);
    let c = if cfg.fusion.uses_hands() { body_dims.max(hand_dims) } else { body_dims };
    match cfg.fusion {
        Fusion::Body | Fusion::Naive => vec![(c, h, w)],
        Fusion::Stacked { scale } => vec![(c, h + 2 * hand_joints * scale as usize, w)],
        Fusion::Multi2 => vec![(c, h, w); 2],
        Fusion::Multi3 => vec![(c, h, w); 3],
        Fusion::GraphBody => vec![(c, body_joints, w)],
        Fusion::GraphFused => vec![(c, body_joints + 2 * hand_joints, w)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fusion_names_parse_and_print() {
        for f in Fusion::all().into_iter().chain(Fusion::GRAPH) {
            assert_eq!(f.to_string().parse::<Fusion>().unwrap(), f);
        }
        assert_eq!("stacked".parse::<Fusion>().unwrap(), Fusion::Stacked { scale: 8 });
        assert!("stacked-s9".parse::<Fusion>().is_err());
        assert!("stacked-s0".parse::<Fusion>().is_err());
        assert!(Fusion::from_name("naive", Some(2)).is_err());
        assert!("late".parse::<Fusion>().is_err());
    }
}
