//! Adam as PyTorch's `torch.optim.Adam` (L2 weight decay added to the gradient, bias
//! corrections with the step count), with its state as named tensors so that a checkpoint
//! holds it and a resumed run continues exactly.
//!
//! Per parameter p with gradient g at step t (1-based), with the step's lr and beta1:
//! `g += wd p; m = b1 m + (1 - b1) g; v = b2 v + (1 - b2) g^2;`
//! `p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)`.
//!
//! Two implementations of the same step ([`AdamImpl`]): `fused`, one call of libtorch's
//! `_fused_adam_` over every parameter (what `torch.optim.Adam(fused=True)` runs: one kernel
//! per step on a GPU, a vectorized parallel loop on CPU), and `per-tensor`, about ten tch ops
//! per parameter tensor. Both keep the same state, so a checkpoint written by one resumes
//! under the other.

use crate::error::{NnError, Result};
pub use crate::models::settings::AdamImpl;
use std::collections::BTreeMap;
use std::os::raw::{c_char, c_int};
use tch::{Kind, Tensor};

extern "C" {
    /// csrc/fused_adam.cpp
    fn skelfuse_fused_adam(
        params: *const *const torch_sys::C_tensor,
        grads: *const *const torch_sys::C_tensor,
        exp_avgs: *const *const torch_sys::C_tensor,
        exp_avg_sqs: *const *const torch_sys::C_tensor,
        steps: *const *const torch_sys::C_tensor,
        n: c_int,
        lr: f64,
        beta1: f64,
        beta2: f64,
        weight_decay: f64,
        eps: f64,
        err: *mut c_char,
        errlen: c_int,
    ) -> c_int;
}

#[derive(Debug)]
pub struct Adam {
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
    pub step: i64,
    pub implementation: AdamImpl,
    /// Parameter name -> (first moment, second moment).
    state: BTreeMap<String, (Tensor, Tensor)>,
    /// Parameter name -> its update count as a float32 scalar on its device (the fused op's
    /// `state_steps`); equal to `step` for every parameter that had a gradient at every step.
    steps: BTreeMap<String, Tensor>,
}

impl Adam {
    pub fn new(weight_decay: f64) -> Self {
        Self::with_impl(weight_decay, AdamImpl::default())
    }

    pub fn with_impl(weight_decay: f64, implementation: AdamImpl) -> Self {
        Self { beta2: 0.999, eps: 1e-8, weight_decay, step: 0, implementation, state: BTreeMap::new(), steps: BTreeMap::new() }
    }

    /// One update of every parameter that has a gradient.
    pub fn step(&mut self, params: &BTreeMap<String, Tensor>, lr: f64, beta1: f64) -> Result<()> {
        match self.implementation {
            AdamImpl::Fused => self.step_fused(params, lr, beta1),
            AdamImpl::PerTensor => {
                self.step_per_tensor(params, lr, beta1);
                Ok(())
            }
        }
    }

    fn step_fused(&mut self, params: &BTreeMap<String, Tensor>, lr: f64, beta1: f64) -> Result<()> {
        self.step += 1;
        let prior = (self.step - 1) as f64;
        let mut handles: [Vec<*const torch_sys::C_tensor>; 5] = Default::default();
        let mut grads = Vec::with_capacity(params.len());
        for (name, p) in params {
            let g = p.grad();
            if !g.defined() {
                continue;
            }
            // `_fused_adam_` walks the five tensors' memory in one order: the gradient and the
            // state must have the parameter's strides (a channels-last weight may get a
            // contiguous gradient, and resumed state is contiguous).
            let g = if g.stride() == p.stride() { g } else { in_layout_of(p, &g) };
            let (m, v) = self.state.entry(name.clone()).or_insert_with(|| (p.zeros_like(), p.zeros_like()));
            for t in [&mut *m, &mut *v] {
                if t.stride() != p.stride() {
                    *t = in_layout_of(p, t);
                }
            }
            let s = self.steps.entry(name.clone()).or_insert_with(|| Tensor::from(prior as f32).to_device(p.device()));
            for (k, t) in [p, &g, &*m, &*v, &*s].into_iter().enumerate() {
                handles[k].push(t.as_ptr());
            }
            grads.push(g);
        }
        let mut err = vec![0 as c_char; 1024];
        // SAFETY: every handle points to a live tensor (params, the state maps, `grads`) for the
        // whole call; the five arrays have the same length; the shim catches C++ exceptions.
        let rc = unsafe {
            skelfuse_fused_adam(
                handles[0].as_ptr(),
                handles[1].as_ptr(),
                handles[2].as_ptr(),
                handles[3].as_ptr(),
                handles[4].as_ptr(),
                handles[0].len() as c_int,
                lr,
                beta1,
                self.beta2,
                self.weight_decay,
                self.eps,
                err.as_mut_ptr(),
                err.len() as c_int,
            )
        };
        drop(grads);
        if rc != 0 {
            // SAFETY: the shim NUL-terminates the message within the buffer.
            let msg = unsafe { std::ffi::CStr::from_ptr(err.as_ptr()) }.to_string_lossy().into_owned();
            return Err(NnError::FusedAdam(msg));
        }
        Ok(())
    }

    fn step_per_tensor(&mut self, params: &BTreeMap<String, Tensor>, lr: f64, beta1: f64) {
        self.step += 1;
        let t = self.step as f64;
        let bc1 = 1.0 - beta1.powf(t);
        let bc2 = 1.0 - self.beta2.powf(t);
        tch::no_grad(|| {
            for (name, p) in params {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let g = if self.weight_decay != 0.0 { &g + p * self.weight_decay } else { g };
                let (m, v) = self.state.entry(name.clone()).or_insert_with(|| (p.zeros_like(), p.zeros_like()));
                let _ = m.g_mul_scalar_(beta1).g_add_(&(&g * (1.0 - beta1)));
                let _ = v.g_mul_scalar_(self.beta2).g_add_(&(&g * &g * (1.0 - self.beta2)));
                let denom = v.sqrt() / bc2.sqrt() + self.eps;
                let mut p = p.shallow_clone();
                let _ = p.g_sub_(&(&*m / denom * (lr / bc1)));
            }
        });
    }

    /// The state as named tensors (`adam.<param>.m`, `adam.<param>.v`, `adam.step`).
    pub fn state_tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = vec![("adam.step".to_string(), Tensor::from_slice(&[self.step]))];
        for (k, (m, v)) in &self.state {
            out.push((format!("adam.{k}.m"), m.shallow_clone()));
            out.push((format!("adam.{k}.v"), v.shallow_clone()));
        }
        out
    }

    /// Restores the state written by [`Adam::state_tensors`].
    pub fn load_state(&mut self, tensors: &BTreeMap<String, Tensor>) {
        self.state.clear();
        self.steps.clear();
        if let Some(s) = tensors.get("adam.step") {
            self.step = s.to_kind(Kind::Int64).int64_value(&[0]);
        }
        for (k, m) in tensors {
            if let Some(name) = k.strip_prefix("adam.").and_then(|r| r.strip_suffix(".m")) {
                if let Some(v) = tensors.get(&format!("adam.{name}.v")) {
                    self.state.insert(name.to_string(), (m.copy(), v.copy()));
                    self.steps.insert(name.to_string(), Tensor::from(self.step as f32).to_device(m.device()));
                }
            }
        }
    }
}

/// A copy of `t`'s values with `like`'s shape, memory format and strides.
fn in_layout_of(like: &Tensor, t: &Tensor) -> Tensor {
    let mut out = like.empty_like();
    tch::no_grad(|| out.copy_(t));
    out
}
