//! Running mean and variance of observations, used to standardise network inputs.

use serde::{Deserialize, Serialize};

/// How the standard deviation that divides the inputs is kept away from zero.
///
/// The floor decides what a rarely nonzero feature becomes: Ant's and Humanoid's contact
/// forces are zero in 90–98% of steps, so their variance is tiny and, divided by
/// sqrt(var + 1e-8), their rare nonzero values land on the ±5 clip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum StdFloor {
    /// std = sqrt(var + 1e-8). zoo's first choice; the runs and checkpoints made before the
    /// choice existed use it, so it is what a config without the field means.
    #[default]
    Epsilon,
    /// std = sqrt(max(var, 1e-2)), a floor of 0.1: baselines' `RunningMeanStd`, which the BGAIL
    /// authors' policy and discriminator use.
    Baselines,
}

impl StdFloor {
    /// The divisor for a feature of variance `var`.
    pub fn std(self, var: f64) -> f64 {
        match self {
            StdFloor::Epsilon => (var + 1e-8).sqrt(),
            StdFloor::Baselines => var.max(1e-2).sqrt(),
        }
    }
}

/// Standardises inputs with a running mean/std over everything seen so far, clipped to ±5.
#[derive(Debug, Clone, PartialEq)]
pub struct RunningNorm {
    pub mean: Vec<f64>,
    /// Population variance of what was seen.
    pub var: Vec<f64>,
    pub count: f64,
    pub floor: StdFloor,
}

/// Standardised inputs are clipped to ±CLIP, as the BGAIL authors' normalisers (baselines'
/// `RunningMeanStd`) clip them.
pub const CLIP: f64 = 5.0;

impl RunningNorm {
    pub fn new(dim: usize, floor: StdFloor) -> Self {
        Self { mean: vec![0.0; dim], var: vec![1.0; dim], count: 0.0, floor }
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

    /// `clip((x − mean) / std, −5, 5)` for each row, in place, with std floored as
    /// [`StdFloor`] says.
    pub fn normalize_in_place(&self, rows: &mut [f64]) {
        let std: Vec<f64> = self.var.iter().map(|&v| self.floor.std(v)).collect();
        for row in rows.chunks_mut(self.dim()) {
            for ((x, m), s) in row.iter_mut().zip(&self.mean).zip(&std) {
                *x = ((*x - m) / s).clamp(-CLIP, CLIP);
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
        let mut norm = RunningNorm::new(3, StdFloor::Epsilon);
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
        let mut norm = RunningNorm::new(1, StdFloor::Epsilon);
        norm.update(&[0.0, 2.0]);
        assert_eq!(norm.normalize(&[1.0, 1e6, -1e6]), vec![0.0, CLIP, -CLIP]);
    }

    /// The two floors against their formulas, on a feature that is zero in 97 of 100 rows
    /// (like a foot's contact force) and a feature of unit variance.
    #[test]
    fn the_std_floor_decides_what_a_rare_feature_becomes() {
        let rows: Vec<f64> =
            (0..100).flat_map(|i| [if i < 3 { 0.05 } else { 0.0 }, (i as f64 * 0.37).sin() * 1.4]).collect();
        for floor in [StdFloor::Epsilon, StdFloor::Baselines] {
            let mut norm = RunningNorm::new(2, floor);
            norm.update(&rows);
            let (m, v) = (norm.mean[0], norm.var[0]);
            assert!(v < 1e-2 && norm.var[1] > 1e-2);
            let rare = norm.normalize(&[0.05, 0.0])[0];
            let expected = match floor {
                StdFloor::Epsilon => (0.05 - m) / (v + 1e-8).sqrt(),
                StdFloor::Baselines => (0.05 - m) / 0.1,
            };
            assert_eq!(rare, expected.clamp(-CLIP, CLIP));
            // Above the floor both divide by the plain std (to 1e-8 relative).
            let wide = norm.normalize(&[0.0, 1.0])[1];
            let plain = (1.0 - norm.mean[1]) / norm.var[1].sqrt();
            assert!((wide - plain).abs() < 1e-7 * plain.abs(), "{floor:?}: {wide} vs {plain}");
        }
        // The rare feature's 0.05 lands on the clip under the epsilon floor, at 0.49 under baselines'.
        let mut eps = RunningNorm::new(2, StdFloor::Epsilon);
        let mut base = RunningNorm::new(2, StdFloor::Baselines);
        eps.update(&rows);
        base.update(&rows);
        assert!(eps.normalize(&[0.05, 0.0])[0] > 2.5 && base.normalize(&[0.05, 0.0])[0] < 0.6);
    }
}
