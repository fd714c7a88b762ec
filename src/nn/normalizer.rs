//! Running mean and variance of observations, used to standardise network inputs.

/// Standardises inputs with a running mean/std over everything seen so far, clipped to ±5.
#[derive(Debug, Clone, PartialEq)]
pub struct RunningNorm {
    pub mean: Vec<f64>,
    /// Population variance of what was seen.
    pub var: Vec<f64>,
    pub count: f64,
}

/// Standardised inputs are clipped to ±CLIP (DESIGN.md §4).
pub const CLIP: f64 = 5.0;
const EPS: f64 = 1e-8;

impl RunningNorm {
    pub fn new(dim: usize) -> Self {
        Self { mean: vec![0.0; dim], var: vec![1.0; dim], count: 0.0 }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merges a batch of rows (row-major, `dim` per row) into the statistics (Chan et al.'s
    /// parallel update, exact for any split of the data into batches).
    pub fn update(&mut self, rows: &[f64]) {
        let dim = self.dim();
        let n = (rows.len() / dim) as f64;
        if n == 0.0 {
            return;
        }
        let mut batch_mean = vec![0.0; dim];
        for row in rows.chunks(dim) {
            for (m, x) in batch_mean.iter_mut().zip(row) {
                *m += x;
            }
        }
        batch_mean.iter_mut().for_each(|m| *m /= n);
        let mut batch_var = vec![0.0; dim];
        for row in rows.chunks(dim) {
            for ((v, x), m) in batch_var.iter_mut().zip(row).zip(&batch_mean) {
                *v += (x - m) * (x - m);
            }
        }
        batch_var.iter_mut().for_each(|v| *v /= n);
        if self.count == 0.0 {
            self.mean = batch_mean;
            self.var = batch_var;
            self.count = n;
            return;
        }
        let total = self.count + n;
        for i in 0..dim {
            let delta = batch_mean[i] - self.mean[i];
            let m2 = self.var[i] * self.count + batch_var[i] * n + delta * delta * self.count * n / total;
            self.mean[i] += delta * n / total;
            self.var[i] = m2 / total;
        }
        self.count = total;
    }

    /// `clip((x − mean) / sqrt(var + ε), −5, 5)` for each row, in place.
    pub fn normalize_in_place(&self, rows: &mut [f64]) {
        for row in rows.chunks_mut(self.dim()) {
            for ((x, m), v) in row.iter_mut().zip(&self.mean).zip(&self.var) {
                *x = ((*x - m) / (v + EPS).sqrt()).clamp(-CLIP, CLIP);
            }
        }
    }

    pub fn normalize(&self, rows: &[f64]) -> Vec<f64> {
        let mut out = rows.to_vec();
        self.normalize_in_place(&mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_updates_equal_one_pass_statistics() {
        let data: Vec<f64> = (0..300).map(|i| ((i * 37 % 101) as f64).sin() * 3.0 + (i % 3) as f64).collect();
        let mut norm = RunningNorm::new(3);
        for chunk in data.chunks(3 * 17) {
            norm.update(chunk);
        }
        for d in 0..3 {
            let col: Vec<f64> = data.iter().skip(d).step_by(3).copied().collect();
            let mean = col.iter().sum::<f64>() / col.len() as f64;
            let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / col.len() as f64;
            assert!((norm.mean[d] - mean).abs() < 1e-12);
            assert!((norm.var[d] - var).abs() < 1e-12);
        }
        assert_eq!(norm.count, 100.0);
    }

    #[test]
    fn normalised_values_are_clipped() {
        let mut norm = RunningNorm::new(1);
        norm.update(&[0.0, 2.0]);
        assert_eq!(norm.normalize(&[1.0, 1e6, -1e6]), vec![0.0, CLIP, -CLIP]);
    }
}
