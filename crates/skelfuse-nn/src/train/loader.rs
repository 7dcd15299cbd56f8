//! The streaming input pipeline: batches of clips encoded on worker threads ahead of the
//! consumer (the training step, or evaluation), in a fixed order, with a bounded number of
//! batches in flight. Memory does not grow with the dataset: at most `threads * (depth + 1)`
//! encoded batches exist at any time, plus the one being consumed.
//!
//! Batch `k` is encoded by worker `k % threads` and handed over through that worker's bounded
//! channel; the consumer takes batch 0, 1, 2, ... in turn, so the order (and therefore every
//! number computed from the batches) does not depend on the thread count or on timing.

use crate::error::{NnError, Result};
use crate::run::encoder::{empty_images, image_buffers, EncoderState};
use skelfuse_core::encode::encode_into_drawn;
use skelfuse_core::graph_input::clip_seed;
use skelfuse_data::Dataset;
use std::sync::mpsc::{sync_channel, Receiver};
use std::time::{Duration, Instant};
use tch::Tensor;

/// How the loader runs.
#[derive(Debug, Clone, Copy)]
pub struct LoaderConfig {
    /// Encoding threads (0: one per core).
    pub threads: usize,
    /// Ready batches each thread may hold ahead of the consumer (at least 1).
    pub depth: usize,
    /// Encode into page-locked host memory, so that the copy to a GPU does not block the host
    /// ([`crate::compute::to_device`]); needs a libtorch with CUDA.
    pub pin: bool,
    /// A training pass's seed: a graph encoding with `sample = "uniform"` draws each clip's
    /// frames from it and the clip's index ([`skelfuse_core::graph_input::clip_seed`]), so the
    /// draw does not depend on the thread count. None (evaluation): the fixed draw.
    pub draw: Option<u64>,
}

impl Default for LoaderConfig {
    fn default() -> Self {
        Self { threads: 0, depth: 2, pin: false, draw: None }
    }
}

impl LoaderConfig {
    /// The default loader for a consumer on `device`: pinned batches on CUDA.
    pub fn for_device(device: tch::Device) -> Self {
        Self { pin: device.is_cuda(), ..Self::default() }
    }
}

/// One batch: one `[B, C, H, W]` CPU tensor per image of the fusion (page-locked where the
/// loader pins), and the labels `[B]`.
pub struct Batch {
    pub images: Vec<Tensor>,
    pub labels: Tensor,
}

/// What a pass over the batches cost the consumer.
#[derive(Debug, Clone, Copy, Default)]
pub struct PassStats {
    /// Time the consumer waited for a batch that was not encoded yet.
    pub input_wait: Duration,
    pub batches: usize,
}

/// Encodes clips `batch` of `ds` (indices) into one batch.
fn encode_batch(ds: &Dataset, enc: &EncoderState, shapes: &[(usize, usize, usize)], batch: &[usize], cfg: LoaderConfig) -> Result<Batch> {
    let pin = cfg.pin;
    let (tensors, sizes) = empty_images(shapes, batch.len(), pin)?;
    {
        // SAFETY: `tensors` come fresh from `empty_images` with these sizes and count, and
        // nothing else touches them until the slices are dropped at the end of this block.
        let mut buffers = unsafe { image_buffers(&tensors, &sizes, batch.len()) };
        for (k, &i) in batch.iter().enumerate() {
            let mut rows: Vec<&mut [f32]> = buffers.iter_mut().zip(&sizes).map(|(b, &size)| &mut b[k * size..(k + 1) * size]).collect();
            let seed = cfg.draw.map(|pass| clip_seed(pass, i));
            encode_into_drawn(&ds.clip(i, enc.selection)?, &enc.stats, &enc.encode, &mut rows, seed)?;
        }
    }
    let labels: Vec<i64> = batch.iter().map(|&i| ds.manifest.clips[i].label as i64).collect();
    let mut labels = Tensor::from_slice(&labels);
    if pin {
        labels = labels.pin_memory(tch::Device::Cuda(0));
    }
    Ok(Batch { images: tensors, labels })
}

/// Encodes `batches` (clip indices of `ds`, in consumption order) ahead of `consume`, which gets
/// each batch in order with its position; `consume` returning `Ok(false)` ends the pass early
/// (the workers stop). An encoding error ends the pass with that error.
pub fn for_each_batch(
    ds: &Dataset,
    enc: &EncoderState,
    batches: &[Vec<usize>],
    cfg: LoaderConfig,
    consume: &mut dyn FnMut(usize, Batch) -> Result<bool>,
) -> Result<PassStats> {
    let mut stats = PassStats::default();
    let Some(&first) = batches.iter().flatten().next() else {
        return Ok(stats);
    };
    let shapes = enc.image_shapes(ds, first)?;
    let threads = crate::run::encoder::encoding_threads(cfg.threads).min(batches.len()).max(1);
    std::thread::scope(|scope| -> Result<PassStats> {
        let mut receivers: Vec<Receiver<Result<Batch>>> = Vec::with_capacity(threads);
        for w in 0..threads {
            let (tx, rx) = sync_channel::<Result<Batch>>(cfg.depth.max(1));
            receivers.push(rx);
            let shapes = &shapes;
            scope.spawn(move || {
                for batch in batches.iter().skip(w).step_by(threads) {
                    let b = encode_batch(ds, enc, shapes, batch, cfg);
                    let failed = b.is_err();
                    if tx.send(b).is_err() || failed {
                        break; // the consumer stopped, or this error ends the pass
                    }
                }
            });
        }
        for k in 0..batches.len() {
            let t0 = Instant::now();
            let b = receivers[k % threads].recv().map_err(|_| NnError::Config("an encoding thread ended early".into()))??;
            stats.input_wait += t0.elapsed();
            stats.batches += 1;
            if !consume(k, b)? {
                break;
            }
        }
        // Dropping the receivers makes any worker still sending stop.
        drop(receivers);
        Ok(stats)
    })
}

pub use skelfuse_data::encoding::split_clips;

/// `clips` cut into batches of `size` (the last one shorter).
pub fn batches_of(clips: &[usize], size: usize) -> Vec<Vec<usize>> {
    clips.chunks(size.max(1)).map(<[usize]>::to_vec).collect()
}
