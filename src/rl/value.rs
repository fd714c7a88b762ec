//! Fitting the value net V(s) to λ-returns by minibatch Adam on the squared error.

use candle_core::{DType, Module, Result, Tensor};
use rand::Rng;
use rand::seq::SliceRandom;

use crate::nn::stacked::{Float, mlp_forward};
use crate::nn::{Adam, Mlp, Params, to_f64};

/// V(s) for each row of normalised observations.
pub fn predict(value: &Mlp, obs: &Tensor) -> Result<Vec<f64>> {
    to_f64(&value.forward(obs)?)
}

/// `epochs` passes over the batch in shuffled minibatches; returns the mean squared error of
/// the last epoch.
///
/// The minibatches are small (the authors' 64), so a step built from candle's ops would cost
/// more in per-op overhead than in arithmetic. Each step runs the net's forward and backward
/// on plain slices ([`mlp_forward`]) in the net's dtype, and the loss's gradient as candle's
/// autodiff of `mean((v − target)²)` computes it, operation for operation (including the
/// zeros its gradient store adds to). The parameters are rounded to the net's dtype after
/// every Adam step, exactly as writing them into the net and reading them back would, so the
/// fit is bit-identical to one through the net's own variables and candle's ops.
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
    let last_loss = match obs.dtype() {
        DType::F32 => {
            fit::<f32>(&sizes, &mut theta, adam, &obs.flatten_all()?.to_vec1()?, targets, epochs, minibatch, rng)
        }
        DType::F64 => {
            fit::<f64>(&sizes, &mut theta, adam, &obs.flatten_all()?.to_vec1()?, targets, epochs, minibatch, rng)
        }
        other => candle_core::bail!("value net in {other:?}: f32 or f64 only"),
    };
    params.set_flat(&theta)?;
    Ok(last_loss)
}

#[allow(clippy::too_many_arguments)]
fn fit<T: Float>(
    sizes: &[usize],
    theta: &mut [f64],
    adam: &mut Adam,
    obs: &[T],
    targets: &[f64],
    epochs: usize,
    minibatch: usize,
    rng: &mut impl Rng,
) -> f64 {
    let d = sizes[0];
    let targets: Vec<T> = targets.iter().map(|&t| T::from_f64(t)).collect();
    let mut order: Vec<u32> = (0..targets.len() as u32).collect();
    let mut last_loss = 0.0;
    for _ in 0..epochs {
        order.shuffle(rng);
        let (mut total, mut batches) = (0.0, 0);
        for chunk in order.chunks(minibatch.max(1)) {
            let x: Vec<T> = chunk.iter().flat_map(|&i| &obs[i as usize * d..(i as usize + 1) * d]).copied().collect();
            let params: Vec<T> = theta.iter().map(|&v| T::from_f64(v)).collect();
            let (pred, backward) = mlp_forward(sizes, &x, &params);
            let diff: Vec<T> = pred.iter().zip(chunk).map(|(&p, &i)| p - targets[i as usize]).collect();
            // mean_all is sum_all (from zero, in order) then affine(1/n, 0).
            let mul = T::from_f64(1.0 / chunk.len() as f64);
            let sum = diff.iter().fold(T::ZERO, |s, &v| s + v * v);
            let loss = sum * mul + T::ZERO;
            // Backward: each node's gradient lands in a zeroed slot (0 + g). affine gives
            // 1·mul + 0; sqr gives (v·g)·2 + 0; sub, squeeze and the parameter pass it on.
            let g = T::ZERO + (T::ZERO + (T::ONE * mul + T::ZERO));
            let two = T::ONE + T::ONE;
            let grad_out: Vec<T> =
                diff.iter().map(|&v| T::ZERO + (T::ZERO + (T::ZERO + ((v * g) * two + T::ZERO)))).collect();
            let grad: Vec<f64> = backward(&grad_out).into_iter().map(|v| (T::ZERO + v).to_f64()).collect();
            adam.descend(theta, &grad);
            theta.iter_mut().for_each(|v| *v = T::from_f64(*v).to_f64());
            total += loss.to_f64();
            batches += 1;
        }
        last_loss = total / batches as f64;
    }
    last_loss
}
