//! Stein variational gradient descent (Liu & Wang 2016) over flattened parameter particles,
//! with the RBF kernel and the median-heuristic bandwidth, and Adam on each particle (paper
//! §4, eq. 24; Algorithm 1 lines 6–11).

use crate::nn::Adam;

/// ‖φ_i − φ_j‖² for all pairs, row-major `K × K`.
pub fn pairwise_sq_dists(particles: &[Vec<f64>]) -> Vec<f64> {
    let k = particles.len();
    let mut d = vec![0.0; k * k];
    for i in 0..k {
        for j in i + 1..k {
            let s: f64 = particles[i].iter().zip(&particles[j]).map(|(a, b)| (a - b) * (a - b)).sum();
            d[i * k + j] = s;
            d[j * k + i] = s;
        }
    }
    d
}

/// The median heuristic: with m the median of all K² pairwise squared distances (the zero
/// diagonal included), h = sqrt(0.5·m / ln(K + 1)). One particle has no neighbours: h = 1.
/// Identical particles (m = 0) also get h = 1, where the heuristic would divide by zero.
pub fn median_bandwidth(sq_dists: &[f64], k: usize) -> f64 {
    if k == 1 {
        return 1.0;
    }
    let mut sorted = sq_dists.to_vec();
    sorted.sort_by(|a, b| a.partial_cmp(b).expect("distances are finite"));
    let n = sorted.len();
    let median = if n % 2 == 1 { sorted[n / 2] } else { 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]) };
    if median > 0.0 { (0.5 * median / ((k + 1) as f64).ln()).sqrt() } else { 1.0 }
}

/// The SVGD direction for each particle (eq. 24):
/// φ*(x_i) = (1/K) Σ_j [k(x_j, x_i) ∇log p(x_j) + ∇_{x_j} k(x_j, x_i)],
/// with k(x, y) = exp(−‖x − y‖² / (2h²)), so ∇_{x_j} k(x_j, x_i) = k(x_j, x_i)(x_i − x_j)/h².
/// The first term drives particles up the log density; the second pushes them apart.
/// Returns the directions and the bandwidth used.
pub fn svgd_direction(particles: &[Vec<f64>], grad_log_p: &[Vec<f64>]) -> (Vec<Vec<f64>>, f64) {
    let k = particles.len();
    assert_eq!(grad_log_p.len(), k);
    let sq = pairwise_sq_dists(particles);
    let h = median_bandwidth(&sq, k);
    let kernel: Vec<f64> = sq.iter().map(|d| (-d / (2.0 * h * h)).exp()).collect();
    let dim = particles[0].len();
    let mut phi = vec![vec![0.0; dim]; k];
    for i in 0..k {
        for j in 0..k {
            let kij = kernel[j * k + i];
            for d in 0..dim {
                phi[i][d] += kij * grad_log_p[j][d] + kij * (particles[i][d] - particles[j][d]) / (h * h);
            }
        }
        phi[i].iter_mut().for_each(|v| *v /= k as f64);
    }
    (phi, h)
}

/// SVGD with one Adam per particle, ascending the direction.
#[derive(Debug, Clone, PartialEq)]
pub struct Svgd {
    pub adams: Vec<Adam>,
}

impl Svgd {
    pub fn new(k: usize, dim: usize, lr: f64) -> Self {
        Self { adams: (0..k).map(|_| Adam::new(dim, lr)).collect() }
    }

    /// Moves every particle one step along its SVGD direction; returns the bandwidth.
    pub fn svgd_step(&mut self, particles: &mut [Vec<f64>], grad_log_p: &[Vec<f64>]) -> f64 {
        let (phi, h) = svgd_direction(particles, grad_log_p);
        for ((p, dir), adam) in particles.iter_mut().zip(&phi).zip(&mut self.adams) {
            let descent: Vec<f64> = dir.iter().map(|v| -v).collect();
            adam.descend(p, &descent);
        }
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// K = 3 particles on a line at 0, 1, 3: squared distances {0,0,0,1,1,4,4,9,9}, median 1,
    /// so h = sqrt(0.5 / ln 4).
    #[test]
    fn median_bandwidth_hand_computed() {
        let particles = vec![vec![0.0], vec![1.0], vec![3.0]];
        let sq = pairwise_sq_dists(&particles);
        assert_eq!(sq, vec![0.0, 1.0, 9.0, 1.0, 0.0, 4.0, 9.0, 4.0, 0.0]);
        let h = median_bandwidth(&sq, 3);
        assert!((h - (0.5 / 4f64.ln()).sqrt()).abs() < 1e-15);
        // An even count averages the two middle values: K = 2 at distance² 4 gives
        // {0, 0, 4, 4}, median 2, h = sqrt(1 / ln 3).
        let h2 = median_bandwidth(&pairwise_sq_dists(&[vec![0.0, 0.0], vec![2.0, 0.0]]), 2);
        assert!((h2 - (1.0 / 3f64.ln()).sqrt()).abs() < 1e-15);
        assert_eq!(median_bandwidth(&[0.0], 1), 1.0);
    }

    /// With one particle the kernel is 1 and its gradient 0: SVGD is gradient ascent.
    #[test]
    fn one_particle_is_plain_gradient_ascent() {
        let (phi, h) = svgd_direction(&[vec![0.3, -2.0]], &[vec![1.5, 0.25]]);
        assert_eq!(h, 1.0);
        assert_eq!(phi, vec![vec![1.5, 0.25]]);
    }

    /// The direction against a hand computation for two 1-D particles.
    #[test]
    fn direction_hand_computed() {
        let x = [vec![0.0], vec![1.0]];
        let g = [vec![1.0], vec![-1.0]];
        let (phi, h) = svgd_direction(&x, &g);
        let k01 = (-1.0 / (2.0 * h * h)).exp();
        // φ_0 = ½ [1·1 + k·(−1) + k·(0 − 1)/h²]; φ_1 = ½ [k·1 + 1·(−1) + k·(1 − 0)/h²]
        let phi0 = 0.5 * (1.0 - k01 - k01 / (h * h));
        let phi1 = 0.5 * (k01 - 1.0 + k01 / (h * h));
        assert!((phi[0][0] - phi0).abs() < 1e-15 && (phi[1][0] - phi1).abs() < 1e-15);
    }
}
