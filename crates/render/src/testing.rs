//! Helpers shared by the unit tests.

/// Uniform numbers in [0, 1) from a xorshift64 sequence (Marsaglia 2003) started at `seed`.
pub(crate) fn uniforms(mut seed: u64) -> impl FnMut() -> f32 {
    move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 40) as f32 / (1u64 << 24) as f32
    }
}
