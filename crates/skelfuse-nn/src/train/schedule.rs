//! The one-cycle learning-rate schedule, equal to PyTorch's
//! `torch.optim.lr_scheduler.OneCycleLR` with `anneal_strategy="cos"`, `three_phase=False`.
//!
//! With `total` steps, `up = pct_start * total - 1` and `last = total - 1`, at step `i`:
//! - `i <= up`: `lr = cos_anneal(max_lr / div_factor, max_lr, i / up)`,
//!   `beta1 = cos_anneal(max_momentum, base_momentum, i / up)`;
//! - else: `lr = cos_anneal(max_lr, max_lr / div_factor / final_div_factor, (i - up) / (last - up))`,
//!   `beta1 = cos_anneal(base_momentum, max_momentum, ...)`;
//!
//! where `cos_anneal(a, b, p) = b + (a - b) / 2 * (1 + cos(pi p))`. The momentum (Adam's beta1)
//! cycles only with `cycle_momentum` (on by default, as in PyTorch).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OneCycle {
    pub max_lr: f64,
    /// Share of the steps spent warming up (the paper: 0.1; PyTorch's default: 0.3).
    pub pct_start: f64,
    pub div_factor: f64,
    pub final_div_factor: f64,
    pub cycle_momentum: bool,
    pub base_momentum: f64,
    pub max_momentum: f64,
}

impl Default for OneCycle {
    fn default() -> Self {
        Self { max_lr: 1e-3, pct_start: 0.1, div_factor: 25.0, final_div_factor: 1e4, cycle_momentum: true, base_momentum: 0.85, max_momentum: 0.95 }
    }
}

fn cos_anneal(start: f64, end: f64, pct: f64) -> f64 {
    end + (start - end) / 2.0 * ((std::f64::consts::PI * pct).cos() + 1.0)
}

impl OneCycle {
    /// `(learning rate, beta1)` at step `i` of `total`; `beta1` is `None` without cycling.
    pub fn at(&self, i: usize, total: usize) -> (f64, Option<f64>) {
        let initial = self.max_lr / self.div_factor;
        let min = initial / self.final_div_factor;
        let up = self.pct_start * total as f64 - 1.0;
        let last = total as f64 - 1.0;
        let i = i as f64;
        let (lr, m) = if i <= up {
            let p = if up > 0.0 { i / up } else { 1.0 };
            (cos_anneal(initial, self.max_lr, p), cos_anneal(self.max_momentum, self.base_momentum, p))
        } else {
            let p = if last > up { (i - up) / (last - up) } else { 1.0 };
            (cos_anneal(self.max_lr, min, p), cos_anneal(self.base_momentum, self.max_momentum, p))
        };
        (lr, self.cycle_momentum.then_some(m))
    }
}
