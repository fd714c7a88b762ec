//! Fitting the value net V(s) to λ-returns by minibatch Adam on the squared error.

use candle_core::{Module, Result, Tensor};
use rand::Rng;
use rand::seq::SliceRandom;

use crate::nn::{Adam, Mlp, Params, to_f64};

/// V(s) for each row of normalised observations.
pub fn predict(value: &Mlp, obs: &Tensor) -> Result<Vec<f64>> {
    to_f64(&value.forward(obs)?)
}

/// `epochs` passes over the batch in shuffled minibatches; returns the mean squared error of
/// the last epoch.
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
    let n = targets.len();
    let targets = Tensor::from_slice(targets, (n, 1), obs.device())?.to_dtype(obs.dtype())?;
    let mut order: Vec<u32> = (0..n as u32).collect();
    let mut last_loss = 0.0;
    for _ in 0..epochs {
        order.shuffle(rng);
        let (mut total, mut batches) = (0.0, 0);
        for chunk in order.chunks(minibatch.max(1)) {
            let idx = Tensor::new(chunk, obs.device())?;
            let pred = value.forward(&obs.index_select(&idx, 0)?)?;
            let loss = (pred - targets.index_select(&idx, 0)?)?.sqr()?.mean_all()?;
            let grad = params.flat_grad(&loss.backward()?)?;
            let mut theta = params.flatten()?;
            adam.descend(&mut theta, &grad);
            params.set_flat(&theta)?;
            total += to_f64(&loss)?[0];
            batches += 1;
        }
        last_loss = total / batches as f64;
    }
    Ok(last_loss)
}
