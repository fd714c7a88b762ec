//! numpy's summation order, so that rewards match Gymnasium's to the last bit.
//!
//! `np.sum` over a contiguous float64 array does not add left to right: it uses pairwise
//! summation with eight accumulators for blocks of up to 128 elements. Rewards that sum
//! squares (control and contact costs) differ in the last bits unless they are added in the same
//! order.

/// `np.sum(values)` for a contiguous 1-D float64 array.
pub fn sum(values: &[f64]) -> f64 {
    const BLOCK: usize = 128;
    let n = values.len();
    if n < 8 {
        let mut total = 0.0;
        for &v in values {
            total += v;
        }
        total
    } else if n <= BLOCK {
        let mut acc = [0.0; 8];
        acc.copy_from_slice(&values[..8]);
        let whole = n - n % 8;
        for chunk in values[8..whole].chunks_exact(8) {
            for (a, &v) in acc.iter_mut().zip(chunk) {
                *a += v;
            }
        }
        let mut total = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
        for &v in &values[whole..] {
            total += v;
        }
        total
    } else {
        let half = n / 2;
        let half = half - half % 8;
        sum(&values[..half]) + sum(&values[half..])
    }
}

/// `np.sum(np.square(values))`.
pub fn sum_of_squares(values: &[f64]) -> f64 {
    sum_mapped(values, |v| v * v)
}

/// `np.sum(f(values))` without allocating for the short arrays the tasks use.
pub fn sum_mapped(values: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let mut buf = [0.0; 256];
    if values.len() <= buf.len() {
        for (b, &v) in buf.iter_mut().zip(values) {
            *b = f(v);
        }
        sum(&buf[..values.len()])
    } else {
        let mapped: Vec<f64> = values.iter().map(|&v| f(v)).collect();
        sum(&mapped)
    }
}

/// `np.clip(value, low, high)`.
pub fn clip(value: f64, low: f64, high: f64) -> f64 {
    value.max(low).min(high)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_sums_add_left_to_right() {
        assert_eq!(sum(&[]), 0.0);
        assert_eq!(sum(&[0.1, 0.2, 0.3]), (0.1 + 0.2) + 0.3);
    }

    #[test]
    fn block_sums_use_eight_accumulators() {
        // 1e16 swamps small addends added left to right, but not in numpy's order, where
        // the 1.0s collect in accumulators 1..7 before meeting the large values.
        let mut v = vec![1.0; 17];
        v[0] = 1e16;
        v[8] = -1e16;
        // acc0 = 1e16 + -1e16 = 0, acc1..7 = 2.0 each, then the 17th element.
        assert_eq!(sum(&v), 15.0);
        let naive: f64 = v.iter().sum();
        assert_ne!(naive, 15.0);
    }

    #[test]
    fn long_sums_split_in_halves_of_multiples_of_eight() {
        let v: Vec<f64> = (0..300).map(|i| (i as f64).sin() * 1e3).collect();
        assert_eq!(sum(&v), sum(&v[..144]) + sum(&v[144..]));
    }
}
