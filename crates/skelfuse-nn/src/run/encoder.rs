//! The encoder a run keeps: selection, encoding, normalization statistics and classes, so that
//! training, evaluation, prediction and streaming encode alike; and encoding whole splits.

use crate::error::Result;
use crate::run::config::TrainConfig;
use serde::{Deserialize, Serialize};
use skelfuse_core::encode::{encode, EncodeConfig, EncodedImage, Fusion, ValueRange};
use skelfuse_core::normalize::NormStats;
#[cfg(feature = "torch")]
use skelfuse_data::encoding::split_clips;
use skelfuse_data::encoding::{image_channels, ClipEncoder};
use skelfuse_data::{Dataset, Selection, ViewInfo, ViewKey};
use std::collections::BTreeMap;
#[cfg(feature = "torch")]
use tch::Tensor;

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
    /// Encodes clip `i` of `ds`: one `[C, H, W]` image per model input.
    pub fn encode_clip(&self, ds: &Dataset, i: usize) -> Result<Vec<EncodedImage>> {
        self.encode(&ds.clip(i, self.selection)?)
    }

    /// Encodes frames `start..start + len` of clip `i` of `ds` (a window of a recorded clip,
    /// cut from the stored views before the hand placement, as a live stream sees it).
    pub fn encode_window(&self, ds: &Dataset, i: usize, start: usize, len: usize) -> Result<Vec<EncodedImage>> {
        let mut clip = ds.clip_raw(i, self.selection)?;
        let cut = |s: &skelfuse_core::Sequence| s.slice(start, start + len);
        clip.body = cut(&clip.body)?;
        clip.left_hand = clip.left_hand.as_ref().map(cut).transpose()?;
        clip.right_hand = clip.right_hand.as_ref().map(cut).transpose()?;
        self.encode(&skelfuse_data::dataset::assemble(clip, self.selection)?)
    }

    /// Encodes an assembled clip: one `[C, H, W]` image per model input.
    pub fn encode(&self, clip: &skelfuse_core::Clip) -> Result<Vec<EncodedImage>> {
        Ok(encode(clip, &self.stats, &self.encode)?)
    }

    /// A window of the run's views (48 frames of a slow sine motion) encoded as the run encodes:
    /// its images (what an export checks its graph on, and what a benchmark times).
    pub fn example_window(&self) -> Result<Vec<EncodedImage>> {
        use skelfuse_core::{Part, Sequence};
        let frames = 48;
        let sel = self.selection;
        let seq = |part: Part, dims: usize, phase: f32| -> Result<Option<Sequence>> {
            let Some(info) = self.views.get(&ViewKey::new(part, dims)) else { return Ok(None) };
            let (j, d) = (info.layout.num_joints(), info.space.dims());
            let scale = match info.space {
                skelfuse_core::CoordSpace::ImagePixels { width, .. } => width as f32 / 4.0,
                skelfuse_core::CoordSpace::Camera { .. } => 500.0,
                _ => 0.2,
            };
            let coords: Vec<f32> =
                (0..frames * j * d).map(|i| scale * (1.0 + 0.5 * ((i / (j * d)) as f32 * 0.1 + phase + (i % (j * d)) as f32 * 0.7).sin())).collect();
            Ok(Some(Sequence::new(info.layout, info.space, frames, coords, vec![1.0; frames * j])?))
        };
        let body = seq(Part::Body, sel.body_dims, 0.0)?.ok_or_else(|| crate::NnError::Config("the run's encoder has no body view".into()))?;
        let (left, right) = match sel.hand_dims {
            Some(d) => (seq(Part::LeftHand, d, 1.0)?, seq(Part::RightHand, d, 2.0)?),
            None => (None, None),
        };
        let clip =
            skelfuse_core::Clip { id: "example".into(), label: 0, person: String::new(), source: String::new(), body, left_hand: left, right_hand: right };
        self.encode(&skelfuse_data::dataset::assemble(clip, sel)?)
    }

    #[cfg(feature = "torch")]
    /// Encodes the clips of `split`: one `[N, C, H, W]` tensor per image, and the labels.
    /// Clips are encoded on `threads` threads (0: as many as the machine has), each writing its
    /// clips' rows of the output tensors directly
    /// ([`skelfuse_data::encoding::ClipEncoder::encode_clips_into`]); the result does not
    /// depend on the thread count.
    pub fn encode_split_with(&self, ds: &Dataset, split: &str, threads: usize) -> Result<(Vec<Tensor>, Vec<usize>)> {
        let idx = split_clips(ds, split);
        let labels: Vec<usize> = idx.iter().map(|&i| ds.manifest.clips[i].label).collect();
        let Some(&first) = idx.first() else {
            return Ok((Vec::new(), labels));
        };
        let shapes = self.image_shapes(ds, first)?;
        // The output tensors themselves are the buffers: encoded values are copied once, into
        // their rows.
        let (tensors, sizes) = empty_images(&shapes, idx.len(), false)?;
        {
            // SAFETY: `tensors` come fresh from `empty_images` with these sizes and count, and
            // nothing else touches them until the slices are dropped at the end of this block.
            let mut buffers = unsafe { image_buffers(&tensors, &sizes, idx.len()) };
            self.clip_encoder().encode_clips_into(ds, &idx, &mut buffers, &sizes, threads, None)?;
        }
        Ok((tensors, labels))
    }

    /// The `(channels, height, width)` of each image this encoder makes of `ds`'s clips (from
    /// clip `i`).
    pub fn image_shapes(&self, ds: &Dataset, i: usize) -> Result<Vec<(usize, usize, usize)>> {
        Ok(self.clip_encoder().image_shapes(ds, i)?)
    }

    /// The selection, encoding and statistics as the DL-free encoder of `skelfuse-data`.
    pub fn clip_encoder(&self) -> ClipEncoder {
        ClipEncoder { selection: self.selection, encode: self.encode, stats: self.stats.clone() }
    }

    /// [`Self::encode_split_with`] on every core.
    #[cfg(feature = "torch")]
    pub fn encode_split(&self, ds: &Dataset, split: &str) -> Result<(Vec<Tensor>, Vec<usize>)> {
        self.encode_split_with(ds, split, 0)
    }
}

/// One sample's images as `[C, H, W]` tensors.
#[cfg(feature = "torch")]
pub fn tensors(images: &[EncodedImage]) -> Vec<Tensor> {
    images.iter().map(|im| Tensor::from_slice(&im.data).view([im.channels as i64, im.height as i64, im.width as i64])).collect()
}

/// Fresh contiguous CPU float tensors `[n, C, H, W]`, one per image shape, and the elements of
/// one image (`C * H * W`) of each: what encoding writes straight into.
#[cfg(feature = "torch")]
pub(crate) fn empty_images(shapes: &[(usize, usize, usize)], n: usize, pin: bool) -> Result<(Vec<Tensor>, Vec<usize>)> {
    let tensors = shapes
        .iter()
        .map(|&(c, h, w)| {
            let size = [n as i64, c as i64, h as i64, w as i64];
            if pin {
                crate::compute::empty_pinned(&size)
            } else {
                Ok(Tensor::empty(size, (tch::Kind::Float, tch::Device::Cpu)))
            }
        })
        .collect::<Result<_>>()?;
    Ok((tensors, shapes.iter().map(|(c, h, w)| c * h * w).collect()))
}

/// The elements of `tensors` as mutable slices, `sizes[k] * n` of tensor `k`.
///
/// # Safety
/// `tensors` and `sizes` must come from one [`empty_images`] call with this `n`, and nothing
/// else may read or write the tensors while the slices live.
// The slices point into libtorch's storage, which `&Tensor` does not guard (see # Safety).
#[allow(clippy::mut_from_ref)]
#[cfg(feature = "torch")]
pub(crate) unsafe fn image_buffers<'a>(tensors: &'a [Tensor], sizes: &[usize], n: usize) -> Vec<&'a mut [f32]> {
    tensors.iter().zip(sizes).map(|(t, &size)| unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, size * n) }).collect()
}

pub use skelfuse_data::encoding::encoding_threads;

/// The encoder of a training config on a dataset.
pub fn encoder_state(cfg: &TrainConfig, ds: &Dataset) -> Result<EncoderState> {
    let mut enc = encoder_for(ds, cfg.encoding.fusion, cfg.encoding.size, cfg.encoding.range, cfg.data.select)?;
    enc.encode = enc.encode.with_graph_input(cfg.encoding.sample, cfg.encoding.normalize)?;
    if enc.encode.normalize == skelfuse_core::graph_input::GraphNorm::PreNormalize {
        for (key, info) in &enc.views {
            if key.part == skelfuse_core::Part::Body && info.space.dims() == 3 {
                skelfuse_core::graph_input::SpineAxes::of(info.layout.layout())?;
            }
        }
    }
    Ok(enc)
}

/// The encoder of `fusion` at `size` x `size` for the views `select` (default: the dataset's
/// default for the fusion), with the dataset's statistics for them.
pub fn encoder_for(ds: &Dataset, fusion: Fusion, size: usize, range: ValueRange, select: Option<Selection>) -> Result<EncoderState> {
    let ClipEncoder { selection, encode, stats } = ClipEncoder::new(ds, fusion, size, range, select)?;
    let channels = image_channels(&selection, fusion) as i64;
    let views = ds.manifest.views.iter().filter(|(k, _)| selection.reads(k)).map(|(k, v)| (*k, *v)).collect();
    Ok(EncoderState { selection, encode, stats, classes: ds.manifest.classes.clone(), channels, views })
}
