//! `dst = lhs · rhs` for the stacked MLP's GEMMs.
//!
//! The `gemm` crate computes them, except in f32 on CPUs with AVX-512, where our own kernel does
//! (the crate's AVX-512 kernels need a nightly compiler; its AVX2 ones reach about half of
//! AVX-512's peak). Our kernel computes every output exactly as the crate's FMA kernels do, so
//! training results do not depend on which one ran: each output starts from +0 and adds the
//! products of its depth in order, one fused multiply-add each, within the depth blocks the crate
//! splits k into, and the blocks' sums are added to the output in order. Lanes run across a
//! row's outputs, never along a sum. `matmul_kernel_is_bit_identical_to_the_gemm_crate` checks it.

use std::any::TypeId;

use super::stacked::Float;

/// Which code computes a product.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Ours where it applies, else the crate's.
    Auto,
    /// The `gemm` crate.
    GemmCrate,
    /// Our AVX-512 kernel (f32 only).
    Avx512,
}

impl Kernel {
    /// The kernel that runs a product of this type and shape on this CPU.
    pub fn resolve<T: Float>(self, (m, n, k): (usize, usize, usize)) -> Kernel {
        match self {
            Kernel::Auto => {
                #[cfg(target_arch = "x86_64")]
                if TypeId::of::<T>() == TypeId::of::<f32>()
                    && avx512::covers(m, n, k)
                    && std::is_x86_feature_detected!("avx512f")
                {
                    return Kernel::Avx512;
                }
                let _ = (m, n, k);
                Kernel::GemmCrate
            }
            other => other,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Kernel::Auto => "auto",
            Kernel::GemmCrate => "gemm crate",
            Kernel::Avx512 => "ours (AVX-512)",
        }
    }
}

/// How many values a `rows × cols` matrix at (row, column) `strides` spans. Panics where that
/// does not fit a `usize` (or the matrix is empty), rather than wrapping to a small extent that
/// the GEMM's bounds checks would then wave through.
pub fn strided_len((row_stride, col_stride): (usize, usize), rows: usize, cols: usize) -> usize {
    let span = |n: usize, stride: usize| n.checked_sub(1).and_then(|n| n.checked_mul(stride));
    span(rows, row_stride)
        .zip(span(cols, col_stride))
        .and_then(|(r, c)| r.checked_add(c)?.checked_add(1))
        .unwrap_or_else(|| {
            panic!("a {rows}×{cols} matrix at strides ({row_stride}, {col_stride}) has no extent in memory")
        })
}

/// m×n, the outputs of an `[m×k]·[k×n]` product, checked not to overflow.
fn output_len((m, n, _): (usize, usize, usize)) -> usize {
    m.checked_mul(n).unwrap_or_else(|| panic!("a {m}×{n} product does not fit in memory"))
}

/// `dst = lhs[m×k] · rhs[k×n]`, `dst` row-major `[m×n]`, the inputs given by their (row, column)
/// strides. The GEMM only writes `dst` (it is never read), so it need not be initialised.
///
/// # Safety
///
/// `dst` must be valid for writes of m×n values and must not alias the inputs.
unsafe fn gemm_raw<T: Float>(
    kernel: Kernel,
    (m, n, k): (usize, usize, usize),
    dst: *mut T,
    lhs: &[T],
    lhs_strides: (usize, usize),
    rhs: &[T],
    rhs_strides: (usize, usize),
) {
    assert!(m > 0 && n > 0 && k > 0);
    assert!(lhs.len() >= strided_len(lhs_strides, m, k) && rhs.len() >= strided_len(rhs_strides, k, n));
    match kernel.resolve::<T>((m, n, k)) {
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => {
            assert!(
                TypeId::of::<T>() == TypeId::of::<f32>() && std::is_x86_feature_detected!("avx512f"),
                "the AVX-512 kernel runs f32 on CPUs with AVX-512F"
            );
            // SAFETY: T is f32 (same layout) and the CPU has AVX-512F; the asserts bound the
            // reads and the caller vouches for `dst`.
            unsafe {
                let lhs = std::slice::from_raw_parts(lhs.as_ptr().cast::<f32>(), lhs.len());
                let rhs = std::slice::from_raw_parts(rhs.as_ptr().cast::<f32>(), rhs.len());
                avx512::gemm((m, n, k), dst.cast::<f32>(), lhs, lhs_strides, rhs, rhs_strides);
            }
        }
        // SAFETY: the asserts keep every read inside `lhs` and `rhs`; the caller vouches for
        // `dst`. With `read_dst = false` every element of `dst` is written once (k > 0).
        _ => unsafe {
            gemm::gemm(
                m,
                n,
                k,
                dst,
                1,
                n as isize,
                false,
                lhs.as_ptr(),
                lhs_strides.1 as isize,
                lhs_strides.0 as isize,
                rhs.as_ptr(),
                rhs_strides.1 as isize,
                rhs_strides.0 as isize,
                T::ONE,
                T::ONE,
                false,
                false,
                false,
                gemm::Parallelism::None,
            )
        },
    }
}

/// `dst = lhs[m×k] · rhs[k×n]` into the row-major `[m×n]` slice `dst`.
pub fn gemm_into<T: Float>(
    dims: (usize, usize, usize),
    dst: &mut [T],
    lhs: &[T],
    lhs_strides: (usize, usize),
    rhs: &[T],
    rhs_strides: (usize, usize),
) {
    assert!(dst.len() >= output_len(dims));
    // SAFETY: `dst` holds m×n values and, borrowed mutably, aliases neither input.
    unsafe { gemm_raw(Kernel::Auto, dims, dst.as_mut_ptr(), lhs, lhs_strides, rhs, rhs_strides) }
}

/// `lhs[m×k] · rhs[k×n]` by `kernel` into a new row-major `[m×n]`, written by the GEMM without
/// first being zeroed (a zeroing pass cost as much as the small GEMMs' packing).
pub fn gemm_new<T: Float>(
    kernel: Kernel,
    dims: (usize, usize, usize),
    lhs: &[T],
    lhs_strides: (usize, usize),
    rhs: &[T],
    rhs_strides: (usize, usize),
) -> Vec<T> {
    let len = output_len(dims);
    let mut dst: Vec<T> = Vec::with_capacity(len);
    // SAFETY: `dst` has room for m×n values and is new, so it aliases neither input; the GEMM
    // writes all of them before `set_len` exposes them.
    unsafe {
        gemm_raw(kernel, dims, dst.as_mut_ptr(), lhs, lhs_strides, rhs, rhs_strides);
        dst.set_len(len);
    }
    dst
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;
    use std::cell::RefCell;

    const LANES: usize = 16;
    /// A tile is `ROWS` rows by `VECS` vectors of outputs: 24 accumulators, with room left in
    /// the 32 registers for the rhs row and the broadcast lhs value.
    const ROWS: usize = 6;
    const VECS: usize = 4;
    /// The tile of the gemm crate's f32 FMA kernels, which sets its depth blocks.
    const CRATE_MR: usize = 24;
    const CRATE_NR: usize = 4;

    thread_local! {
        /// A strided rhs's current depth block, packed row-major.
        static PACKED: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
    }

    /// Whether the crate runs this shape through the kernels we reproduce: it computes k ≤ 2 and
    /// single rows or columns with its vector-matrix code, which sums in another order.
    pub fn covers(m: usize, n: usize, k: usize) -> bool {
        k > 2 && m > 1 && n > 1
    }

    /// The depth the crate's kernels sum in one go. It computes a row-major product transposed
    /// (its m is our n), and sizes the depth block from the caches, as here.
    pub(super) fn depth_block(m: usize, n: usize, k: usize) -> usize {
        let (crate_m, crate_n) = (n, m);
        if crate_m <= 64 && crate_n <= 64 {
            k.min(512)
        } else {
            gemm_common::cache::kernel_params(crate_m, crate_n, k, CRATE_MR, CRATE_NR, size_of::<f32>()).kc
        }
    }

    /// # Safety
    ///
    /// The CPU has AVX-512F; `lhs` and `rhs` hold the strided extents of `[m×k]` and `[k×n]`;
    /// `dst` is valid for writes of m×n values and aliases neither.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn gemm(
        (m, n, k): (usize, usize, usize),
        dst: *mut f32,
        lhs: &[f32],
        (lhs_rs, lhs_cs): (usize, usize),
        rhs: &[f32],
        (rhs_rs, rhs_cs): (usize, usize),
    ) {
        let kc = depth_block(m, n, k);
        PACKED.with_borrow_mut(|packed| {
            let mut depth = 0;
            while depth < k {
                let block = kc.min(k - depth);
                // The kernel reads rhs rows as vectors; a strided rhs (a transposed weight) is
                // copied into rows first.
                let (rhs_block, rhs_block_rs) = if rhs_cs == 1 {
                    (&rhs[depth * rhs_rs..], rhs_rs)
                } else {
                    packed.clear();
                    for kk in depth..depth + block {
                        packed.extend((0..n).map(|j| rhs[kk * rhs_rs + j * rhs_cs]));
                    }
                    (&packed[..], n)
                };
                // Column groups outside, rows inside: a group's rhs stays in cache while every
                // row passes over it.
                for col in (0..n).step_by(VECS * LANES) {
                    let cols = (n - col).min(VECS * LANES);
                    let mut row = 0;
                    while row < m {
                        let rows = (m - row).min(ROWS);
                        let tile = Tile {
                            depth: block,
                            lhs: lhs[row * lhs_rs + depth * lhs_cs..].as_ptr(),
                            lhs_rs,
                            lhs_cs,
                            rhs: rhs_block[col..].as_ptr(),
                            rhs_rs: rhs_block_rs,
                            // SAFETY: row < m and col < n.
                            dst: unsafe { dst.add(row * n + col) },
                            dst_rs: n,
                            cols,
                            first: depth == 0,
                        };
                        // SAFETY: the tile's reads and writes lie inside the caller's extents:
                        // the masks stop every vector at column n.
                        unsafe { tile.run(rows) };
                        row += rows;
                    }
                }
                depth += block;
            }
        })
    }

    /// Up to `ROWS` rows by `cols` ≤ `VECS × LANES` columns of outputs, over one depth block.
    struct Tile {
        depth: usize,
        lhs: *const f32,
        lhs_rs: usize,
        lhs_cs: usize,
        rhs: *const f32,
        rhs_rs: usize,
        dst: *mut f32,
        dst_rs: usize,
        cols: usize,
        /// The first depth block writes the outputs; later ones add to them.
        first: bool,
    }

    impl Tile {
        #[target_feature(enable = "avx512f")]
        unsafe fn run(&self, rows: usize) {
            macro_rules! by_vecs {
                ($r:literal) => {
                    match self.cols.div_ceil(LANES) {
                        1 => self.kernel::<$r, 1>(),
                        2 => self.kernel::<$r, 2>(),
                        3 => self.kernel::<$r, 3>(),
                        _ => self.kernel::<$r, 4>(),
                    }
                };
            }
            // SAFETY: as the caller's.
            unsafe {
                match rows {
                    1 => by_vecs!(1),
                    2 => by_vecs!(2),
                    3 => by_vecs!(3),
                    4 => by_vecs!(4),
                    5 => by_vecs!(5),
                    _ => by_vecs!(6),
                }
            }
        }

        #[inline(always)]
        unsafe fn kernel<const R: usize, const V: usize>(&self) {
            // Lanes past the last column are neither read nor written.
            let mask: [__mmask16; V] = std::array::from_fn(|v| {
                let left = self.cols - v * LANES;
                if left >= LANES { !0 } else { (1 << left) - 1 }
            });
            // SAFETY: inlined into `run`'s AVX-512 frame; pointers as the caller's.
            unsafe {
                let mut acc = [[_mm512_setzero_ps(); V]; R];
                for kk in 0..self.depth {
                    let b_row = self.rhs.add(kk * self.rhs_rs);
                    let b: [__m512; V] = std::array::from_fn(|v| _mm512_maskz_loadu_ps(mask[v], b_row.add(v * LANES)));
                    let a_col = self.lhs.add(kk * self.lhs_cs);
                    for (r, acc_r) in acc.iter_mut().enumerate() {
                        let a = _mm512_set1_ps(*a_col.add(r * self.lhs_rs));
                        for (acc_rv, &b_v) in acc_r.iter_mut().zip(&b) {
                            *acc_rv = _mm512_fmadd_ps(a, b_v, *acc_rv);
                        }
                    }
                }
                for (r, acc_r) in acc.iter().enumerate() {
                    for (v, &sum) in acc_r.iter().enumerate() {
                        let out = self.dst.add(r * self.dst_rs + v * LANES);
                        let value =
                            if self.first { sum } else { _mm512_add_ps(_mm512_maskz_loadu_ps(mask[v], out), sum) };
                        _mm512_mask_storeu_ps(out, mask[v], value);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};

    use super::*;

    /// Every shape and stride pattern the stacked MLP multiplies with, at the batch sizes of
    /// Hopper (1000 + 1000 pairs), Ant and Humanoid (5000 + 5000), and odd sizes around the
    /// tile and depth-block edges.
    #[test]
    fn matmul_kernel_is_bit_identical_to_the_gemm_crate() {
        #[cfg(target_arch = "x86_64")]
        if !std::is_x86_feature_detected!("avx512f") {
            eprintln!("skipped: this CPU has no AVX-512F, so only the gemm crate's kernels run here");
            return;
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            eprintln!("skipped: our kernel is x86-64 only");
            return;
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut shapes = Vec::new();
        for b in [2000, 10000, 37] {
            for (n_in, n_o) in [(14, 100), (100, 100), (113, 100), (365, 100), (100, 64), (23, 17)] {
                // forward z = input · Wᵀ; ∂W = δᵀ · input; δ_prev = δ · W.
                shapes.push(((b, n_o, n_in), (n_in, 1), (1, n_in)));
                shapes.push(((n_o, n_in, b), (1, n_o), (n_in, 1)));
                shapes.push(((b, n_in, n_o), (n_o, 1), (n_in, 1)));
            }
        }
        for (m, n, k) in [(7, 3, 3), (6, 16, 513), (65, 65, 1025), (2, 2, 4000), (100, 33, 600)] {
            shapes.push(((m, n, k), (k, 1), (n, 1)));
        }
        let mut checked = 0;
        // The kernel must split its sums where the crate does; at least one shape must be split
        // on this CPU (its caches size the blocks), or the test checks no split at all.
        let split = shapes.iter().filter(|((m, n, k), _, _)| avx512::depth_block(*m, *n, *k) < *k).count();
        assert!(split > 0, "no shape's depth is split into blocks on this CPU's cache sizes");
        for ((m, n, k), ls, rs) in shapes {
            let lhs: Vec<f32> = (0..strided_len(ls, m, k)).map(|_| rng.random_range(-1.0..1.0)).collect();
            let rhs: Vec<f32> = (0..strided_len(rs, k, n)).map(|_| rng.random_range(-1.0..1.0)).collect();
            let ours = gemm_new(Kernel::Avx512, (m, n, k), &lhs, ls, &rhs, rs);
            let reference = gemm_new(Kernel::GemmCrate, (m, n, k), &lhs, ls, &rhs, rs);
            let differ = ours.iter().zip(&reference).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
            assert_eq!(
                differ, 0,
                "{m}×{k}·{k}×{n} (strides {ls:?}, {rs:?}): {differ} outputs differ from the gemm crate's"
            );
            checked += 1;
        }
        assert_eq!(checked, 59);
        eprintln!("{split} of the {checked} shapes have their depth split into blocks on this CPU");
        // And both are the product: against an f64 reference within f32 rounding.
        let (m, n, k) = (50, 40, 3000);
        let lhs: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
        let rhs: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let ours = gemm_new(Kernel::Auto, (m, n, k), &lhs, (k, 1), &rhs, (n, 1));
        for i in 0..m {
            for j in 0..n {
                let exact: f64 = (0..k).map(|kk| f64::from(lhs[i * k + kk]) * f64::from(rhs[kk * n + j])).sum();
                assert!(
                    (f64::from(ours[i * n + j]) - exact).abs() < 1e-3,
                    "({i}, {j}): {} vs {exact}",
                    ours[i * n + j]
                );
            }
        }
    }

    /// Shapes whose sizes overflow are refused by the safe functions, not wrapped into a small
    /// allocation that the kernel would then write past.
    #[test]
    fn overflowing_shapes_panic_instead_of_writing_out_of_bounds() {
        let (lhs, rhs) = (vec![1.0f32; 4], vec![1.0f32; 4]);
        let huge = usize::MAX / 2 + 1;
        for (dims, ls, rs) in
            [((huge, 2, 1), (1, 1), (1, 1)), ((2, 2, 2), (huge, 1), (1, 1)), ((2, 2, 2), (1, 1), (1, huge))]
        {
            let caught = std::panic::catch_unwind(|| gemm_new(Kernel::GemmCrate, dims, &lhs, ls, &rhs, rs));
            assert!(caught.is_err(), "{dims:?} at strides {ls:?}, {rs:?} was not refused");
        }
        let mut dst = vec![0.0f32; 4];
        let caught = std::panic::catch_unwind(move || gemm_into((huge, 2, 1), &mut dst, &lhs, (1, 1), &rhs, (1, 1)));
        assert!(caught.is_err());
    }
}
