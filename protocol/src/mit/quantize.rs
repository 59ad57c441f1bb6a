//! The Mini Cheetah fixed-point mapping between a float range and an n-bit unsigned integer.

/// `x` mapped linearly from `[min, max]` onto `0..=2^bits-1` and truncated, as the Mini
/// Cheetah firmware does; `x` is clamped to the range first (NaN gives 0), `bits` to 1..=16.
pub fn float_to_uint(x: f32, min: f32, max: f32, bits: u32) -> u16 {
    let top = full_scale(bits);
    let span = max - min;
    if span.is_nan() || span <= 0.0 {
        return 0;
    }
    let clamped = x.clamp(min, max);
    // `as` saturates, so NaN maps to 0 and rounding overshoot cannot exceed `top`.
    (((clamped - min) * top / span) as u16).min(top as u16)
}

/// The inverse mapping: `x` in `0..=2^bits-1` back to `[min, max]`.
pub fn uint_to_float(x: u16, min: f32, max: f32, bits: u32) -> f32 {
    f32::from(x) * (max - min) / full_scale(bits) + min
}

/// `2^bits - 1` as a float, with `bits` clamped to 1..=16.
fn full_scale(bits: u32) -> f32 {
    ((1u32 << bits.clamp(1, 16)) - 1) as f32
}
