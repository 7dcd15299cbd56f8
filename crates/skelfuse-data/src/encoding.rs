//! Encoding a dataset's clips into model input images, as training does: the selection of
//! views, the encoding and the training split's statistics, and the threaded encoding of many
//! clips straight into caller-owned buffers. `skelfuse train` (through `skelfuse-nn`'s
//! encoder) and the Python package both encode through this module, so both produce the same
//! values.

use crate::dataset::{Dataset, Selection};
use crate::error::{DataError, Result};
use skelfuse_core::encode::{encode_drawn, encode_into_drawn, EncodeConfig, EncodedImage, Fusion, ValueRange};
use skelfuse_core::graph_input::clip_seed;
use skelfuse_core::normalize::NormStats;

/// The views, encoding and statistics that turn a clip of a dataset into model input.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipEncoder {
    pub selection: Selection,
    pub encode: EncodeConfig,
    pub stats: NormStats,
}

/// The encoding threads a request of `threads` means: 0 is one per core.
pub fn encoding_threads(threads: usize) -> usize {
    if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
}

/// Channels of the images of `fusion` on the views `selection`: the body's dims, or the larger
/// of body and hand dims where the fusion has hands.
pub fn image_channels(selection: &Selection, fusion: Fusion) -> usize {
    let body = selection.body_dims;
    if fusion.uses_hands() {
        body.max(selection.hand_dims.unwrap_or(0))
    } else {
        body
    }
}

impl ClipEncoder {
    /// The encoder of `fusion` at `size` x `size` for the views `select` (default: the
    /// dataset's default for the fusion), with the dataset's statistics for them.
    pub fn new(ds: &Dataset, fusion: Fusion, size: usize, range: ValueRange, select: Option<Selection>) -> Result<Self> {
        let selection = ds.resolve_selection(select, fusion.uses_hands())?;
        let encode = EncodeConfig::new(fusion, size, range).map_err(|e| DataError::Core { context: "encoding".into(), source: e })?;
        let stats = ds.stats(selection)?.clone();
        Ok(Self { selection, encode, stats })
    }

    /// Clip `i` of `ds` as the images of the fusion (a graph encoding's frames: evaluation's
    /// fixed draw).
    pub fn encode_clip(&self, ds: &Dataset, i: usize) -> Result<Vec<EncodedImage>> {
        self.encode_clip_drawn(ds, i, None)
    }

    /// [`Self::encode_clip`] with a graph encoding's training draw of frames seeded `seed`
    /// (none: the fixed draw; [`skelfuse_core::encode::encode_into_drawn`]).
    pub fn encode_clip_drawn(&self, ds: &Dataset, i: usize, seed: Option<u64>) -> Result<Vec<EncodedImage>> {
        let clip = ds.clip(i, self.selection)?;
        encode_drawn(&clip, &self.stats, &self.encode, seed).map_err(|e| DataError::clip(&clip.id, e))
    }

    /// The `(channels, height, width)` of each image of clip `i` of `ds` (the same for every
    /// clip of a dataset).
    pub fn image_shapes(&self, ds: &Dataset, i: usize) -> Result<Vec<(usize, usize, usize)>> {
        Ok(self.encode_clip(ds, i)?.iter().map(|im| (im.channels, im.height, im.width)).collect())
    }

    /// Clips `clips` of `ds` written into `out`: one buffer per image of the fusion, holding
    /// `clips.len()` consecutive `[C, H, W]` images of `sizes[k]` values each (clip `clips[n]`
    /// at row `n`). Encoded on `threads` threads (0: one per core), each writing its own rows;
    /// the values do not depend on the thread count. `draw` seeds a pass's training draw of a
    /// graph encoding's frames (clip `i` draws with [`clip_seed`]`(draw, i)`; none: the fixed
    /// draw). The first clip that fails to encode ends the call with its error.
    pub fn encode_clips_into(&self, ds: &Dataset, clips: &[usize], out: &mut [&mut [f32]], sizes: &[usize], threads: usize, draw: Option<u64>) -> Result<()> {
        if out.len() != sizes.len() || out.iter().zip(sizes).any(|(o, &s)| o.len() != s * clips.len()) {
            return Err(DataError::Selection(format!(
                "output buffers of {:?} values for {} clips of {sizes:?} values",
                out.iter().map(|o| o.len()).collect::<Vec<_>>(),
                clips.len()
            )));
        }
        if clips.is_empty() {
            return Ok(());
        }
        let threads = encoding_threads(threads).min(clips.len());
        let per = clips.len().div_ceil(threads);
        // Per thread, its rows of each image kind.
        let mut parts: Vec<Vec<&mut [f32]>> = (0..threads).map(|_| Vec::new()).collect();
        for (buf, &size) in out.iter_mut().zip(sizes) {
            for (t, chunk) in buf.chunks_mut(per * size).enumerate() {
                parts[t].push(chunk);
            }
        }
        let results: Vec<Result<()>> = std::thread::scope(|scope| {
            let handles: Vec<_> = parts
                .into_iter()
                .zip(clips.chunks(per))
                .map(|(mut outs, chunk)| {
                    scope.spawn(move || -> Result<()> {
                        for (k, &i) in chunk.iter().enumerate() {
                            let mut rows: Vec<&mut [f32]> = outs.iter_mut().zip(sizes).map(|(o, &size)| &mut o[k * size..(k + 1) * size]).collect();
                            let clip = ds.clip(i, self.selection)?;
                            let seed = draw.map(|pass| clip_seed(pass, i));
                            encode_into_drawn(&clip, &self.stats, &self.encode, &mut rows, seed).map_err(|e| DataError::clip(&clip.id, e))?;
                        }
                        Ok(())
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("encoding thread panicked")).collect()
        });
        results.into_iter().collect()
    }
}

/// The clips of `split`, in manifest order.
pub fn split_clips(ds: &Dataset, split: &str) -> Vec<usize> {
    (0..ds.len()).filter(|&i| ds.manifest.clips[i].split == split).collect()
}

/// `images` as a safetensors file: one float32 tensor `[C, H, W]` per image, named as the
/// fusion names it (`image`; `body`, `hands`; `body`, `left`, `right`), the values exactly as
/// the model receives them.
pub fn images_safetensors(images: &[EncodedImage]) -> Result<Vec<u8>> {
    use safetensors::tensor::{Dtype, TensorView};
    let bytes: Vec<Vec<u8>> = images.iter().map(|im| im.data.iter().flat_map(|v| v.to_le_bytes()).collect()).collect();
    let views = images
        .iter()
        .zip(&bytes)
        .map(|(im, b)| {
            TensorView::new(Dtype::F32, vec![im.channels, im.height, im.width], b)
                .map(|v| (im.name.to_string(), v))
                .map_err(|e| DataError::Selection(format!("image {}: {e}", im.name)))
        })
        .collect::<Result<Vec<_>>>()?;
    safetensors::tensor::serialize(views, None).map_err(|e| DataError::Selection(format!("serializing images: {e}")))
}
