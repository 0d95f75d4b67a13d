//! Sample placement inside a pixel, and the counter-based random numbers behind it.
//!
//! Every random number is a pure function of `(seed, pixel x, pixel y, sample index,
//! dimension)` through [`hash`], so an image does not depend on thread count or tile order:
//! there is no sampler state to share or to advance.

use std::fmt;

use glam::Vec2;

/// How samples are placed inside a pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SamplerKind {
    /// Centres of a k×k grid of cells; one sample is exactly the pixel centre.
    #[default]
    Regular,
    /// Stratified: one uniformly placed sample per cell of a k×k grid; for a non-square
    /// count N, N strata per axis in Latin-hypercube style (x strata in order, y strata
    /// shuffled per pixel).
    Jittered,
    /// Independent uniform positions.
    Random,
}

/// Why a sampler can't be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SamplerError {
    /// Zero samples per pixel.
    ZeroSamples,
    /// More samples per pixel than [`MAX_SPP`].
    TooManySamples { requested: u32 },
}

impl fmt::Display for SamplerError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SamplerError::ZeroSamples => write!(f, "samples per pixel must be at least 1"),
            SamplerError::TooManySamples { requested } => write!(
                f,
                "{requested} samples per pixel is more than the limit of {MAX_SPP}"
            ),
        }
    }
}

impl std::error::Error for SamplerError {}

/// The most samples per pixel accepted (a 256×256 grid).
pub const MAX_SPP: u32 = 65_536;

/// Random-number dimensions; fixed so adding a use never shifts the others.
const DIM_X: u32 = 0;
const DIM_Y: u32 = 1;
/// The per-pixel Latin-hypercube shuffle uses its own dimension, indexed by step.
const DIM_SHUFFLE: u32 = 2;

/// A sample pattern with a fixed count per pixel and a seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sampler {
    kind: SamplerKind,
    requested: u32,
    spp: u32,
    /// Grid side for Regular and square Jittered; 0 for Latin-hypercube and Random.
    k: u32,
    seed: u64,
}

impl Sampler {
    /// A sampler taking `requested` samples per pixel.
    ///
    /// Regular needs a perfect square: other counts are rounded up to the next one (k =
    /// ⌈√N⌉), which [`Sampler::spp`] and [`Sampler::was_rounded`] report so the caller can
    /// say so. Jittered and Random take any count.
    ///
    /// # Errors
    /// [`SamplerError::ZeroSamples`], [`SamplerError::TooManySamples`].
    pub fn new(kind: SamplerKind, requested: u32, seed: u64) -> Result<Sampler, SamplerError> {
        if requested == 0 {
            return Err(SamplerError::ZeroSamples);
        }
        if requested > MAX_SPP {
            return Err(SamplerError::TooManySamples { requested });
        }
        let root = exact_sqrt(requested);
        let (spp, k) = match kind {
            SamplerKind::Regular => {
                let k = root.unwrap_or_else(|| ceil_sqrt(requested));
                (k * k, k)
            }
            SamplerKind::Jittered => (requested, root.unwrap_or(0)),
            SamplerKind::Random => (requested, 0),
        };
        Ok(Sampler {
            kind,
            requested,
            spp,
            k,
            seed,
        })
    }

    /// The placement kind.
    pub fn kind(&self) -> SamplerKind {
        self.kind
    }

    /// Samples actually taken per pixel.
    pub fn spp(&self) -> u32 {
        self.spp
    }

    /// The count asked for.
    pub fn requested(&self) -> u32 {
        self.requested
    }

    /// Whether the count was rounded up to a perfect square (Regular only).
    pub fn was_rounded(&self) -> bool {
        self.spp != self.requested
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The sample offsets of pixel `(x, y)` inside the pixel, each in [0, 1)², appended to
    /// `out` (cleared first) in sample-index order.
    pub fn pixel_samples(&self, x: u32, y: u32, out: &mut Vec<Vec2>) {
        out.clear();
        let n = self.spp;
        match self.kind {
            SamplerKind::Regular => {
                let inv = 1.0 / self.k as f32;
                for (i, j) in strata(self.k).take(n as usize) {
                    out.push(Vec2::new((i as f32 + 0.5) * inv, (j as f32 + 0.5) * inv));
                }
            }
            SamplerKind::Jittered if self.k > 0 => {
                let inv = 1.0 / self.k as f32;
                let mut from = 0;
                #[cfg(target_arch = "x86_64")]
                if n >= 8 && crate::simd::avx2() {
                    // SAFETY: the CPU has AVX2.
                    from = unsafe { lanes::jittered(self.seed, x, y, n, self.k, inv, out) };
                }
                for (s, (i, j)) in (from..n).zip(strata_from(self.k, from)) {
                    let u = self.uniform(x, y, s, DIM_X);
                    let v = self.uniform(x, y, s, DIM_Y);
                    out.push(Vec2::new(
                        stratum(i, u, inv, self.k),
                        stratum(j, v, inv, self.k),
                    ));
                }
            }
            SamplerKind::Jittered => {
                // Latin hypercube: sample s takes x stratum s and y stratum perm[s], so each
                // of the N columns and N rows holds exactly one sample.
                let inv = 1.0 / n as f32;
                let start = out.len();
                for s in 0..n {
                    out.push(Vec2::new(s as f32, s as f32));
                }
                // Fisher–Yates over the y strata, its steps drawn from the hash.
                for step in (1..n).rev() {
                    let r = hash(self.seed, x, y, step, DIM_SHUFFLE);
                    let other = (r % u64::from(step + 1)) as u32;
                    let (a, b) = (start + step as usize, start + other as usize);
                    let ya = out[a].y;
                    out[a].y = out[b].y;
                    out[b].y = ya;
                }
                for (s, p) in (0..n).zip(out.iter_mut()) {
                    let u = self.uniform(x, y, s, DIM_X);
                    let v = self.uniform(x, y, s, DIM_Y);
                    *p = Vec2::new(stratum(s, u, inv, n), stratum(p.y as u32, v, inv, n));
                }
            }
            SamplerKind::Random => {
                let mut from = 0;
                #[cfg(target_arch = "x86_64")]
                if n >= 8 && crate::simd::avx2() {
                    // SAFETY: the CPU has AVX2.
                    from = unsafe { lanes::random(self.seed, x, y, n, out) };
                }
                for s in from..n {
                    out.push(Vec2::new(
                        self.uniform(x, y, s, DIM_X),
                        self.uniform(x, y, s, DIM_Y),
                    ));
                }
            }
        }
    }

    fn uniform(&self, x: u32, y: u32, sample: u32, dim: u32) -> f32 {
        uniform(self.seed, x, y, sample, dim)
    }
}

/// The column and row `(s mod k, s div k)` of samples s = 0, 1, … on a grid `k` wide,
/// counted without a division a sample (two a sample were 3 % of a 16-spp frame).
fn strata(k: u32) -> impl Iterator<Item = (u32, u32)> {
    strata_from(k, 0)
}

/// [`strata`] from sample `start` on.
fn strata_from(k: u32, start: u32) -> impl Iterator<Item = (u32, u32)> {
    let k = k.max(1);
    (0u32..).scan((start % k, start / k), move |at, _| {
        let here = *at;
        at.0 += 1;
        if at.0 == k {
            *at = (0, at.1 + 1);
        }
        Some(here)
    })
}

/// Position `u ∈ [0,1)` inside stratum `i` of `n`, kept strictly below the stratum's upper
/// edge (float rounding of `(i + u)/n` could otherwise land on it).
fn stratum(i: u32, u: f32, inv: f32, n: u32) -> f32 {
    let p = (i as f32 + u) * inv;
    let upper = (i + 1) as f32 * inv;
    if p < upper || i + 1 == n {
        p.min(ONE_MINUS_ULP)
    } else {
        next_below(upper)
    }
}

/// The largest f32 below 1.
const ONE_MINUS_ULP: f32 = 1.0 - f32::EPSILON / 2.0;

/// The next float towards zero of a positive finite value (std's `next_down` needs a newer
/// toolchain than the workspace's rust-version).
fn next_below(x: f32) -> f32 {
    if x > 0.0 {
        f32::from_bits(x.to_bits() - 1)
    } else {
        x
    }
}

fn exact_sqrt(n: u32) -> Option<u32> {
    let k = ceil_sqrt(n);
    (k * k == n).then_some(k)
}

/// ⌈√n⌉ for n ≤ [`MAX_SPP`], by integer correction of the float root.
fn ceil_sqrt(n: u32) -> u32 {
    let mut k = (n as f64).sqrt() as u32;
    while k * k < n {
        k += 1;
    }
    while k > 0 && (k - 1) * (k - 1) >= n {
        k -= 1;
    }
    k
}

/// The 64-bit finaliser of SplitMix64 (Steele, Lea, Flood 2014): a bijection with full
/// avalanche, so consecutive inputs give unrelated outputs.
const fn mix64(mut z: u64) -> u64 {
    z ^= z >> 30;
    z = z.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z ^= z >> 27;
    z = z.wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The golden-ratio increment of SplitMix64; added before each mix so that a zero state
/// (a fixed point of [`mix64`]) can't propagate.
const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// A 64-bit hash of `(seed, x, y, sample, dim)`: three chained finaliser rounds, each
/// absorbing 64 bits of input.
pub fn hash(seed: u64, x: u32, y: u32, sample: u32, dim: u32) -> u64 {
    mix64(pixel_key(seed, x, y) ^ ((u64::from(sample) << 32) | u64::from(dim)))
}

/// The part of [`hash`] that depends on the seed and the pixel only: the first two rounds,
/// with the third round's increment added.
fn pixel_key(seed: u64, x: u32, y: u32) -> u64 {
    let h = mix64(seed.wrapping_add(GOLDEN));
    mix64(h.wrapping_add(GOLDEN) ^ ((u64::from(x) << 32) | u64::from(y))).wrapping_add(GOLDEN)
}

/// Square jittered grids' and random samples eight at a time with AVX2: the hash rounds on four
/// 64-bit lanes (AVX2 multiplies 32-bit halves, so each 64-bit product is put together from
/// three of them, exact modulo 2⁶⁴ as `wrapping_mul`), the strata on eight f32 lanes with
/// the scalar code's operations in its order. The same samples bit for bit.
#[cfg(target_arch = "x86_64")]
mod lanes {
    use super::{pixel_key, DIM_X, DIM_Y, ONE_MINUS_ULP};
    use glam::Vec2;
    use std::arch::x86_64::*;

    /// Appends the first `n` rounded down to a multiple of eight of pixel `(x, y)`'s samples
    /// of a grid `k` wide (`inv` = 1/k) to `out`, as `pixel_samples` makes them; returns
    /// how many.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn jittered(
        seed: u64,
        x: u32,
        y: u32,
        n: u32,
        k: u32,
        inv: f32,
        out: &mut Vec<Vec2>,
    ) -> u32 {
        let key = _mm256_set1_epi64x(pixel_key(seed, x, y) as i64);
        let groups = n / 8;
        out.reserve(8 * groups as usize);
        for g in 0..groups {
            let s0 = 8 * g;
            let u = uniforms(key, s0, DIM_X);
            let v = uniforms(key, s0, DIM_Y);
            // Column and row of each sample: s div k by one division (exact: s < 2^16 and
            // k ≤ 256 keep the quotient's rounding far from the next integer), s mod k
            // from it; all small integers, exact in f32.
            let fs = _mm256_cvtepi32_ps(_mm256_add_epi32(
                _mm256_set1_epi32(s0 as i32),
                _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
            ));
            let fk = _mm256_set1_ps(k as f32);
            let row = _mm256_floor_ps(_mm256_div_ps(fs, fk));
            let col = _mm256_sub_ps(fs, _mm256_mul_ps(row, fk));
            push_pairs(stratum(col, u, inv, fk), stratum(row, v, inv, fk), out);
        }
        8 * groups
    }

    /// As [`jittered`] for independent uniform positions (`SamplerKind::Random`).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn random(seed: u64, x: u32, y: u32, n: u32, out: &mut Vec<Vec2>) -> u32 {
        let key = _mm256_set1_epi64x(pixel_key(seed, x, y) as i64);
        let groups = n / 8;
        out.reserve(8 * groups as usize);
        for g in 0..groups {
            push_pairs(
                uniforms(key, 8 * g, DIM_X),
                uniforms(key, 8 * g, DIM_Y),
                out,
            );
        }
        8 * groups
    }

    /// Appends eight samples, their x and y in lanes, to `out` in lane order.
    #[inline(always)]
    unsafe fn push_pairs(px: __m256, py: __m256, out: &mut Vec<Vec2>) {
        let lo = _mm256_unpacklo_ps(px, py);
        let hi = _mm256_unpackhi_ps(px, py);
        let mut pairs = [0.0f32; 16];
        // SAFETY: each store writes 32 bytes inside `pairs`.
        _mm256_storeu_ps(pairs.as_mut_ptr(), _mm256_permute2f128_ps::<0x20>(lo, hi));
        _mm256_storeu_ps(
            pairs.as_mut_ptr().add(8),
            _mm256_permute2f128_ps::<0x31>(lo, hi),
        );
        for p in pairs.chunks_exact(2) {
            out.push(Vec2::new(p[0], p[1]));
        }
    }

    /// `stratum` of eight lanes: cell index `i` (as f32), position `u` in it, `inv` = 1/k.
    #[inline(always)]
    pub(super) unsafe fn stratum(i: __m256, u: __m256, inv: f32, fk: __m256) -> __m256 {
        let inv = _mm256_set1_ps(inv);
        let next = _mm256_add_ps(i, _mm256_set1_ps(1.0));
        let p = _mm256_mul_ps(_mm256_add_ps(i, u), inv);
        let upper = _mm256_mul_ps(next, inv);
        let keep = _mm256_or_ps(
            _mm256_cmp_ps::<_CMP_LT_OQ>(p, upper),
            _mm256_cmp_ps::<_CMP_EQ_OQ>(next, fk),
        );
        let clamped = _mm256_min_ps(p, _mm256_set1_ps(ONE_MINUS_ULP));
        // The float just below `upper` (positive: at least 1/k).
        let below = _mm256_castsi256_ps(_mm256_sub_epi32(
            _mm256_castps_si256(upper),
            _mm256_set1_epi32(1),
        ));
        _mm256_blendv_ps(below, clamped, keep)
    }

    /// `uniform` of samples `s0..s0 + 8` in dimension `dim`, pixel key `key`, as f32 lanes.
    #[inline(always)]
    unsafe fn uniforms(key: __m256i, s0: u32, dim: u32) -> __m256 {
        let first = ((u64::from(s0) << 32) | u64::from(dim)) as i64;
        let step = 1i64 << 32;
        let a = _mm256_add_epi64(
            _mm256_set1_epi64x(first),
            _mm256_setr_epi64x(0, step, 2 * step, 3 * step),
        );
        let b = _mm256_add_epi64(a, _mm256_set1_epi64x(4 * step));
        let ha = _mm256_srli_epi64::<40>(mix64(_mm256_xor_si256(key, a)));
        let hb = _mm256_srli_epi64::<40>(mix64(_mm256_xor_si256(key, b)));
        // The eight 24-bit values (each in its lane's low half) into eight 32-bit lanes.
        let pick = _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7);
        let ha = _mm256_permutevar8x32_epi32(ha, pick);
        let hb = _mm256_permutevar8x32_epi32(hb, pick);
        let h = _mm256_permute2x128_si256::<0x20>(ha, hb);
        _mm256_mul_ps(
            _mm256_cvtepi32_ps(h),
            _mm256_set1_ps(1.0 / (1u32 << 24) as f32),
        )
    }

    /// `super::mix64` on four lanes.
    #[inline(always)]
    unsafe fn mix64(z: __m256i) -> __m256i {
        let z = _mm256_xor_si256(z, _mm256_srli_epi64::<30>(z));
        let z = mul(z, 0xbf58_476d_1ce4_e5b9);
        let z = _mm256_xor_si256(z, _mm256_srli_epi64::<27>(z));
        let z = mul(z, 0x94d0_49bb_1331_11eb);
        _mm256_xor_si256(z, _mm256_srli_epi64::<31>(z))
    }

    /// `z.wrapping_mul(c)` on four lanes: lo·lo + ((hi·lo + lo·hi) << 32) modulo 2⁶⁴.
    #[inline(always)]
    unsafe fn mul(z: __m256i, c: u64) -> __m256i {
        let c_lo = _mm256_set1_epi64x((c & 0xffff_ffff) as i64);
        let c_hi = _mm256_set1_epi64x((c >> 32) as i64);
        let lo = _mm256_mul_epu32(z, c_lo);
        let cross = _mm256_add_epi64(
            _mm256_mul_epu32(_mm256_srli_epi64::<32>(z), c_lo),
            _mm256_mul_epu32(z, c_hi),
        );
        _mm256_add_epi64(lo, _mm256_slli_epi64::<32>(cross))
    }
}

/// A uniform number in [0, 1) from [`hash`]: its top 24 bits, so every value is an exact
/// multiple of 2⁻²⁴ and never rounds up to 1.
pub fn uniform(seed: u64, x: u32, y: u32, sample: u32, dim: u32) -> f32 {
    (hash(seed, x, y, sample, dim) >> 40) as f32 * (1.0 / (1u32 << 24) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pixel's samples as bit patterns, for comparisons that tell −0 from +0.
    fn sample_bits(s: &Sampler, x: u32, y: u32) -> Vec<[u32; 2]> {
        samples(s, x, y)
            .iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits()])
            .collect()
    }

    fn samples(s: &Sampler, x: u32, y: u32) -> Vec<Vec2> {
        let mut v = Vec::new();
        s.pixel_samples(x, y, &mut v);
        v
    }

    #[test]
    fn jittered_grids_in_lanes_are_the_scalar_samples() {
        // On a CPU with AVX2 `pixel_samples` places square grids' samples eight at a time
        // (the rest one by one); each must be the scalar formula's, bit for bit: grids
        // whose counts are and are not multiples of eight, seeds with high bits set.
        for k in [3u32, 4, 5, 7, 8, 11, 16, 33] {
            for seed in [0u64, 7, u64::MAX - 12, 0x8000_0000_0000_0001] {
                let s = Sampler::new(SamplerKind::Jittered, k * k, seed).unwrap();
                for (x, y) in [(0, 0), (1, 0), (4095, 17), (u32::MAX, 3)] {
                    let inv = 1.0 / k as f32;
                    let want: Vec<[u32; 2]> = (0..k * k)
                        .map(|i| {
                            let u = uniform(seed, x, y, i, DIM_X);
                            let v = uniform(seed, x, y, i, DIM_Y);
                            [
                                stratum(i % k, u, inv, k).to_bits(),
                                stratum(i / k, v, inv, k).to_bits(),
                            ]
                        })
                        .collect();
                    let got = sample_bits(&s, x, y);
                    assert_eq!(got, want, "k {k} seed {seed} pixel ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn random_samples_in_lanes_are_the_scalar_samples() {
        for n in [1u32, 7, 8, 9, 16, 31, 64] {
            for seed in [0u64, u64::MAX - 3] {
                let s = Sampler::new(SamplerKind::Random, n, seed).unwrap();
                for (x, y) in [(0, 0), (9, 4000), (u32::MAX, 1)] {
                    let want: Vec<[u32; 2]> = (0..n)
                        .map(|i| {
                            [
                                uniform(seed, x, y, i, DIM_X).to_bits(),
                                uniform(seed, x, y, i, DIM_Y).to_bits(),
                            ]
                        })
                        .collect();
                    let got = sample_bits(&s, x, y);
                    assert_eq!(got, want, "n {n} seed {seed} pixel ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn lane_strata_keep_below_the_upper_edge_as_the_scalar_ones() {
        // u just below 1 makes (i + u)/k round onto the cell's upper edge: the lanes must
        // step below it (or clamp in the last cell) exactly as `stratum` does.
        #[cfg(target_arch = "x86_64")]
        if crate::simd::avx2() {
            use std::arch::x86_64::*;
            let top = 1.0 - f32::EPSILON / 2.0;
            for k in [2u32, 3, 5, 6, 7, 9, 10, 100, 256] {
                let inv = 1.0 / k as f32;
                for u in [0.0, 0.5, top, 1.0 - f32::EPSILON] {
                    for i0 in (0..k).step_by(8) {
                        let cells: Vec<u32> = (i0..i0 + 8).map(|i| i.min(k - 1)).collect();
                        let want: Vec<u32> = cells
                            .iter()
                            .map(|&i| stratum(i, u, inv, k).to_bits())
                            .collect();
                        let mut got = [0.0f32; 8];
                        // SAFETY: the CPU has AVX2; the store writes the 32 bytes of `got`.
                        unsafe {
                            let f: Vec<f32> = cells.iter().map(|&i| i as f32).collect();
                            let r = lanes::stratum(
                                _mm256_loadu_ps(f.as_ptr()),
                                _mm256_set1_ps(u),
                                inv,
                                _mm256_set1_ps(k as f32),
                            );
                            _mm256_storeu_ps(got.as_mut_ptr(), r);
                        }
                        let got: Vec<u32> = got.iter().map(|v| v.to_bits()).collect();
                        assert_eq!(got, want, "k {k} u {u} cells {cells:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn regular_one_sample_is_the_pixel_centre() {
        let s = Sampler::new(SamplerKind::Regular, 1, 7).unwrap();
        assert_eq!(samples(&s, 3, 9), vec![Vec2::new(0.5, 0.5)]);
    }

    #[test]
    fn regular_grid_centres_and_rounding() {
        // spp 4: k = 2, cell centres 0.25 and 0.75.
        let s = Sampler::new(SamplerKind::Regular, 4, 0).unwrap();
        assert_eq!(
            samples(&s, 0, 0),
            vec![
                Vec2::new(0.25, 0.25),
                Vec2::new(0.75, 0.25),
                Vec2::new(0.25, 0.75),
                Vec2::new(0.75, 0.75)
            ]
        );
        assert!(!s.was_rounded());
        // spp 5 → k = 3, 9 samples, reported as rounded.
        let s = Sampler::new(SamplerKind::Regular, 5, 0).unwrap();
        assert_eq!((s.spp(), s.requested(), s.was_rounded()), (9, 5, true));
        assert_eq!(samples(&s, 0, 0)[4], Vec2::new(0.5, 0.5));
        assert_eq!(Sampler::new(SamplerKind::Regular, 17, 0).unwrap().spp(), 25);
        assert_eq!(
            Sampler::new(SamplerKind::Jittered, 0, 0),
            Err(SamplerError::ZeroSamples)
        );
        assert!(Sampler::new(SamplerKind::Random, MAX_SPP + 1, 0).is_err());
    }

    #[test]
    fn ceil_sqrt_is_exact() {
        for n in 1..=2000u32 {
            let k = ceil_sqrt(n);
            assert!(k * k >= n && (k - 1) * (k - 1) < n, "n = {n}, k = {k}");
        }
        assert_eq!(ceil_sqrt(MAX_SPP), 256);
    }

    #[test]
    fn jittered_samples_stay_in_their_strata() {
        // spp 16, k = 4: sample s = j·4 + i lies in [i/4, (i+1)/4) × [j/4, (j+1)/4).
        let s = Sampler::new(SamplerKind::Jittered, 16, 42).unwrap();
        for (px, py) in [(0, 0), (5, 3), (1000, 77)] {
            let v = samples(&s, px, py);
            assert_eq!(v.len(), 16);
            for (idx, p) in v.iter().enumerate() {
                let (i, j) = ((idx % 4) as f32, (idx / 4) as f32);
                assert!(p.x >= i / 4.0 && p.x < (i + 1.0) / 4.0, "{idx}: {p}");
                assert!(p.y >= j / 4.0 && p.y < (j + 1.0) / 4.0, "{idx}: {p}");
            }
        }
        // Not merely the cell centres.
        let v = samples(&s, 0, 0);
        assert!(v.iter().any(|p| (p.x * 8.0).fract() != 0.0));
    }

    #[test]
    fn latin_hypercube_for_non_square_counts() {
        // spp 6: each of the 6 columns and each of the 6 rows holds exactly one sample.
        let s = Sampler::new(SamplerKind::Jittered, 6, 1).unwrap();
        assert_eq!(s.spp(), 6);
        for (px, py) in [(0, 0), (2, 9), (31, 4)] {
            let v = samples(&s, px, py);
            let mut cols: Vec<u32> = v.iter().map(|p| (p.x * 6.0) as u32).collect();
            let mut rows: Vec<u32> = v.iter().map(|p| (p.y * 6.0) as u32).collect();
            cols.sort_unstable();
            rows.sort_unstable();
            assert_eq!(cols, vec![0, 1, 2, 3, 4, 5]);
            assert_eq!(rows, vec![0, 1, 2, 3, 4, 5]);
        }
        // The shuffle differs between pixels (else x and y would be correlated everywhere).
        let rows = |x| -> Vec<u32> {
            samples(&s, x, 0)
                .iter()
                .map(|p| (p.y * 6.0) as u32)
                .collect()
        };
        assert!((0..8).any(|x| rows(x) != rows(0)));
    }

    #[test]
    fn samples_are_pure_functions_of_their_inputs() {
        for kind in [SamplerKind::Jittered, SamplerKind::Random] {
            let a = Sampler::new(kind, 8, 123).unwrap();
            let b = Sampler::new(kind, 8, 123).unwrap();
            let c = Sampler::new(kind, 8, 124).unwrap();
            // Order of evaluation doesn't matter: compute pixels in opposite orders.
            let fwd: Vec<_> = (0..20).map(|x| samples(&a, x, 3)).collect();
            let mut rev: Vec<_> = (0..20).rev().map(|x| samples(&b, x, 3)).collect();
            rev.reverse();
            assert_eq!(fwd, rev);
            assert_ne!(samples(&a, 0, 0), samples(&c, 0, 0), "seed must matter");
            assert_ne!(samples(&a, 0, 0), samples(&a, 1, 0), "pixel must matter");
            for v in &fwd {
                assert!(v
                    .iter()
                    .all(|p| p.cmpge(Vec2::ZERO).all() && p.cmplt(Vec2::ONE).all()));
            }
        }
    }

    #[test]
    fn uniform_is_roughly_uniform_and_below_one() {
        // 4096 draws into 16 bins: expected 256 each; a ±30% band fails only a broken hash.
        let mut bins = [0u32; 16];
        for i in 0..4096u32 {
            let u = uniform(9, i % 64, i / 64, 0, 0);
            assert!((0.0..1.0).contains(&u));
            bins[(u * 16.0) as usize] += 1;
        }
        assert!(bins.iter().all(|&b| (180..=332).contains(&b)), "{bins:?}");
        // Neighbouring dimensions are unrelated.
        assert_ne!(hash(0, 0, 0, 0, 0), hash(0, 0, 0, 0, 1));
        assert_ne!(hash(0, 0, 0, 0, 0), 0);
        // Every frame's sample positions come from these numbers: a value pinned (worked out
        // apart from this code) keeps the definition from drifting.
        assert_eq!(hash(7, 3, 9, 15, 1), 0xe762_a9b1_adbc_ad54);
    }

    #[test]
    fn stratum_never_reaches_the_upper_edge() {
        let almost = 1.0 - 1.0 / (1u32 << 24) as f32;
        for n in [3u32, 6, 7, 255] {
            let inv = 1.0 / n as f32;
            for i in 0..n {
                let p = stratum(i, almost, inv, n);
                assert!(p < (i + 1) as f32 * inv || (i + 1 == n && p < 1.0));
                assert!(p >= i as f32 * inv);
            }
        }
    }
}
