//! Training the refinement stage ([`crate::models::refine::Refiner`]): MS-TCN's loss
//! (cross-entropy plus the truncated smoothing loss on every stage) and its training loop.

use crate::error::{NnError, Result};
use crate::models::refine::{input_tensor, RefineSettings, Refiner};
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Tensor};

impl Refiner {
    /// The training loss of the stages' logits against per-frame classes `y` `[T]` (int64).
    #[allow(clippy::assign_op_pattern)] // out of place, as in `Stage::forward`
    pub fn loss(&self, outputs: &[Tensor], y: &Tensor) -> Tensor {
        let mut total = Tensor::zeros([], (Kind::Float, y.device()));
        for p in outputs {
            let t = p.size()[2];
            total = total + p.squeeze_dim(0).transpose(0, 1).cross_entropy_for_logits(y);
            if t > 1 && self.settings.smoothing > 0.0 {
                let now = p.log_softmax(1, Kind::Float).narrow(2, 1, t - 1);
                let before = p.detach().log_softmax(1, Kind::Float).narrow(2, 0, t - 1);
                total = total + (now - before).square().clamp(0.0, 16.0).mean(Kind::Float) * self.settings.smoothing;
            }
        }
        total
    }

    /// Trains fresh stages on recordings given as (per-frame probabilities `[T][classes]`,
    /// per-frame classes); `each_epoch` hears the epoch's number and mean loss. Returns the
    /// refiner and the epochs' mean losses.
    pub fn train(
        recordings: &[(Vec<Vec<f32>>, Vec<usize>)],
        classes: usize,
        settings: RefineSettings,
        device: Device,
        mut each_epoch: impl FnMut(usize, f64),
    ) -> Result<(Self, Vec<f64>)> {
        if recordings.is_empty() {
            return Err(NnError::Config("refinement: no recordings to train on".into()));
        }
        tch::manual_seed(settings.seed as i64);
        let r = Self::new(classes, settings, device)?;
        let data: Vec<(Tensor, Tensor)> = recordings
            .iter()
            .map(|(p, y)| -> Result<(Tensor, Tensor)> {
                if let Some(&bad) = y.iter().find(|&&c| c >= classes) {
                    return Err(NnError::Config(format!("refinement: class {bad} of {classes}")));
                }
                let y: Vec<i64> = y.iter().map(|&c| c as i64).collect();
                Ok((input_tensor(p, classes, device)?, Tensor::from_slice(&y).to_device(device)))
            })
            .collect::<Result<_>>()?;
        let mut opt = nn::Adam::default().build(&r.vs, settings.lr)?;
        let mut order: Vec<usize> = (0..data.len()).collect();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(settings.seed);
        let mut losses = Vec::with_capacity(settings.epochs);
        for epoch in 0..settings.epochs {
            rand::seq::SliceRandom::shuffle(&mut order[..], &mut rng);
            let mut sum = 0.0;
            for &k in &order {
                let (x, y) = &data[k];
                let loss = r.loss(&r.forward_all(x, true), y);
                opt.backward_step(&loss);
                sum += loss.double_value(&[]);
            }
            let mean = sum / data.len() as f64;
            if !mean.is_finite() {
                return Err(NnError::Config(format!("refinement: the loss became {mean} in epoch {}", epoch + 1)));
            }
            losses.push(mean);
            each_epoch(epoch + 1, mean);
        }
        Ok((r, losses))
    }
}
