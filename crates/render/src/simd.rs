//! Four f32 lanes for the 4-wide BVH and the 4-triangle leaf test: SSE on x86_64 (part of
//! the base instruction set, so no runtime detection), plain arrays elsewhere. Only the
//! operations the traversal needs, with the NaN rules it relies on spelled out.

#[cfg(target_arch = "x86_64")]
mod imp {
    // Since Rust 1.87 these intrinsics are safe where SSE is enabled (always on x86_64);
    // the `unsafe` blocks keep the crate building with older compilers (rust-version).
    #![allow(unused_unsafe)]
    use std::arch::x86_64::*;
    use std::ops::{Add, BitAnd, BitOr, Div, Mul, Sub};

    /// Four f32 lanes.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct F4(__m128);

    /// A per-lane mask produced by comparisons.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct M4(__m128);

    impl F4 {
        #[inline(always)]
        pub fn splat(x: f32) -> F4 {
            F4(unsafe { _mm_set1_ps(x) })
        }
        #[inline(always)]
        pub fn load(a: &[f32; 4]) -> F4 {
            // SAFETY: `a` is 16 readable bytes; the unaligned load has no other requirement.
            F4(unsafe { _mm_loadu_ps(a.as_ptr()) })
        }
        #[inline(always)]
        pub fn to_array(self) -> [f32; 4] {
            let mut a = [0.0f32; 4];
            // SAFETY: `a` is 16 writable bytes.
            unsafe { _mm_storeu_ps(a.as_mut_ptr(), self.0) };
            a
        }
        /// `max(self, acc)` per lane, `acc` where `self` is NaN (maxps returns its second
        /// operand when either is NaN).
        #[inline(always)]
        pub fn max_keep(self, acc: F4) -> F4 {
            F4(unsafe { _mm_max_ps(self.0, acc.0) })
        }
        /// `min(self, acc)` per lane, `acc` where `self` is NaN.
        #[inline(always)]
        pub fn min_keep(self, acc: F4) -> F4 {
            F4(unsafe { _mm_min_ps(self.0, acc.0) })
        }
        #[inline(always)]
        pub fn le(self, o: F4) -> M4 {
            M4(unsafe { _mm_cmple_ps(self.0, o.0) })
        }
        #[inline(always)]
        pub fn lt(self, o: F4) -> M4 {
            M4(unsafe { _mm_cmplt_ps(self.0, o.0) })
        }
        #[inline(always)]
        pub fn gt(self, o: F4) -> M4 {
            M4(unsafe { _mm_cmpgt_ps(self.0, o.0) })
        }
        #[inline(always)]
        pub fn eq(self, o: F4) -> M4 {
            M4(unsafe { _mm_cmpeq_ps(self.0, o.0) })
        }
        #[inline(always)]
        pub fn ne(self, o: F4) -> M4 {
            M4(unsafe { _mm_cmpneq_ps(self.0, o.0) })
        }
    }

    impl M4 {
        /// Lane i set ⇔ bit i set.
        #[inline(always)]
        pub fn bits(self) -> u32 {
            (unsafe { _mm_movemask_ps(self.0) }) as u32
        }
        /// `self & !o`.
        #[inline(always)]
        pub fn and_not(self, o: M4) -> M4 {
            M4(unsafe { _mm_andnot_ps(o.0, self.0) })
        }
    }

    impl BitAnd for M4 {
        type Output = M4;
        #[inline(always)]
        fn bitand(self, o: M4) -> M4 {
            M4(unsafe { _mm_and_ps(self.0, o.0) })
        }
    }

    impl BitOr for M4 {
        type Output = M4;
        #[inline(always)]
        fn bitor(self, o: M4) -> M4 {
            M4(unsafe { _mm_or_ps(self.0, o.0) })
        }
    }

    macro_rules! op {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for F4 {
                type Output = F4;
                #[inline(always)]
                fn $f(self, o: F4) -> F4 {
                    F4(unsafe { $intr(self.0, o.0) })
                }
            }
        };
    }
    op!(Add, add, _mm_add_ps);
    op!(Sub, sub, _mm_sub_ps);
    op!(Mul, mul, _mm_mul_ps);
    op!(Div, div, _mm_div_ps);
}

#[cfg(not(target_arch = "x86_64"))]
mod imp {
    use std::ops::{Add, BitAnd, BitOr, Div, Mul, Sub};

    /// Four f32 lanes.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct F4([f32; 4]);

    /// A per-lane mask produced by comparisons.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct M4([bool; 4]);

    fn map(a: [f32; 4], b: [f32; 4], f: impl Fn(f32, f32) -> f32) -> F4 {
        F4(std::array::from_fn(|i| f(a[i], b[i])))
    }
    fn cmp(a: [f32; 4], b: [f32; 4], f: impl Fn(f32, f32) -> bool) -> M4 {
        M4(std::array::from_fn(|i| f(a[i], b[i])))
    }

    impl F4 {
        #[inline(always)]
        pub fn splat(x: f32) -> F4 {
            F4([x; 4])
        }
        #[inline(always)]
        pub fn load(a: &[f32; 4]) -> F4 {
            F4(*a)
        }
        #[inline(always)]
        pub fn to_array(self) -> [f32; 4] {
            self.0
        }
        /// `max(self, acc)` per lane, `acc` where `self` is NaN.
        #[inline(always)]
        pub fn max_keep(self, acc: F4) -> F4 {
            map(self.0, acc.0, |x, a| if x > a { x } else { a })
        }
        /// `min(self, acc)` per lane, `acc` where `self` is NaN.
        #[inline(always)]
        pub fn min_keep(self, acc: F4) -> F4 {
            map(self.0, acc.0, |x, a| if x < a { x } else { a })
        }
        #[inline(always)]
        pub fn le(self, o: F4) -> M4 {
            cmp(self.0, o.0, |a, b| a <= b)
        }
        #[inline(always)]
        pub fn lt(self, o: F4) -> M4 {
            cmp(self.0, o.0, |a, b| a < b)
        }
        #[inline(always)]
        pub fn gt(self, o: F4) -> M4 {
            cmp(self.0, o.0, |a, b| a > b)
        }
        #[inline(always)]
        pub fn eq(self, o: F4) -> M4 {
            cmp(self.0, o.0, |a, b| a == b)
        }
        #[inline(always)]
        pub fn ne(self, o: F4) -> M4 {
            cmp(self.0, o.0, |a, b| a != b)
        }
    }

    impl M4 {
        /// Lane i set ⇔ bit i set.
        #[inline(always)]
        pub fn bits(self) -> u32 {
            (0..4).map(|i| (self.0[i] as u32) << i).sum()
        }
        /// `self & !o`.
        #[inline(always)]
        pub fn and_not(self, o: M4) -> M4 {
            M4(std::array::from_fn(|i| self.0[i] && !o.0[i]))
        }
    }

    impl BitAnd for M4 {
        type Output = M4;
        #[inline(always)]
        fn bitand(self, o: M4) -> M4 {
            M4(std::array::from_fn(|i| self.0[i] && o.0[i]))
        }
    }

    impl BitOr for M4 {
        type Output = M4;
        #[inline(always)]
        fn bitor(self, o: M4) -> M4 {
            M4(std::array::from_fn(|i| self.0[i] || o.0[i]))
        }
    }

    macro_rules! op {
        ($tr:ident, $f:ident, $o:tt) => {
            impl $tr for F4 {
                type Output = F4;
                #[inline(always)]
                fn $f(self, o: F4) -> F4 {
                    map(self.0, o.0, |a, b| a $o b)
                }
            }
        };
    }
    op!(Add, add, +);
    op!(Sub, sub, -);
    op!(Mul, mul, *);
    op!(Div, div, /);
}

pub(crate) use imp::F4;

/// Truncates the x, y, z lanes (which must lie in `0..2³¹`) to integers: one cvttps2dq on
/// x86_64 instead of three saturating scalar conversions (the SAH builder's binning).
#[inline(always)]
pub(crate) fn trunc3(v: glam::Vec3A) -> [u32; 3] {
    #[cfg(target_arch = "x86_64")]
    #[allow(unused_unsafe)]
    {
        use std::arch::x86_64::{__m128, _mm_cvttps_epi32, _mm_storeu_si128};
        let mut out = [0i32; 4];
        // SAFETY: SSE2 is part of x86_64; the store writes exactly the 16 bytes of `out`.
        unsafe {
            let i = _mm_cvttps_epi32(__m128::from(v));
            _mm_storeu_si128(out.as_mut_ptr().cast(), i);
        }
        [out[0] as u32, out[1] as u32, out[2] as u32]
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        [v.x as u32, v.y as u32, v.z as u32]
    }
}

/// Whether the CPU runs the wide kernels (AVX: 256-bit registers), detected at run time; the
/// one place that decides it. Without AVX the 128-bit paths run.
#[cfg(target_arch = "x86_64")]
pub(crate) fn wide_simd() -> bool {
    std::is_x86_feature_detected!("avx")
}

/// Whether the CPU has AVX2 (256-bit integer operations), detected at run time: the
/// samplers' hash uses it.
#[cfg(target_arch = "x86_64")]
pub(crate) fn avx2() -> bool {
    std::is_x86_feature_detected!("avx2")
}

/// Eight f32 lanes with AVX, for the 8-wide node test. Only to be executed after
/// [`wide_simd`]: the methods are inlined into code compiled with
/// `#[target_feature(enable = "avx")]`, and executing them without AVX would fault.
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx {
    #![allow(unused_unsafe)]
    use std::arch::x86_64::*;

    #[derive(Clone, Copy, Debug)]
    pub(crate) struct F8(__m256);

    // SAFETY (all methods): AVX is available whenever these run (see the module docs); the
    // loads and stores touch exactly the 32 bytes of their argument.
    impl F8 {
        #[inline(always)]
        pub fn splat(x: f32) -> F8 {
            F8(unsafe { _mm256_set1_ps(x) })
        }
        #[inline(always)]
        pub fn load(a: &[[f32; 4]; 2]) -> F8 {
            F8(unsafe { _mm256_loadu_ps(a.as_ptr() as *const f32) })
        }
        #[inline(always)]
        pub fn to_array(self) -> [f32; 8] {
            let mut a = [0.0f32; 8];
            unsafe { _mm256_storeu_ps(a.as_mut_ptr(), self.0) };
            a
        }
        #[inline(always)]
        pub fn sub(self, o: F8) -> F8 {
            F8(unsafe { _mm256_sub_ps(self.0, o.0) })
        }
        #[inline(always)]
        pub fn mul(self, o: F8) -> F8 {
            F8(unsafe { _mm256_mul_ps(self.0, o.0) })
        }
        /// As `F4::max_keep`: vmaxps returns its second operand when either is NaN.
        #[inline(always)]
        pub fn max_keep(self, acc: F8) -> F8 {
            F8(unsafe { _mm256_max_ps(self.0, acc.0) })
        }
        /// As `F4::min_keep`.
        #[inline(always)]
        pub fn min_keep(self, acc: F8) -> F8 {
            F8(unsafe { _mm256_min_ps(self.0, acc.0) })
        }
        /// Bit i set where lane i of `self ≤ o` (ordered, so false for NaN).
        #[inline(always)]
        pub fn le_bits(self, o: F8) -> u32 {
            (unsafe { _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(self.0, o.0)) }) as u32
        }
        /// Eight lanes from an array (lane i = `a[i]`).
        #[inline(always)]
        pub fn from_array(a: &[f32; 8]) -> F8 {
            F8(unsafe { _mm256_loadu_ps(a.as_ptr()) })
        }
        #[inline(always)]
        pub fn add(self, o: F8) -> F8 {
            F8(unsafe { _mm256_add_ps(self.0, o.0) })
        }
        /// Correctly rounded IEEE division, lane by lane (vdivps, not a reciprocal estimate).
        #[inline(always)]
        pub fn div(self, o: F8) -> F8 {
            F8(unsafe { _mm256_div_ps(self.0, o.0) })
        }
        /// Eight consecutive rays' origins and directions, one register per coordinate
        /// (`[ox, oy, oz]`, `[dx, dy, dz]`): the rays' floats moved into lanes by loads and
        /// shuffles only, so every lane holds the value stored. Element-wise copies into
        /// arrays read back as vectors would stall on store forwarding instead.
        #[inline(always)]
        pub fn transpose_rays(rays: &[crate::ray::Ray; 8]) -> ([F8; 3], [F8; 3]) {
            // `Ray` is `repr(C)`: six f32s each, origin then direction, so ray k's floats
            // are 6k..6k + 6 of the array.
            let p = rays.as_ptr().cast::<f32>();
            // SAFETY: every load reads floats 6k..6k + 4 or 6k + 4..6k + 6 of ray k < 8,
            // inside the array `p` points to; unaligned loads have no other requirement.
            let half = |g: usize| unsafe {
                let a = |k: usize| _mm_loadu_ps(p.add(6 * (4 * g + k)));
                let b =
                    |k: usize| _mm_castsi128_ps(_mm_loadl_epi64(p.add(6 * (4 * g + k) + 4).cast()));
                // Four rays at a time: a 4×4 transpose of (ox, oy, oz, dx), and the pairs
                // (dy, dz) interleaved.
                let (a0, a1, a2, a3) = (a(0), a(1), a(2), a(3));
                let (t0, t1) = (_mm_unpacklo_ps(a0, a1), _mm_unpacklo_ps(a2, a3));
                let (t2, t3) = (_mm_unpackhi_ps(a0, a1), _mm_unpackhi_ps(a2, a3));
                let (u0, u1) = (_mm_unpacklo_ps(b(0), b(1)), _mm_unpacklo_ps(b(2), b(3)));
                [
                    _mm_movelh_ps(t0, t1),
                    _mm_movehl_ps(t1, t0),
                    _mm_movelh_ps(t2, t3),
                    _mm_movehl_ps(t3, t2),
                    _mm_movelh_ps(u0, u1),
                    _mm_movehl_ps(u1, u0),
                ]
            };
            let (lo, hi) = (half(0), half(1));
            let lanes = |i: usize| F8(unsafe { _mm256_set_m128(hi[i], lo[i]) });
            (
                [lanes(0), lanes(1), lanes(2)],
                [lanes(3), lanes(4), lanes(5)],
            )
        }
        /// Correctly rounded IEEE square root, lane by lane (vsqrtps, as `f32::sqrt`).
        #[inline(always)]
        pub fn sqrt(self) -> F8 {
            F8(unsafe { _mm256_sqrt_ps(self.0) })
        }
        #[inline(always)]
        pub fn lt(self, o: F8) -> M8 {
            M8(unsafe { _mm256_cmp_ps::<_CMP_LT_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        pub fn le(self, o: F8) -> M8 {
            M8(unsafe { _mm256_cmp_ps::<_CMP_LE_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        pub fn gt(self, o: F8) -> M8 {
            M8(unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        pub fn eq(self, o: F8) -> M8 {
            M8(unsafe { _mm256_cmp_ps::<_CMP_EQ_OQ>(self.0, o.0) })
        }
        /// Unordered not-equal, as the scalar `!=` (true where either lane is NaN).
        #[inline(always)]
        pub fn ne(self, o: F8) -> M8 {
            M8(unsafe { _mm256_cmp_ps::<_CMP_NEQ_UQ>(self.0, o.0) })
        }
        /// |self| per lane (the sign bit cleared, as `f32::abs`).
        #[inline(always)]
        pub fn abs(self) -> F8 {
            F8(unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), self.0) })
        }
        /// The lanes whose sign bit is set (−0 and negative NaNs included), as a mask.
        #[inline(always)]
        pub fn sign_mask(self) -> M8 {
            M8(self.0)
        }
        /// `o` where `m` is set, else `self`: a bit-exact selection, no arithmetic.
        #[inline(always)]
        pub fn select(self, o: F8, m: M8) -> F8 {
            F8(unsafe { _mm256_blendv_ps(self.0, o.0, m.0) })
        }
        /// The smallest lane (no NaN lanes expected: vminps order decides then).
        #[inline(always)]
        pub fn hmin(self) -> f32 {
            unsafe {
                let m = _mm_min_ps(
                    _mm256_castps256_ps128(self.0),
                    _mm256_extractf128_ps::<1>(self.0),
                );
                let m = _mm_min_ps(m, _mm_movehl_ps(m, m));
                _mm_cvtss_f32(_mm_min_ss(m, _mm_shuffle_ps::<1>(m, m)))
            }
        }
        /// The largest lane, as [`F8::hmin`].
        #[inline(always)]
        pub fn hmax(self) -> f32 {
            unsafe {
                let m = _mm_max_ps(
                    _mm256_castps256_ps128(self.0),
                    _mm256_extractf128_ps::<1>(self.0),
                );
                let m = _mm_max_ps(m, _mm_movehl_ps(m, m));
                _mm_cvtss_f32(_mm_max_ss(m, _mm_shuffle_ps::<1>(m, m)))
            }
        }
        /// Lanes that are NaN.
        #[inline(always)]
        pub fn is_nan(self) -> M8 {
            M8(unsafe { _mm256_cmp_ps::<_CMP_UNORD_Q>(self.0, self.0) })
        }
        /// Every lane's sign flipped (as the scalar `-x`).
        #[inline(always)]
        pub fn neg(self) -> F8 {
            F8(unsafe { _mm256_xor_ps(self.0, _mm256_set1_ps(-0.0)) })
        }
        /// The sign flipped where `m` is set (as the scalar `-x`: NaNs and zeros included).
        #[inline(always)]
        pub fn neg_where(self, m: M8) -> F8 {
            F8(unsafe { _mm256_xor_ps(self.0, _mm256_and_ps(m.0, _mm256_set1_ps(-0.0))) })
        }
        /// Lane by lane, `f32::next_up` where `off > 0`, `f32::next_down` where `off < 0`,
        /// and the lane unchanged elsewhere (zero or NaN `off`): the last step of
        /// `Interaction::offset_origin`, bit for bit, infinities, zeros and NaNs included.
        #[inline(always)]
        pub fn next_away(self, off: F8) -> F8 {
            let zero = F8::splat(0.0);
            let up = off.gt(zero);
            let down = off.lt(zero);
            // Keep: no step, a NaN, or the infinity the step points to.
            let keep = up
                .or(down)
                .not()
                .or(self.is_nan())
                .or(up.and(self.eq(F8::splat(f32::INFINITY))))
                .or(down.and(self.eq(F8::splat(f32::NEG_INFINITY))));
            // A nonzero finite lane moves one unit of its bit pattern: up by one where the
            // step leads away from zero (up and positive, or down and negative).
            let negative = self.lt(zero);
            let away = up.and_not(negative).or(down.and(negative));
            let delta =
                F8::splat(f32::from_bits(u32::MAX)).select(F8::splat(f32::from_bits(1)), away);
            let moved = unsafe {
                let add = |a: __m128, b: __m128| {
                    _mm_castsi128_ps(_mm_add_epi32(_mm_castps_si128(a), _mm_castps_si128(b)))
                };
                let lo = add(
                    _mm256_castps256_ps128(self.0),
                    _mm256_castps256_ps128(delta.0),
                );
                let hi = add(
                    _mm256_extractf128_ps::<1>(self.0),
                    _mm256_extractf128_ps::<1>(delta.0),
                );
                F8(_mm256_set_m128(hi, lo))
            };
            // ±0 steps to the smallest subnormal of the step's sign.
            let tiny =
                F8::splat(f32::from_bits(0x8000_0001)).select(F8::splat(f32::from_bits(1)), up);
            moved.select(tiny, self.eq(zero)).select(self, keep)
        }
    }

    /// Eight world-space rays in lanes (`o[axis]`, `d[axis]`) through `m` into an instance's
    /// object space, lane by lane exactly as `Affine3A::transform_point3` and
    /// `transform_vector3` compute one ray: ((X·x + Y·y) + Z·z) + T, component by component.
    #[inline(always)]
    pub(crate) fn object_lanes(m: &glam::Affine3A, o: &[F8; 3], d: &[F8; 3]) -> ([F8; 3], [F8; 3]) {
        let axes = [m.matrix3.x_axis, m.matrix3.y_axis, m.matrix3.z_axis];
        #[inline(always)]
        fn lin(axes: &[glam::Vec3A; 3], c: usize, v: &[F8; 3]) -> F8 {
            v[0].mul(F8::splat(axes[0][c]))
                .add(v[1].mul(F8::splat(axes[1][c])))
                .add(v[2].mul(F8::splat(axes[2][c])))
        }
        let t = m.translation;
        (
            [
                lin(&axes, 0, o).add(F8::splat(t.x)),
                lin(&axes, 1, o).add(F8::splat(t.y)),
                lin(&axes, 2, o).add(F8::splat(t.z)),
            ],
            [lin(&axes, 0, d), lin(&axes, 1, d), lin(&axes, 2, d)],
        )
    }

    /// Four f64 lanes with AVX, for the double-precision shape tests of a packet's rays.
    /// Each operation is the IEEE operation of the scalar f64 code, lane by lane. Also used
    /// as its own comparison mask (all bits set in a true lane).
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct D4(__m256d);

    impl D4 {
        #[inline(always)]
        pub fn splat(x: f64) -> D4 {
            D4(unsafe { _mm256_set1_pd(x) })
        }
        /// Lanes 0–3 and 4–7 of `v`, widened exactly.
        #[inline(always)]
        pub fn halves(v: F8) -> [D4; 2] {
            unsafe {
                [
                    D4(_mm256_cvtps_pd(_mm256_castps256_ps128(v.0))),
                    D4(_mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v.0))),
                ]
            }
        }
        #[inline(always)]
        pub fn add(self, o: D4) -> D4 {
            D4(unsafe { _mm256_add_pd(self.0, o.0) })
        }
        #[inline(always)]
        pub fn sub(self, o: D4) -> D4 {
            D4(unsafe { _mm256_sub_pd(self.0, o.0) })
        }
        #[inline(always)]
        pub fn mul(self, o: D4) -> D4 {
            D4(unsafe { _mm256_mul_pd(self.0, o.0) })
        }
        #[inline(always)]
        pub fn div(self, o: D4) -> D4 {
            D4(unsafe { _mm256_div_pd(self.0, o.0) })
        }
        #[inline(always)]
        pub fn sqrt(self) -> D4 {
            D4(unsafe { _mm256_sqrt_pd(self.0) })
        }
        /// −self (the sign bit flipped, as `f64`'s unary minus).
        #[inline(always)]
        pub fn neg(self) -> D4 {
            D4(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
        /// `self` with the sign of `sign`, as `f64::copysign`.
        #[inline(always)]
        pub fn copysign(self, sign: D4) -> D4 {
            unsafe {
                let m = _mm256_set1_pd(-0.0);
                D4(_mm256_or_pd(
                    _mm256_andnot_pd(m, self.0),
                    _mm256_and_pd(m, sign.0),
                ))
            }
        }
        /// `f64::min`: the smaller lane, the other one where a lane is NaN.
        #[inline(always)]
        pub fn min_num(self, o: D4) -> D4 {
            // vminpd(o, self) is `o < self ? o : self`: self where o is NaN.
            unsafe {
                let m = _mm256_min_pd(o.0, self.0);
                D4(_mm256_blendv_pd(
                    m,
                    o.0,
                    _mm256_cmp_pd::<_CMP_UNORD_Q>(self.0, self.0),
                ))
            }
        }
        /// `f64::max`, as [`D4::min_num`].
        #[inline(always)]
        pub fn max_num(self, o: D4) -> D4 {
            unsafe {
                let m = _mm256_max_pd(o.0, self.0);
                D4(_mm256_blendv_pd(
                    m,
                    o.0,
                    _mm256_cmp_pd::<_CMP_UNORD_Q>(self.0, self.0),
                ))
            }
        }
        /// Lanes with `self ≥ o` (false where either is NaN).
        #[inline(always)]
        pub fn ge(self, o: D4) -> D4 {
            D4(unsafe { _mm256_cmp_pd::<_CMP_GE_OQ>(self.0, o.0) })
        }
        /// Lanes with `self > o` (false where either is NaN).
        #[inline(always)]
        pub fn gt(self, o: D4) -> D4 {
            D4(unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0) })
        }
        /// Lanes with `self == o` (false where either is NaN).
        #[inline(always)]
        pub fn eq(self, o: D4) -> D4 {
            D4(unsafe { _mm256_cmp_pd::<_CMP_EQ_OQ>(self.0, o.0) })
        }
        /// |self| per lane (the sign bit cleared, as `f64::abs`).
        #[inline(always)]
        pub fn abs(self) -> D4 {
            D4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        /// `o` where mask `m` is set, else `self`: a bit-exact selection.
        #[inline(always)]
        pub fn select(self, o: D4, m: D4) -> D4 {
            D4(unsafe { _mm256_blendv_pd(self.0, o.0, m.0) })
        }
        /// Lane i of a mask ⇔ bit i.
        #[inline(always)]
        pub fn bits(self) -> u32 {
            (unsafe { _mm256_movemask_pd(self.0) }) as u32
        }
        #[inline(always)]
        pub fn to_array(self) -> [f64; 4] {
            let mut out = [0.0f64; 4];
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), self.0) };
            out
        }
    }

    /// A per-lane mask of eight lanes, produced by comparisons.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct M8(__m256);

    impl M8 {
        /// The mask with lane i set where bit i of `bits` is (the lane bits as float bit
        /// patterns, compared with 0: nonzero denormals compare unequal, as no
        /// denormals-are-zero mode is set).
        #[inline(always)]
        pub fn from_bits(bits: u32) -> M8 {
            unsafe {
                let lane = _mm256_castsi256_ps(_mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128));
                let b = _mm256_castsi256_ps(_mm256_set1_epi32(bits as i32));
                M8(_mm256_cmp_ps::<_CMP_NEQ_UQ>(
                    _mm256_and_ps(b, lane),
                    _mm256_setzero_ps(),
                ))
            }
        }
        /// Lane i set ⇔ bit i set.
        #[inline(always)]
        pub fn bits(self) -> u32 {
            (unsafe { _mm256_movemask_ps(self.0) }) as u32
        }
        #[inline(always)]
        pub fn and(self, o: M8) -> M8 {
            M8(unsafe { _mm256_and_ps(self.0, o.0) })
        }
        #[inline(always)]
        pub fn or(self, o: M8) -> M8 {
            M8(unsafe { _mm256_or_ps(self.0, o.0) })
        }
        /// `self & !o`.
        #[inline(always)]
        pub fn and_not(self, o: M8) -> M8 {
            M8(unsafe { _mm256_andnot_ps(o.0, self.0) })
        }
        /// Every lane flipped.
        #[inline(always)]
        pub fn not(self) -> M8 {
            M8(unsafe { _mm256_xor_ps(self.0, _mm256_castsi256_ps(_mm256_set1_epi32(-1))) })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn transposed_rays() {
        use crate::ray::Ray;
        use glam::Vec3;
        // Every float distinct, NaN and signed zero included: each must land in its lane.
        let rays: [Ray; 8] = std::array::from_fn(|k| {
            let f = |c: usize| match (k, c) {
                (3, 1) => -0.0,
                (6, 4) => f32::from_bits(0x7fc0_1234),
                _ => (10 * k + c) as f32 + 0.25,
            };
            Ray::new(Vec3::new(f(0), f(1), f(2)), Vec3::new(f(3), f(4), f(5)))
        });
        let (o, d) = avx::F8::transpose_rays(&rays);
        for axis in 0..3 {
            let (oa, da) = (o[axis].to_array(), d[axis].to_array());
            for (k, r) in rays.iter().enumerate() {
                assert_eq!(
                    oa[k].to_bits(),
                    r.origin[axis].to_bits(),
                    "origin {axis} lane {k}"
                );
                assert_eq!(
                    da[k].to_bits(),
                    r.dir[axis].to_bits(),
                    "dir {axis} lane {k}"
                );
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn eight_rays_transpose_into_lanes() {
        if wide_simd() {
            // SAFETY: the CPU has AVX (checked just above).
            unsafe { transposed_rays() };
        } else {
            eprintln!("no AVX on this CPU: the transposition is not used, not checked");
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn eight_lanes() {
        use avx::F8;
        let a = F8::from_array(&[1.0, 2.0, 3.0, 4.0, f32::NAN, -1.0, 0.0, -0.0]);
        let b = F8::splat(2.0);
        assert_eq!(a.lt(b).bits(), 0b1110_0001);
        assert_eq!(a.le(b).bits(), 0b1110_0011);
        assert_eq!(a.gt(b).bits(), 0b0000_1100);
        assert_eq!(a.eq(F8::splat(0.0)).bits(), 0b1100_0000);
        assert_eq!(a.ne(F8::splat(0.0)).bits(), 0b0011_1111);
        let s = a.select(b, a.eq(F8::splat(1.0)).or(a.ne(a))).to_array();
        assert_eq!(s[0], 2.0);
        assert_eq!(s[1], 2.0);
        assert_eq!(s[4], 2.0);
        assert_eq!(s[5], -1.0);
        let m = a.lt(b).and(a.gt(F8::splat(0.5)));
        assert_eq!(m.bits(), 0b0000_0001);
        assert_eq!(
            m.or(a.gt(b)).and_not(a.eq(F8::splat(4.0))).bits(),
            0b0000_0101
        );
        assert_eq!(a.sign_mask().bits(), 0b1010_0000);
        assert_eq!(a.abs().to_array()[5], 1.0);
        assert!(a.abs().to_array()[7].is_sign_positive());
        let q = a.add(b).div(F8::splat(4.0)).to_array();
        assert_eq!(q[..4], [0.75, 1.0, 1.25, 1.5]);
    }

    /// `offset_origin`'s scalar step, as [`avx::F8::next_away`] must reproduce it.
    fn away(po: f32, off: f32) -> f32 {
        if off > 0.0 {
            po.next_up()
        } else if off < 0.0 {
            po.next_down()
        } else {
            po
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn lanes_step_away() {
        use avx::F8;
        let values = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            1.5e-3,
            -7.25e4,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            f32::from_bits(1),
            f32::from_bits(0x8000_0001),
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::from_bits(0xffc0_0001),
        ];
        let offs = [
            1e-7,
            -1e-7,
            0.0,
            -0.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            3.0,
        ];
        for (v, chunk) in values.iter().enumerate() {
            let po = F8::splat(*chunk);
            let got = po.next_away(F8::from_array(&offs)).to_array();
            for (k, off) in offs.iter().enumerate() {
                assert_eq!(
                    got[k].to_bits(),
                    away(*chunk, *off).to_bits(),
                    "value {v} ({chunk:e}) offset {off}"
                );
            }
        }
        // Eight different values in one register, each stepped by its own offset.
        let po: [f32; 8] = std::array::from_fn(|k| values[2 * k]);
        let off: [f32; 8] = std::array::from_fn(|k| offs[(3 * k) % 8]);
        let got = F8::from_array(&po)
            .next_away(F8::from_array(&off))
            .to_array();
        for k in 0..8 {
            assert_eq!(got[k].to_bits(), away(po[k], off[k]).to_bits(), "lane {k}");
        }
        let n = F8::from_array(&[1.0, -2.0, 0.0, -0.0, f32::NAN, 3.0, 4.0, 5.0]);
        let m = n.gt(F8::splat(2.0)).or(n.is_nan()).or(n.eq(F8::splat(0.0)));
        let flipped = n.neg_where(m).to_array();
        for (k, x) in n.to_array().iter().enumerate() {
            let want = if m.bits() & (1 << k) != 0 { -*x } else { *x };
            assert_eq!(flipped[k].to_bits(), want.to_bits(), "lane {k}");
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn lanes_step_away_as_next_up_and_next_down() {
        if wide_simd() {
            // SAFETY: the CPU has AVX (checked just above).
            unsafe { lanes_step_away() };
        } else {
            eprintln!("no AVX on this CPU: the lane step is not used, not checked");
        }
    }

    #[test]
    fn avx_lanes_compare_select_and_divide() {
        #[cfg(target_arch = "x86_64")]
        if crate::simd::wide_simd() {
            // SAFETY: the CPU has AVX.
            unsafe { eight_lanes() };
        }
    }

    #[test]
    fn nan_keeps_the_accumulator() {
        let x = F4::load(&[f32::NAN, 1.0, 5.0, f32::NAN]);
        let acc = F4::splat(2.0);
        assert_eq!(x.max_keep(acc).to_array(), [2.0, 2.0, 5.0, 2.0]);
        assert_eq!(x.min_keep(acc).to_array(), [2.0, 1.0, 2.0, 2.0]);
    }

    #[test]
    fn masks_and_arithmetic() {
        let a = F4::load(&[1.0, 2.0, 3.0, 4.0]);
        let b = F4::splat(2.5);
        assert_eq!(a.le(b).bits(), 0b0011);
        assert_eq!(a.gt(b).bits(), 0b1100);
        assert_eq!((a.le(b) | a.eq(F4::splat(4.0))).bits(), 0b1011);
        assert_eq!(a.le(b).and_not(a.eq(F4::splat(1.0))).bits(), 0b0010);
        assert_eq!(
            ((a - b) * b / F4::splat(0.5) + b).to_array(),
            [-5.0, 0.0, 5.0, 10.0]
        );
        assert_eq!(a.ne(F4::splat(2.0)).bits(), 0b1101);
        assert_eq!(a.lt(F4::splat(2.0)).bits(), 0b0001);
    }
}
