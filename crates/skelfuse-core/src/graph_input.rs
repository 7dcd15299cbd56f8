//! MMAction2's skeleton preprocessing, as options of the graph encodings (`graph-body`,
//! `graph-fused`):
//!
//! - [`FrameSampling::Uniform`] is MMAction2's `UniformSampleFrames` with one clip: the
//!   sequence is cut into `size` equal segments and one frame is drawn from each (a sequence
//!   shorter than `size` is looped from a start); training draws anew every epoch, evaluation
//!   takes one fixed draw ([`uniform_sample`]). The default, [`FrameSampling::Resample`],
//!   resamples the frames bilinearly to `size`, as the image encodings do.
//! - [`GraphNorm::PreNormalize`] is MMAction2's `PreNormalize2D` and `PreNormalize3D` in place
//!   of the dataset statistics ([`PreNorm`]): image coordinates go to [-1, 1]; a 3D body is
//!   centred on its spine joint in its first frame and turned so that its spine (root to spine
//!   joint) is the z axis and its shoulders (right to left) the x axis, in metres. The default,
//!   [`GraphNorm::Stats`], is the image encodings' min-max normalization.

use crate::encode::Fusion;
use crate::error::{CoreError, Result};
use crate::layout::Layout;
use crate::sequence::{CoordSpace, Sequence};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// How a graph encoding gets its fixed number of frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameSampling {
    /// Bilinear resampling of the whole sequence to the width (every encoding's default).
    #[default]
    Resample,
    /// MMAction2's `UniformSampleFrames`: one frame drawn from each of `size` equal segments.
    Uniform,
}

/// How a graph encoding normalizes coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GraphNorm {
    /// The dataset's min-max statistics, scaled to the value range (every encoding's default).
    #[default]
    Stats,
    /// MMAction2's `PreNormalize2D` / `PreNormalize3D`; values are not scaled or clamped.
    PreNormalize,
}

impl FrameSampling {
    pub const NAMES: &'static [&'static str] = &["resample", "uniform"];

    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "resample" => Ok(Self::Resample),
            "uniform" => Ok(Self::Uniform),
            _ => Err(CoreError::Config(format!("frame sampling {name:?}; valid: {}", Self::NAMES.join(", ")))),
        }
    }

    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// The spelling in a config (`resample`, `uniform`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Resample => "resample",
            Self::Uniform => "uniform",
        }
    }
}

impl GraphNorm {
    pub const NAMES: &'static [&'static str] = &["stats", "pre-normalize"];

    /// The spelling in a config (`stats`, `pre-normalize`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Stats => "stats",
            Self::PreNormalize => "pre-normalize",
        }
    }

    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "stats" => Ok(Self::Stats),
            "pre-normalize" => Ok(Self::PreNormalize),
            _ => Err(CoreError::Config(format!("graph normalization {name:?}; valid: {}", Self::NAMES.join(", ")))),
        }
    }

    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

/// Refuses MMAction2's preprocessing (anything but the defaults) on an image fusion.
pub fn check_fusion(fusion: Fusion, sample: FrameSampling, normalize: GraphNorm) -> Result<()> {
    if (sample.is_default() && normalize.is_default()) || fusion.is_graph() {
        return Ok(());
    }
    Err(CoreError::Config(format!(
        "encoding.sample and encoding.normalize are options of the graph encodings (graph-body, graph-fused), not of fusion {fusion}"
    )))
}

/// The seed of evaluation's fixed draw (MMAction2's test-mode seed).
pub const EVAL_SEED: u64 = 255;

/// The frame indices `UniformSampleFrames` (one clip) takes from a sequence of `frames` frames
/// for a clip of `len`: with `seed`, a training draw (a start drawn for a sequence shorter than
/// `len`); without, evaluation's fixed draw (seeded with [`EVAL_SEED`], a shorter sequence
/// looped from frame 0). The three cases are MMAction2's; the random numbers are this crate's
/// (ChaCha8), not NumPy's, so a draw has MMAction2's distribution, not its values.
///
/// - `frames < len`: `len` consecutive frames from the start, modulo `frames`;
/// - `len <= frames < 2 len`: every frame but `frames - len` of them, the skipped ones drawn
///   without replacement among `len + 1` gaps;
/// - otherwise: segment `i` is `[i frames / len, (i + 1) frames / len)`, one frame drawn from
///   each.
///
/// # Panics
/// If `frames` or `len` is 0 (internal contract: encoded clips have frames, sizes are checked).
pub fn uniform_sample(frames: usize, len: usize, seed: Option<u64>) -> Vec<usize> {
    assert!(frames > 0 && len > 0, "uniform_sample: {frames} frames, length {len}");
    let mut rng = ChaCha8Rng::seed_from_u64(seed.unwrap_or(EVAL_SEED));
    if frames < len {
        let start = if seed.is_some() { rng.random_range(0..frames) } else { 0 };
        return (start..start + len).map(|i| i % frames).collect();
    }
    if frames < 2 * len {
        let mut skip = vec![0usize; len + 1];
        for g in rand::seq::index::sample(&mut rng, len + 1, frames - len) {
            skip[g] = 1;
        }
        let mut skipped = 0;
        return (0..len)
            .map(|i| {
                skipped += skip[i];
                i + skipped
            })
            .collect();
    }
    (0..len)
        .map(|i| {
            let (a, b) = (i * frames / len, (i + 1) * frames / len);
            a + rng.random_range(0..b - a)
        })
        .collect()
}

/// The seed of clip `clip`'s draw in a pass seeded `pass` (a training epoch): independent of
/// the order and the thread that encodes it.
pub fn clip_seed(pass: u64, clip: usize) -> u64 {
    let mut z = pass ^ (clip as u64).wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The joints `PreNormalize3D` aligns a body by: the spine's bottom (the layout's root) and top
/// (the root's child named `spine...`, also the centre), and the right and left shoulders
/// (the joints named `...shoulder...` of each side, not on the spine). For `ntu_25` these are
/// MMAction2's defaults: 0, 1 (the centre), 8, 4.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SpineAxes {
    pub bottom: usize,
    pub top: usize,
    pub right_shoulder: usize,
    pub left_shoulder: usize,
}

impl SpineAxes {
    /// The axes of `layout`, or an error naming what it lacks.
    pub fn of(layout: &Layout) -> Result<Self> {
        let lower: Vec<String> = layout.names().map(str::to_ascii_lowercase).collect();
        let bottom = layout.root();
        let top = (0..layout.num_joints()).find(|&j| layout.parent(j) == Some(bottom) && lower[j].contains("spine"));
        let shoulder = |side: &str| (0..layout.num_joints()).find(|&j| lower[j].contains("shoulder") && lower[j].contains(side) && !lower[j].contains("spine"));
        match (top, shoulder("right"), shoulder("left")) {
            (Some(top), Some(right_shoulder), Some(left_shoulder)) => Ok(Self { bottom, top, right_shoulder, left_shoulder }),
            _ => Err(CoreError::Incompatible(format!(
                "normalize = \"pre-normalize\" on 3D needs a body layout whose root has a child named spine* and that names a right and a left shoulder; {} has not",
                layout.name
            ))),
        }
    }
}

/// One part's `PreNormalize` transform, applied to each joint's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PreNorm {
    /// `PreNormalize2D`: `(x - cx) / cx`, `(y - cy) / cy` (image pixels: `cx`, `cy` are half
    /// the image's width and height; normalized image coordinates: 0.5).
    Image { cx: f32, cy: f32 },
    /// `PreNormalize3D`: `rotation (scale v - centre)`, metres.
    Rigid { scale: f32, centre: [f64; 3], rotation: [[f64; 3]; 3] },
    /// A 3D part in its own frame (a hand-centred hand): only converted to metres.
    Scale { scale: f32 },
}

impl PreNorm {
    /// The transform of a body sequence (2D: its image; 3D: aligned by its first frame in
    /// which any joint is present, with the missing joints filled as the encodings fill them).
    pub fn of_body(body: &Sequence) -> Result<Self> {
        if let Some(t) = Self::image(body.space) {
            return Ok(t);
        }
        let scale = metres(body.space);
        let axes = SpineAxes::of(body.layout.layout())?;
        let (filled, _) = body.filled();
        let (jn, d) = (body.joints(), body.dims());
        let first = (0..body.frames()).find(|&t| (0..jn).any(|j| body.is_present(t, j))).unwrap_or(0);
        let at = |j: usize| -> [f64; 3] {
            let o = (first * jn + j) * d;
            [0, 1, 2].map(|c| (filled[o + c] * scale) as f64)
        };
        let centre = at(axes.top);
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let z = rotation_onto(sub(at(axes.top), at(axes.bottom)), [0.0, 0.0, 1.0]);
        // The shoulders are taken after the spine's rotation, as MMAction2 does.
        let shoulders = apply(&z, sub(at(axes.right_shoulder), at(axes.left_shoulder)));
        let x = rotation_onto(shoulders, [1.0, 0.0, 0.0]);
        Ok(PreNorm::Rigid { scale, centre, rotation: matmul(&x, &z) })
    }

    /// The transform of a hand beside `body` (whose transform is `body_norm`): the body's where
    /// the hand is in the body's camera frame (placed at its wrist), its image's where it is 2D,
    /// metres only where it is in a frame of its own.
    pub fn of_hand(hand: &Sequence, body: &Sequence, body_norm: PreNorm) -> Self {
        if let Some(t) = Self::image(hand.space) {
            return t;
        }
        match (hand.space, body.space) {
            (CoordSpace::Camera { .. }, CoordSpace::Camera { .. }) => match body_norm {
                PreNorm::Rigid { centre, rotation, .. } => PreNorm::Rigid { scale: metres(hand.space), centre, rotation },
                _ => PreNorm::Scale { scale: metres(hand.space) },
            },
            _ => PreNorm::Scale { scale: metres(hand.space) },
        }
    }

    fn image(space: CoordSpace) -> Option<Self> {
        match space {
            CoordSpace::ImagePixels { width, height } => Some(PreNorm::Image { cx: width as f32 / 2.0, cy: height as f32 / 2.0 }),
            CoordSpace::ImageNormalized => Some(PreNorm::Image { cx: 0.5, cy: 0.5 }),
            _ => None,
        }
    }

    /// Transforms one joint's coordinates (`v.len()` is the part's dims) in place.
    pub fn apply(&self, v: &mut [f32]) {
        match *self {
            PreNorm::Image { cx, cy } => {
                v[0] = (v[0] - cx) / cx;
                v[1] = (v[1] - cy) / cy;
            }
            PreNorm::Rigid { scale, centre, rotation } => {
                let p = [0, 1, 2].map(|c| (v[c] * scale) as f64 - centre[c]);
                let r = apply(&rotation, p);
                for c in 0..3 {
                    v[c] = r[c] as f32;
                }
            }
            PreNorm::Scale { scale } => v.iter_mut().for_each(|x| *x *= scale),
        }
    }
}

/// Metres per unit of a 3D space (1 for any other).
fn metres(space: CoordSpace) -> f32 {
    match space {
        CoordSpace::Camera { unit } | CoordSpace::HandCentred { unit } | CoordSpace::World { unit } => unit.to_metres(),
        _ => 1.0,
    }
}

type Mat = [[f64; 3]; 3];

fn apply(m: &Mat, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

fn matmul(a: &Mat, b: &Mat) -> Mat {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| (0..3).map(|k| a[r][k] * b[k][c]).sum()))
}

/// The rotation `PreNormalize3D` turns `v` onto `target` with: about `v x target` by the angle
/// between them (Euler-Rodrigues, as MMAction2's `rotation_matrix`); the identity where `v` is
/// zero or already aligned.
fn rotation_onto(v: [f64; 3], target: [f64; 3]) -> Mat {
    const ID: Mat = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let norm = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let l1 = |a: [f64; 3]| a[0].abs() + a[1].abs() + a[2].abs();
    if l1(v) < 1e-6 {
        return ID;
    }
    let axis = [v[1] * target[2] - v[2] * target[1], v[2] * target[0] - v[0] * target[2], v[0] * target[1] - v[1] * target[0]];
    let (nv, nt) = (norm(v), norm(target));
    let cos = ((v[0] * target[0] + v[1] * target[1] + v[2] * target[2]) / (nv * nt)).clamp(-1.0, 1.0);
    let theta = cos.acos();
    if l1(axis) < 1e-6 || theta.abs() < 1e-6 {
        return ID;
    }
    let n = norm(axis);
    let a = (theta / 2.0).cos();
    let s = (theta / 2.0).sin();
    let (b, c, d) = (-axis[0] / n * s, -axis[1] / n * s, -axis[2] / n * s);
    let (aa, bb, cc, dd) = (a * a, b * b, c * c, d * d);
    let (bc, ad, ac, ab, bd, cd) = (b * c, a * d, a * c, a * b, b * d, c * d);
    [
        [aa + bb - cc - dd, 2.0 * (bc + ad), 2.0 * (bd - ac)],
        [2.0 * (bc - ad), aa + cc - bb - dd, 2.0 * (cd + ab)],
        [2.0 * (bd + ac), 2.0 * (cd - ab), aa + dd - bb - cc],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::LayoutId;

    #[test]
    fn ntu_axes_are_mmaction2_defaults() {
        assert_eq!(SpineAxes::of(LayoutId::Ntu25.layout()).unwrap(), SpineAxes { bottom: 0, top: 1, right_shoulder: 8, left_shoulder: 4 });
        assert!(SpineAxes::of(LayoutId::Coco17.layout()).is_err());
        let k = SpineAxes::of(LayoutId::KinectV1_20.layout()).unwrap();
        assert_eq!((k.bottom, k.top, k.right_shoulder, k.left_shoulder), (6, 3, 1, 0));
    }

    #[test]
    fn rotation_turns_a_vector_onto_its_target() {
        for v in [[0.3, -0.2, 0.9], [1.0, 2.0, -3.0], [0.01, 0.0, -1.0]] {
            let r = apply(&rotation_onto(v, [0.0, 0.0, 1.0]), v);
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            assert!(r[0].abs() < 1e-9 && r[1].abs() < 1e-9 && (r[2] - n).abs() < 1e-9, "{v:?} -> {r:?}");
        }
        // Opposite vectors have no cross product: MMAction2 leaves them (the identity).
        assert_eq!(apply(&rotation_onto([0.0, 0.0, -2.0], [0.0, 0.0, 1.0]), [0.0, 0.0, -2.0]), [0.0, 0.0, -2.0]);
    }

    #[test]
    fn uniform_sampling_takes_one_frame_per_segment() {
        for (frames, len) in [(100, 16), (20, 16), (16, 16), (31, 16), (7, 16), (1, 4), (1000, 3)] {
            for seed in [None, Some(1), Some(2)] {
                let idx = uniform_sample(frames, len, seed);
                assert_eq!(idx.len(), len);
                assert!(idx.iter().all(|&i| i < frames));
                if frames >= len {
                    assert!(idx.windows(2).all(|w| w[0] < w[1]), "{frames} {len} {idx:?}");
                }
                if frames >= 2 * len {
                    for (i, &f) in idx.iter().enumerate() {
                        assert!((i * frames / len..(i + 1) * frames / len).contains(&f));
                    }
                }
            }
        }
        assert_eq!(uniform_sample(7, 16, None), (0..16).map(|i| i % 7).collect::<Vec<_>>());
        assert_eq!(uniform_sample(50, 8, None), uniform_sample(50, 8, None));
        assert_ne!(uniform_sample(500, 8, Some(1)), uniform_sample(500, 8, Some(2)));
    }
}
