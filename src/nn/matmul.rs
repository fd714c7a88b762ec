//! `dst = lhs · rhs` for the stacked MLP's GEMMs.
//!
//! The `gemm` crate computes them, except in f32 on CPUs with AVX-512 or AVX2 and FMA, where our
//! own kernel does: the crate's AVX-512 kernels need a nightly compiler (its AVX2 ones reach
//! about half of AVX-512's peak), and on AVX2 its packing and edge handling cost more than the
//! particles' thin layers (depth 14 on Hopper) leave room for. Our kernel computes every output
//! exactly as the crate's FMA kernels do, so training results do not depend on which one ran:
//! each output starts from +0 and adds the products of its depth in order, one fused
//! multiply-add each, within the depth blocks the crate splits k into, and the blocks' sums are
//! added to the output in order. Lanes run across a row's outputs, never along a sum, so the
//! vector width changes nothing. `matmul_kernels_are_bit_identical_to_the_gemm_crate` checks it.

use std::any::TypeId;

use super::stacked::Float;

/// Which code computes a product.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Ours where it applies, at the widest vectors the CPU has, else the crate's.
    Auto,
    /// The `gemm` crate.
    GemmCrate,
    /// Our kernel on AVX-512 (f32 only).
    Avx512,
    /// Our kernel on AVX2 and FMA (f32 only).
    Avx2,
}

impl Kernel {
    /// The kernel that runs a product of this type and shape on this CPU.
    pub fn resolve<T: Float>(self, (m, n, k): (usize, usize, usize)) -> Kernel {
        match self {
            Kernel::Auto => {
                #[cfg(target_arch = "x86_64")]
                if TypeId::of::<T>() == TypeId::of::<f32>() && ours::covers(m, n, k) {
                    if std::is_x86_feature_detected!("avx512f") {
                        return Kernel::Avx512;
                    }
                    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                        return Kernel::Avx2;
                    }
                }
                let _ = (m, n, k);
                Kernel::GemmCrate
            }
            other => other,
        }
    }

    /// Whether this CPU can run the kernel on f32.
    pub fn available(self) -> bool {
        match self {
            Kernel::Auto | Kernel::GemmCrate => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => std::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Kernel::Auto => "auto",
            Kernel::GemmCrate => "gemm crate",
            Kernel::Avx512 => "ours (AVX-512)",
            Kernel::Avx2 => "ours (AVX2)",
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
        ours @ (Kernel::Avx512 | Kernel::Avx2) => {
            assert!(
                TypeId::of::<T>() == TypeId::of::<f32>() && ours.available(),
                "{} runs f32 on CPUs with its instructions",
                ours.name()
            );
            // SAFETY: T is f32 (same layout) and the CPU has the kernel's instructions; the
            // asserts bound the reads and the caller vouches for `dst`.
            unsafe {
                let lhs = std::slice::from_raw_parts(lhs.as_ptr().cast::<f32>(), lhs.len());
                let rhs = std::slice::from_raw_parts(rhs.as_ptr().cast::<f32>(), rhs.len());
                let dst = dst.cast::<f32>();
                if ours == Kernel::Avx512 {
                    ours::gemm_avx512((m, n, k), dst, lhs, lhs_strides, rhs, rhs_strides);
                } else {
                    ours::gemm_avx2((m, n, k), dst, lhs, lhs_strides, rhs, rhs_strides);
                }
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
mod ours {
    use std::arch::x86_64::*;
    use std::cell::RefCell;

    /// The gemm crate's f32 FMA kernel tile (3 AVX2 vectors by 4), which sets its depth blocks.
    const CRATE_MR: usize = 24;
    const CRATE_NR: usize = 4;

    /// How deep a slice of a depth block the tiles sweep at a time.
    const SLICE: usize = 128;
    /// The most accumulators (f32) a sliced sweep keeps between slices: 256 KiB, half of L2.
    const PARTIAL_MAX: usize = 1 << 16;

    thread_local! {
        /// A strided rhs's current depth block, packed row-major.
        static PACKED: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
        /// The accumulators of a depth block swept in slices, between slices.
        static PARTIAL: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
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

    /// A vector unit's f32 operations: the one tiling below runs on either width. Its methods
    /// are inlined into the `#[target_feature]` entry points, which is what lets the intrinsics
    /// compile to single instructions.
    pub(super) trait Isa {
        const LANES: usize;
        /// The largest tile, rows by vectors of outputs, whose accumulators fit the registers
        /// with the rhs row's vectors and the broadcast lhs value.
        const ROWS: usize;
        const VECS: usize;
        type V: Copy;
        type M: Copy;
        /// A mask of the first `left` lanes (all of them when `left ≥ LANES`).
        unsafe fn mask(left: usize) -> Self::M;
        unsafe fn zero() -> Self::V;
        unsafe fn splat(x: f32) -> Self::V;
        /// Reads the masked lanes, zeroing the rest; never touches memory past the mask.
        unsafe fn load(p: *const f32, m: Self::M) -> Self::V;
        /// Reads all lanes.
        unsafe fn load_full(p: *const f32) -> Self::V;
        unsafe fn store(p: *mut f32, m: Self::M, full: bool, v: Self::V);
        /// Writes all lanes.
        unsafe fn store_full(p: *mut f32, v: Self::V);
        unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
        unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    }

    /// 32 registers of 16 lanes: tiles of 6 rows by 4 vectors.
    pub(super) struct Avx512;

    impl Isa for Avx512 {
        const LANES: usize = 16;
        const ROWS: usize = 6;
        const VECS: usize = 4;
        type V = __m512;
        type M = __mmask16;
        #[inline(always)]
        unsafe fn mask(left: usize) -> __mmask16 {
            if left >= 16 { !0 } else { (1 << left) - 1 }
        }
        #[inline(always)]
        unsafe fn zero() -> __m512 {
            unsafe { _mm512_setzero_ps() }
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m512 {
            unsafe { _mm512_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f32, m: __mmask16) -> __m512 {
            unsafe { _mm512_maskz_loadu_ps(m, p) }
        }
        #[inline(always)]
        unsafe fn load_full(p: *const f32) -> __m512 {
            unsafe { _mm512_loadu_ps(p) }
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, m: __mmask16, _full: bool, v: __m512) {
            unsafe { _mm512_mask_storeu_ps(p, m, v) }
        }
        #[inline(always)]
        unsafe fn store_full(p: *mut f32, v: __m512) {
            unsafe { _mm512_storeu_ps(p, v) }
        }
        #[inline(always)]
        unsafe fn fma(a: __m512, b: __m512, c: __m512) -> __m512 {
            unsafe { _mm512_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        unsafe fn add(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_add_ps(a, b) }
        }
    }

    /// 16 registers of 8 lanes: tiles of 6 rows by 2 vectors, 12 accumulators, 2 rhs vectors
    /// and the broadcast. (The crate's 4 by 3 needs all 16, and LLVM then spilled one
    /// accumulator in the loop, which cost a third of the speed.)
    pub(super) struct Avx2;

    impl Isa for Avx2 {
        const LANES: usize = 8;
        const ROWS: usize = 6;
        const VECS: usize = 2;
        type V = __m256;
        type M = __m256i;
        #[inline(always)]
        unsafe fn mask(left: usize) -> __m256i {
            let left = left.min(8) as i32;
            unsafe { _mm256_cmpgt_epi32(_mm256_set1_epi32(left), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)) }
        }
        #[inline(always)]
        unsafe fn zero() -> __m256 {
            unsafe { _mm256_setzero_ps() }
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m256 {
            unsafe { _mm256_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f32, m: __m256i) -> __m256 {
            unsafe { _mm256_maskload_ps(p, m) }
        }
        #[inline(always)]
        unsafe fn load_full(p: *const f32) -> __m256 {
            unsafe { _mm256_loadu_ps(p) }
        }
        /// A masked store is slow on some CPUs (microcoded on AMD's), so full vectors store
        /// plainly.
        #[inline(always)]
        unsafe fn store(p: *mut f32, m: __m256i, full: bool, v: __m256) {
            unsafe { if full { _mm256_storeu_ps(p, v) } else { _mm256_maskstore_ps(p, m, v) } }
        }
        #[inline(always)]
        unsafe fn store_full(p: *mut f32, v: __m256) {
            unsafe { _mm256_storeu_ps(p, v) }
        }
        #[inline(always)]
        unsafe fn fma(a: __m256, b: __m256, c: __m256) -> __m256 {
            unsafe { _mm256_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        unsafe fn add(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_add_ps(a, b) }
        }
    }

    /// # Safety
    ///
    /// The CPU has AVX-512F; as [`tiled`].
    #[target_feature(enable = "avx512f")]
    pub unsafe fn gemm_avx512(
        dims: (usize, usize, usize),
        dst: *mut f32,
        lhs: &[f32],
        lhs_strides: (usize, usize),
        rhs: &[f32],
        rhs_strides: (usize, usize),
    ) {
        unsafe { tiled::<Avx512>(dims, dst, lhs, lhs_strides, rhs, rhs_strides) }
    }

    /// # Safety
    ///
    /// The CPU has AVX2 and FMA; as [`tiled`].
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn gemm_avx2(
        dims: (usize, usize, usize),
        dst: *mut f32,
        lhs: &[f32],
        lhs_strides: (usize, usize),
        rhs: &[f32],
        rhs_strides: (usize, usize),
    ) {
        unsafe { tiled::<Avx2>(dims, dst, lhs, lhs_strides, rhs, rhs_strides) }
    }

    /// # Safety
    ///
    /// Inlined into a frame with `I`'s features; `lhs` and `rhs` hold the strided extents of
    /// `[m×k]` and `[k×n]`; `dst` is valid for writes of m×n values and aliases neither.
    #[inline(always)]
    unsafe fn tiled<I: Isa>(
        (m, n, k): (usize, usize, usize),
        dst: *mut f32,
        lhs: &[f32],
        (lhs_rs, lhs_cs): (usize, usize),
        rhs: &[f32],
        (rhs_rs, rhs_cs): (usize, usize),
    ) {
        let kc = depth_block(m, n, k);
        // Taken out and put back rather than borrowed in a closure: a closure would be compiled
        // as a function of its own, without the entry point's features.
        let mut packed = PACKED.take();
        let mut partial = PARTIAL.take();
        let padded = n.div_ceil(I::LANES) * I::LANES;
        let mut depth = 0;
        while depth < k {
            let block = kc.min(k - depth);
            // A deep block (a weight gradient's, whose depth is the batch) is swept in slices:
            // every tile runs over one slice before the next is packed, so the slice's rhs
            // rows and the tiles' lhs stay in L1 and L2 rather than a whole block of each
            // being re-read from further out for every tile. Between slices the accumulators
            // wait in `partial`, stored and reloaded exactly, so each output's chain of
            // multiply-adds over the block is the one an unsliced sweep runs.
            // Only where the accumulators of all m rows fit in L2 (a weight gradient's m is a
            // layer's width): a forward product's m is the batch, whose accumulators would
            // stream through memory once per slice. And not for a single column group, which
            // reads each lhs row once anyway.
            let sliced = n > I::VECS * I::LANES && m * padded <= PARTIAL_MAX;
            let slice_depth = if sliced { SLICE } else { block };
            let slices = block.div_ceil(slice_depth);
            if slices > 1 {
                partial.resize(m * padded, 0.0);
            }
            for slice in 0..slices {
                let from = depth + slice * slice_depth;
                let depth_here = slice_depth.min(depth + block - from);
                // The kernel reads rhs rows as whole vectors, so the slice is copied into rows
                // padded with zeros to a whole number of vectors (a strided rhs, a transposed
                // weight, is gathered on the way). AVX2's masked loads would hold a register
                // each, which its 16 cannot spare beside the accumulators. The copy is 1/m of
                // the slice's arithmetic.
                packed.clear();
                for kk in from..from + depth_here {
                    if rhs_cs == 1 {
                        packed.extend_from_slice(&rhs[kk * rhs_rs..kk * rhs_rs + n]);
                    } else {
                        packed.extend((0..n).map(|j| rhs[kk * rhs_rs + j * rhs_cs]));
                    }
                    packed.resize(packed.len() + padded - n, 0.0);
                }
                // Rows outside, column groups inside: a tile's rows of lhs stay in L1 while it
                // passes over the slice's columns, and the padded slice stays in L2 for every
                // row. (Columns outside streamed the whole lhs once per column group, 7 times
                // at AVX2's 16 columns and 100 outputs.)
                let mut row = 0;
                while row < m {
                    let rows = (m - row).min(I::ROWS);
                    for col in (0..n).step_by(I::VECS * I::LANES) {
                        let tile = Tile {
                            depth: depth_here,
                            lhs: lhs[row * lhs_rs + from * lhs_cs..].as_ptr(),
                            lhs_rs,
                            lhs_cs,
                            rhs: packed[col..].as_ptr(),
                            rhs_rs: padded,
                            // SAFETY: row < m and col < n.
                            dst: unsafe { dst.add(row * n + col) },
                            dst_rs: n,
                            // Only dereferenced when there are slices, and then in bounds.
                            partial: partial.as_mut_ptr().wrapping_add(row * padded + col),
                            partial_rs: padded,
                            cols: (n - col).min(I::VECS * I::LANES),
                            resume: slice > 0,
                            finish: slice + 1 == slices,
                            first: depth == 0,
                        };
                        // SAFETY: the tile's reads and writes lie inside the caller's extents:
                        // the masks stop every store at column n.
                        unsafe { tile.run::<I>(rows) };
                    }
                    row += rows;
                }
            }
            depth += block;
        }
        PACKED.set(packed);
        PARTIAL.set(partial);
    }

    /// Up to `ROWS` rows by `cols` ≤ `VECS × LANES` columns of outputs, over one slice of a depth
    /// block (the whole block where it is not sliced).
    struct Tile {
        depth: usize,
        lhs: *const f32,
        lhs_rs: usize,
        lhs_cs: usize,
        rhs: *const f32,
        rhs_rs: usize,
        dst: *mut f32,
        dst_rs: usize,
        /// Where the accumulators wait between the slices of a depth block (full vectors: its
        /// rows are padded).
        partial: *mut f32,
        partial_rs: usize,
        cols: usize,
        /// The accumulators start from `partial` (a later slice), else from +0.
        resume: bool,
        /// The block's last slice: the sums go to `dst`; else they wait in `partial`.
        finish: bool,
        /// The first depth block writes the outputs; later ones add to them.
        first: bool,
    }

    impl Tile {
        /// Tiles no larger than `I::ROWS` by `I::VECS` (the larger arms are for the wider unit).
        #[inline(always)]
        unsafe fn run<I: Isa>(&self, rows: usize) {
            macro_rules! by_vecs {
                ($r:literal) => {
                    match self.cols.div_ceil(I::LANES) {
                        1 => self.kernel::<I, $r, 1>(),
                        2 => self.kernel::<I, $r, 2>(),
                        3 => self.kernel::<I, $r, 3>(),
                        _ => self.kernel::<I, $r, 4>(),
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
        unsafe fn kernel<I: Isa, const R: usize, const V: usize>(&self) {
            // Outputs past the last column are neither read nor written (the rhs block is padded
            // with zeros, so its loads need no mask).
            let left = |v: usize| self.cols - v * I::LANES;
            // SAFETY: inlined into an entry point's feature-enabled frame; pointers as the
            // caller's.
            unsafe {
                let mask: [I::M; V] = std::array::from_fn(|v| I::mask(left(v)));
                let mut acc = [[I::zero(); V]; R];
                if self.resume {
                    for (r, acc_r) in acc.iter_mut().enumerate() {
                        for (v, acc_rv) in acc_r.iter_mut().enumerate() {
                            *acc_rv = I::load_full(self.partial.add(r * self.partial_rs + v * I::LANES));
                        }
                    }
                }
                for kk in 0..self.depth {
                    let b_row = self.rhs.add(kk * self.rhs_rs);
                    let b: [I::V; V] = std::array::from_fn(|v| I::load_full(b_row.add(v * I::LANES)));
                    let a_col = self.lhs.add(kk * self.lhs_cs);
                    for (r, acc_r) in acc.iter_mut().enumerate() {
                        let a = I::splat(*a_col.add(r * self.lhs_rs));
                        for (acc_rv, &b_v) in acc_r.iter_mut().zip(&b) {
                            *acc_rv = I::fma(a, b_v, *acc_rv);
                        }
                    }
                }
                if !self.finish {
                    for (r, acc_r) in acc.iter().enumerate() {
                        for (v, &sum) in acc_r.iter().enumerate() {
                            I::store_full(self.partial.add(r * self.partial_rs + v * I::LANES), sum);
                        }
                    }
                    return;
                }
                for (r, acc_r) in acc.iter().enumerate() {
                    for (v, &sum) in acc_r.iter().enumerate() {
                        let out = self.dst.add(r * self.dst_rs + v * I::LANES);
                        let value = if self.first { sum } else { I::add(I::load(out, mask[v]), sum) };
                        I::store(out, mask[v], left(v) >= I::LANES, value);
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
    /// tiles' and depth blocks' edges, for each of our kernels this CPU can run.
    #[test]
    fn matmul_kernels_are_bit_identical_to_the_gemm_crate() {
        let kernels: Vec<Kernel> = [Kernel::Avx512, Kernel::Avx2].into_iter().filter(|k| k.available()).collect();
        if kernels.is_empty() {
            eprintln!("skipped: this CPU has neither AVX-512F nor AVX2 and FMA, so only the gemm crate's kernels run");
            return;
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut shapes = Vec::new();
        for b in [2000, 10000, 37] {
            for (n_in, n_o) in
                [(14, 100), (100, 100), (113, 100), (365, 100), (100, 64), (23, 17), (256, 256), (17, 256)]
            {
                // forward z = input · Wᵀ; ∂W = δᵀ · input; δ_prev = δ · W.
                shapes.push(((b, n_o, n_in), (n_in, 1), (1, n_in)));
                shapes.push(((n_o, n_in, b), (1, n_o), (n_in, 1)));
                shapes.push(((b, n_in, n_o), (n_o, 1), (n_in, 1)));
            }
        }
        // SAC's critics and actor (2×256 ReLU) on its 256-row minibatches.
        for (n_in, n_o) in [(15, 256), (256, 256), (12, 256), (256, 6)] {
            shapes.push(((256, n_o, n_in), (n_in, 1), (1, n_in)));
            shapes.push(((n_o, n_in, 256), (1, n_o), (n_in, 1)));
            shapes.push(((256, n_in, n_o), (n_o, 1), (n_in, 1)));
        }
        for (m, n, k) in [(7, 3, 3), (6, 16, 513), (65, 65, 1025), (2, 2, 4000), (100, 33, 600), (5, 25, 9), (3, 7, 40)]
        {
            shapes.push(((m, n, k), (k, 1), (n, 1)));
        }
        // The kernel must split its sums where the crate does; at least one shape must be split
        // on this CPU (its caches size the blocks), or the test checks no split at all.
        let split = shapes.iter().filter(|((m, n, k), _, _)| ours::depth_block(*m, *n, *k) < *k).count();
        assert!(split > 0, "no shape's depth is split into blocks on this CPU's cache sizes");
        let mut checked = 0;
        for ((m, n, k), ls, rs) in shapes {
            let lhs: Vec<f32> = (0..strided_len(ls, m, k)).map(|_| rng.random_range(-1.0..1.0)).collect();
            let rhs: Vec<f32> = (0..strided_len(rs, k, n)).map(|_| rng.random_range(-1.0..1.0)).collect();
            let reference = gemm_new(Kernel::GemmCrate, (m, n, k), &lhs, ls, &rhs, rs);
            for &kernel in &kernels {
                let ours = gemm_new(kernel, (m, n, k), &lhs, ls, &rhs, rs);
                let differ = ours.iter().zip(&reference).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
                assert_eq!(
                    differ,
                    0,
                    "{}: {m}×{k}·{k}×{n} (strides {ls:?}, {rs:?}): {differ} outputs differ from the gemm crate's",
                    kernel.name()
                );
            }
            checked += 1;
        }
        assert_eq!(checked, 91);
        eprintln!("{:?}: {split} of the {checked} shapes have their depth split into blocks on this CPU", kernels);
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
