//! Fitting the value net V(s) to λ-returns by minibatch Adam on the squared error.

use candle_core::{DType, Module, Result, Tensor, Var};
use rand::Rng;
use rand::seq::SliceRandom;

use crate::nn::{Adam, DEVICE, Mlp, Params, to_f64};

/// V(s) for each row of normalised observations.
pub fn predict(value: &Mlp, obs: &Tensor) -> Result<Vec<f64>> {
    to_f64(&value.forward(obs)?)
}

/// `epochs` passes over the batch in shuffled minibatches; returns the mean squared error of
/// the last epoch.
///
/// The minibatches are small (the authors' 64), so a step built from candle's ops would cost
/// more in per-op overhead than in arithmetic: each step's forward and backward run as the fused
/// op the discriminator particles use, on the net's flat parameters. The parameters are rounded
/// to the net's dtype after every Adam step, exactly as writing them into the net and reading
/// them back would, so the fit is bit-identical to the one through the net's own variables.
pub fn fit_value(
    value: &Mlp,
    adam: &mut Adam,
    obs: &Tensor,
    targets: &[f64],
    epochs: usize,
    minibatch: usize,
    rng: &mut impl Rng,
) -> Result<f64> {
    let params = Params::new(value.named_vars());
    let mut sizes = vec![value.inputs()];
    sizes.extend(value.layers.iter().map(|l| l.outputs()));
    let mut theta = params.flatten()?;
    let n = targets.len();
    let targets = Tensor::from_slice(targets, (n, 1), obs.device())?.to_dtype(obs.dtype())?;
    let mut order: Vec<u32> = (0..n as u32).collect();
    let mut last_loss = 0.0;
    for _ in 0..epochs {
        order.shuffle(rng);
        let (mut total, mut batches) = (0.0, 0);
        for chunk in order.chunks(minibatch.max(1)) {
            let idx = Tensor::new(chunk, obs.device())?;
            let flat =
                Var::from_tensor(&Tensor::from_slice(&theta, (1, theta.len()), &DEVICE)?.to_dtype(obs.dtype())?)?;
            let pred = crate::nn::stacked::fused_forward(&obs.index_select(&idx, 0)?, flat.as_tensor(), &sizes)?;
            let loss = (pred.squeeze(0)? - targets.index_select(&idx, 0)?)?.sqr()?.mean_all()?;
            let grads = loss.backward()?;
            let grad = to_f64(grads.get(flat.as_tensor()).expect("the loss depends on the parameters"))?;
            adam.descend(&mut theta, &grad);
            if obs.dtype() == DType::F32 {
                theta.iter_mut().for_each(|v| *v = f64::from(*v as f32));
            }
            total += to_f64(&loss)?[0];
            batches += 1;
        }
        last_loss = total / batches as f64;
    }
    params.set_flat(&theta)?;
    Ok(last_loss)
}
