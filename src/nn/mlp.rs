//! A tanh multi-layer perceptron built from [`Linear`] layers.

use candle_core::{DType, Module, Result, Tensor, Var};
use rand::Rng;
use rand_distr::StandardNormal;

use super::DEVICE;

/// `y = x Wᵀ + b`, with `W` of shape `[out, in]`.
#[derive(Clone)]
pub struct Linear {
    pub weight: Var,
    pub bias: Var,
}

impl Linear {
    /// Normalised-column initialisation (as in OpenAI baselines): each output unit's weights
    /// are Gaussian, rescaled to Euclidean norm `scale`; biases are zero. A small `scale`
    /// (0.01) on a policy's last layer starts it near a zero-mean, unit-std Gaussian.
    pub fn new(inputs: usize, outputs: usize, scale: f64, dtype: DType, rng: &mut impl Rng) -> Result<Self> {
        let mut w: Vec<f64> = (0..inputs * outputs).map(|_| rng.sample(StandardNormal)).collect();
        for row in w.chunks_mut(inputs) {
            let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
            row.iter_mut().for_each(|v| *v *= scale / norm);
        }
        let weight = Var::from_tensor(&Tensor::from_vec(w, (outputs, inputs), &DEVICE)?.to_dtype(dtype)?)?;
        let bias = Var::from_tensor(&Tensor::zeros(outputs, dtype, &DEVICE)?)?;
        Ok(Self { weight, bias })
    }

    /// PyTorch's default initialisation of a linear layer (Kaiming-uniform with a = √5): weights
    /// and biases uniform in ±1/√inputs. The SAC nets start this way, as SB3's and CleanRL's do.
    pub fn uniform(inputs: usize, outputs: usize, dtype: DType, rng: &mut impl Rng) -> Result<Self> {
        let bound = 1.0 / (inputs as f64).sqrt();
        let mut draw = |n: usize| -> Vec<f64> { (0..n).map(|_| rng.random_range(-bound..bound)).collect() };
        let w = draw(inputs * outputs);
        let b = draw(outputs);
        let weight = Var::from_tensor(&Tensor::from_vec(w, (outputs, inputs), &DEVICE)?.to_dtype(dtype)?)?;
        let bias = Var::from_tensor(&Tensor::from_vec(b, outputs, &DEVICE)?.to_dtype(dtype)?)?;
        Ok(Self { weight, bias })
    }

    pub fn inputs(&self) -> usize {
        self.weight.dims()[1]
    }

    pub fn outputs(&self) -> usize {
        self.weight.dims()[0]
    }
}

impl Module for Linear {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        add_bias(&x.matmul(&self.weight.as_tensor().t()?)?, &self.bias.as_tensor().unsqueeze(0)?)
    }
}

/// `h + b` with `b` (`[…, 1, out]`) repeated over the rows of `h` (`[…, rows, out]`), as the
/// product of a column of ones with `b`. candle's broadcast add, and above all the sum over rows
/// that its backward pass needs, take a strided path several times slower than these matmuls.
pub fn add_bias(h: &Tensor, b: &Tensor) -> Result<Tensor> {
    let mut ones_shape = h.dims().to_vec();
    *ones_shape.last_mut().expect("a bias is added to a matrix") = 1;
    let ones = Tensor::ones(ones_shape, h.dtype(), h.device())?;
    h + ones.matmul(b)?
}

/// (inputs, outputs, init scale) of each layer of `inputs → hidden… → outputs`: scale 1 for the
/// hidden layers, `output_scale` for the last.
pub fn layer_shapes(inputs: usize, hidden: &[usize], outputs: usize, output_scale: f64) -> Vec<(usize, usize, f64)> {
    let mut sizes = vec![inputs];
    sizes.extend_from_slice(hidden);
    sizes.push(outputs);
    let last = sizes.len() - 2;
    sizes.windows(2).enumerate().map(|(i, w)| (w[0], w[1], if i == last { output_scale } else { 1.0 })).collect()
}

/// The non-linearity between an MLP's layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// The on-policy nets' (the BGAIL authors' 2×100 tanh).
    Tanh,
    /// The SAC nets' (256×256 ReLU, as SB3's and CleanRL's).
    Relu,
}

/// Linear layers with a non-linearity between them and a linear output.
#[derive(Clone)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    pub activation: Activation,
}

impl Mlp {
    /// `inputs → hidden[0] → … → outputs`; the last layer is initialised at `output_scale`.
    pub fn new(
        inputs: usize,
        hidden: &[usize],
        outputs: usize,
        output_scale: f64,
        dtype: DType,
        rng: &mut impl Rng,
    ) -> Result<Self> {
        let layers = layer_shapes(inputs, hidden, outputs, output_scale)
            .into_iter()
            .map(|(n_in, n_out, scale)| Linear::new(n_in, n_out, scale, dtype, rng))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { layers, activation: Activation::Tanh })
    }

    /// A ReLU MLP `inputs → hidden… → outputs` with PyTorch's default initialisation.
    pub fn relu(inputs: usize, hidden: &[usize], outputs: usize, dtype: DType, rng: &mut impl Rng) -> Result<Self> {
        let layers = layer_shapes(inputs, hidden, outputs, 1.0)
            .into_iter()
            .map(|(n_in, n_out, _)| Linear::uniform(n_in, n_out, dtype, rng))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { layers, activation: Activation::Relu })
    }

    pub fn inputs(&self) -> usize {
        self.layers[0].inputs()
    }

    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].outputs()
    }

    pub fn dtype(&self) -> DType {
        self.layers[0].weight.dtype()
    }

    /// The parameters in their fixed order, named `l<i>.weight` / `l<i>.bias`.
    pub fn named_vars(&self) -> Vec<(String, Var)> {
        self.layers
            .iter()
            .enumerate()
            .flat_map(|(i, l)| [(format!("l{i}.weight"), l.weight.clone()), (format!("l{i}.bias"), l.bias.clone())])
            .collect()
    }
}

impl Mlp {
    /// The forward pass with the parameters held fixed: no gradient reaches them (gradients
    /// still flow to `x`). The same values as [`Module::forward`], without the graph that
    /// backpropagation into the parameters needs.
    pub fn forward_frozen(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_with(x, |v| v.as_tensor().detach())
    }

    fn forward_with(&self, x: &Tensor, param: impl Fn(&Var) -> Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            h = add_bias(&h.matmul(&param(&layer.weight).t()?)?, &param(&layer.bias).unsqueeze(0)?)?;
            if i + 1 < self.layers.len() {
                h = match self.activation {
                    Activation::Tanh => super::tanh::tanh(&h)?,
                    Activation::Relu => h.relu()?,
                };
            }
        }
        Ok(h)
    }
}

impl Module for Mlp {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            h = layer.forward(&h)?;
            if i + 1 < self.layers.len() {
                h = match self.activation {
                    Activation::Tanh => super::tanh::tanh(&h)?,
                    Activation::Relu => h.relu()?,
                };
            }
        }
        Ok(h)
    }
}
