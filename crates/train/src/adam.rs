//! Adam with L2 weight decay and global-norm gradient clipping, as PyTorch's
//! `clip_grad_norm_(params, 0.25)` followed by `torch.optim.Adam(weight_decay=1e-5)` (the public
//! code's optimiser). Written here rather than taken from burn because burn clips each parameter's
//! norm separately and keys its state by run-specific parameter ids, while an exact resume needs
//! state that is saved by parameter name.

use burn::tensor::{Gradients, Tensor};

use choreo_model::ModelError;

/// Adam hyper-parameters (PyTorch defaults except where the paper says otherwise).
#[derive(Clone, Copy, Debug)]
pub(crate) struct AdamHyper {
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    pub weight_decay: f32,
    /// Maximum global L2 norm of the gradient (`None`: no clipping).
    pub grad_clip: Option<f32>,
}

/// Adam state: first and second moments per parameter (on the inner, non-autodiff device).
pub(crate) struct Adam {
    pub hyper: AdamHyper,
    /// Number of updates taken so far.
    pub step: u64,
    pub m: Vec<Tensor<2>>,
    pub v: Vec<Tensor<2>>,
}

impl Adam {
    pub fn new(hyper: AdamHyper, params: &[Tensor<2>]) -> Adam {
        let zeros = |p: &Tensor<2>| {
            let inner = p.clone().inner();
            inner.zeros_like()
        };
        Adam {
            hyper,
            step: 0,
            m: params.iter().map(zeros).collect(),
            v: params.iter().map(zeros).collect(),
        }
    }

    /// Global gradient norm (before clipping) of `params` in `grads`.
    pub fn grad_norm(
        params: &[Tensor<2>],
        grads: &Gradients,
    ) -> Result<(Vec<Tensor<2>>, f32), ModelError> {
        let mut gs = Vec::with_capacity(params.len());
        let mut total: Option<Tensor<1>> = None;
        for p in params {
            let g = match p.grad(grads) {
                Some(g) => g,
                // A parameter the loss does not reach (e.g. an unused beat entry) has zero grad.
                None => p.clone().inner().zeros_like(),
            };
            let sq = g.clone().square().sum();
            total = Some(match total {
                Some(t) => t + sq,
                None => sq,
            });
            gs.push(g);
        }
        let norm = match total {
            Some(t) => t.into_scalar::<f32>().sqrt(),
            None => 0.0,
        };
        Ok((gs, norm))
    }

    /// One update with learning rate `lr`; returns the new parameters (requiring gradients) and
    /// the gradient norm before clipping.
    pub fn update(
        &mut self,
        params: Vec<Tensor<2>>,
        grads: &Gradients,
        lr: f32,
    ) -> Result<(Vec<Tensor<2>>, f32), ModelError> {
        let (gs, norm) = Adam::grad_norm(&params, grads)?;
        if !norm.is_finite() {
            return Err(ModelError::Diverged {
                step: self.step,
                message: format!("gradient norm is {norm}"),
            });
        }
        let h = self.hyper;
        let scale = match h.grad_clip {
            Some(c) if norm > c => c / (norm + 1e-6),
            _ => 1.0,
        };
        self.step += 1;
        let t = self.step as i32;
        let bc1 = 1.0 - h.beta1.powi(t);
        let bc2 = 1.0 - h.beta2.powi(t);
        let mut out = Vec::with_capacity(params.len());
        for (i, (p, g)) in params.into_iter().zip(gs).enumerate() {
            let p = p.inner();
            let mut g = g.mul_scalar(scale);
            if h.weight_decay != 0.0 {
                g = g + p.clone().mul_scalar(h.weight_decay);
            }
            let m = self.m[i].clone().mul_scalar(h.beta1) + g.clone().mul_scalar(1.0 - h.beta1);
            let v = self.v[i].clone().mul_scalar(h.beta2) + g.square().mul_scalar(1.0 - h.beta2);
            // PyTorch: p -= lr / bc1 * m / (sqrt(v) / sqrt(bc2) + eps)
            let denom = v.clone().sqrt().div_scalar(bc2.sqrt()).add_scalar(h.eps);
            let newp = p - m.clone().div(denom).mul_scalar(lr / bc1);
            self.m[i] = m;
            self.v[i] = v;
            out.push(newp.autodiff().require_grad());
        }
        Ok((out, norm))
    }
}
