//! The scalar walk's setup of four rays at once, in SSE2 (the x86-64 baseline: no detection
//! needed): the scalar [`setup`]'s float operations in the same order, so the same [`Setup`]s
//! bit for bit, for the rays whose origin and direction are finite and whose direction has no
//! zero component (the others, and spans with NaN or infinite `t_min`, go through `setup`).
//! SSE2 has no blends, no rounding instructions and no unsigned conversions; the helpers below
//! build what is needed from what it has, exactly.

use super::{STRETCH, Stretch};
use crate::ray::{Ray, Span};
use crate::traverse::setup;
use std::arch::x86_64::*;

/// `a ? b : c` lane by lane, for masks of all ones or zeros.
#[inline(always)]
fn select(mask: __m128, b: __m128, c: __m128) -> __m128 {
    // SAFETY: SSE2 is part of x86-64.
    unsafe { _mm_or_ps(_mm_and_ps(mask, b), _mm_andnot_ps(mask, c)) }
}

/// [`select`] of integer lanes.
#[inline(always)]
fn select_i(mask: __m128i, b: __m128i, c: __m128i) -> __m128i {
    // SAFETY: SSE2 is part of x86-64.
    unsafe { _mm_or_si128(_mm_and_si128(mask, b), _mm_andnot_si128(mask, c)) }
}

/// The scalar `setup`'s start coordinate of two lanes: `w = (o + dn * t) * scale` in `f64`,
/// clamped to `[0, 2^32]`, then `floor(w)`, or `2^32 - ceil(w)` on a mirrored axis, at most
/// `u32::MAX`; in the low two 32-bit lanes of the result.
#[inline(always)]
fn start_coordinate(o: __m128, dn: __m128, t: __m128, negative: __m128i, scale: f64) -> __m128i {
    // SAFETY: SSE2 is part of x86-64.
    unsafe {
        let full = _mm_set1_pd((1u64 << 32) as f64);
        let w = _mm_add_pd(_mm_cvtps_pd(o), _mm_mul_pd(_mm_cvtps_pd(dn), _mm_cvtps_pd(t)));
        let w = _mm_min_pd(_mm_max_pd(_mm_mul_pd(w, _mm_set1_pd(scale)), _mm_setzero_pd()), full);
        // The nearest whole number (adding and taking away 2^52 rounds `0 <= w <= 2^32` to it,
        // exactly), then one down or up where that passed `w`.
        let magic = _mm_set1_pd((1u64 << 52) as f64);
        let nearest = _mm_sub_pd(_mm_add_pd(w, magic), magic);
        let one = _mm_set1_pd(1.0);
        let floor = _mm_sub_pd(nearest, _mm_and_pd(_mm_cmpgt_pd(nearest, w), one));
        let ceil = _mm_add_pd(nearest, _mm_and_pd(_mm_cmplt_pd(nearest, w), one));
        // The two lanes' signs, widened to 64 bits.
        let neg = _mm_castsi128_pd(_mm_unpacklo_epi32(negative, negative));
        let v = _mm_or_pd(_mm_and_pd(neg, _mm_sub_pd(full, ceil)), _mm_andnot_pd(neg, floor));
        let v = _mm_min_pd(v, _mm_set1_pd(u32::MAX as f64));
        // Whole numbers in `[0, 2^32)`: converted as signed after taking away 2^31.
        let two31 = _mm_set1_pd(2147483648.0);
        _mm_xor_si128(_mm_cvttpd_epi32(_mm_sub_pd(v, two31)), _mm_set1_epi32(i32::MIN))
    }
}

/// The [`setup`]s of four rays, written to `out` as rays `at..at + 4` (`at` a multiple of
/// four). Field by field, whole vectors at a time: a `Setup` assembled in registers and copied
/// out was read back before its stores could forward (a third of the time).
pub(super) fn setup4(rays: &[Ray; 4], span: Span, depth: u32, out: &mut Stretch, at: usize) {
    if !span.t_min.is_finite() || span.t_max.is_nan() {
        for (i, ray) in rays.iter().enumerate() {
            out.set(at + i, setup(ray, span, depth));
        }
        return;
    }
    // SAFETY: SSE2 is part of x86-64.
    unsafe {
        let axis = |f: fn(&Ray) -> f32| _mm_setr_ps(f(&rays[0]), f(&rays[1]), f(&rays[2]), f(&rays[3]));
        let o = [axis(|r| r.origin.x), axis(|r| r.origin.y), axis(|r| r.origin.z)];
        let d = [axis(|r| r.dir.x), axis(|r| r.dir.y), axis(|r| r.dir.z)];
        let inf = _mm_set1_ps(f32::INFINITY);
        let abs = |v: __m128| _mm_and_ps(v, _mm_castsi128_ps(_mm_set1_epi32(0x7FFF_FFFF)));
        let m = _mm_max_ps(_mm_max_ps(abs(d[0]), abs(d[1])), abs(d[2]));
        let dn = [_mm_div_ps(d[0], m), _mm_div_ps(d[1], m), _mm_div_ps(d[2], m)];
        let zero = _mm_setzero_ps();
        let mut usual = _mm_cmpeq_ps(zero, zero);
        for a in 0..3 {
            let finite = _mm_and_ps(_mm_cmplt_ps(abs(o[a]), inf), _mm_cmplt_ps(abs(d[a]), inf));
            // Zero after the division too (an underflow): the scalar code's parallel-axis case;
            // NaN (a zero direction) is not "usual" either (SSE2's `cmpneq` is true for NaN).
            let nonzero = _mm_or_ps(_mm_cmplt_ps(dn[a], zero), _mm_cmpgt_ps(dn[a], zero));
            usual = _mm_and_ps(usual, _mm_and_ps(finite, nonzero));
        }
        let t_lo = _mm_mul_ps(_mm_set1_ps(span.t_min), m);
        let t_hi = _mm_mul_ps(_mm_set1_ps(span.t_max), m);
        let n = _mm_set1_ps((1u64 << depth) as f32);
        let (mut near, mut far) = (_mm_set1_ps(f32::NEG_INFINITY), inf);
        let mut near_axis = _mm_set1_epi32(3);
        let mut negative = [_mm_setzero_si128(); 3];
        for a in 0..3 {
            let inv = _mm_div_ps(_mm_set1_ps(1.0), dn[a]);
            let t0 = _mm_mul_ps(_mm_sub_ps(zero, o[a]), inv);
            let t1 = _mm_mul_ps(_mm_sub_ps(n, o[a]), inv);
            let up = _mm_cmpgt_ps(dn[a], zero);
            negative[a] = _mm_castps_si128(_mm_cmplt_ps(dn[a], zero));
            let (tn, tf) = (select(up, t0, t1), select(up, t1, t0));
            // `tn > near` and `tf < far` as the scalar code compares them, NaN included.
            let nearer = _mm_cmpgt_ps(tn, near);
            near = select(nearer, tn, near);
            near_axis = select_i(_mm_castps_si128(nearer), _mm_set1_epi32(a as i32), near_axis);
            far = select(_mm_cmplt_ps(tf, far), tf, far);
        }
        let entered = _mm_castps_si128(_mm_cmpge_ps(near, t_lo));
        let entry = select_i(entered, near_axis, _mm_set1_epi32(3));
        let t_start = select(_mm_cmpgt_ps(near, t_lo), near, t_lo);
        let misses = _mm_or_ps(_mm_cmpge_ps(t_start, far), _mm_cmpgt_ps(t_start, t_hi));
        let hits = _mm_andnot_ps(misses, usual);

        let scale = f64::from(1u32 << (31 - depth)) * 2.0;
        let high = |v: __m128| _mm_movehl_ps(v, v);
        let high_i = |v: __m128i| _mm_unpackhi_epi64(v, v);
        let put = |field: &mut [f32; STRETCH], v: __m128| _mm_storeu_ps(field[at..at + 4].as_mut_ptr(), v);
        let put_i = |field: &mut [u32; STRETCH], v: __m128i| _mm_storeu_si128(field[at..at + 4].as_mut_ptr().cast(), v);
        for a in 0..3 {
            let lo = start_coordinate(o[a], dn[a], t_start, negative[a], scale);
            let hi = start_coordinate(high(o[a]), high(dn[a]), high(t_start), high_i(negative[a]), scale);
            // The entry face's coordinate is exactly the cube's boundary.
            let v = _mm_andnot_si128(_mm_cmpeq_epi32(entry, _mm_set1_epi32(a as i32)), _mm_unpacklo_epi64(lo, hi));
            put_i(&mut out.start_fx[a], v);
            put(&mut out.dir[a], abs(dn[a]));
        }
        let one = _mm_set1_epi32(1);
        let mirror = _mm_or_si128(
            _mm_and_si128(negative[0], one),
            _mm_or_si128(_mm_and_si128(negative[1], _mm_set1_epi32(2)), _mm_and_si128(negative[2], _mm_set1_epi32(4))),
        );
        put_i(&mut out.mirror, mirror);
        put(&mut out.t_scale, m);
        put(&mut out.t_start, t_start);
        put(&mut out.t_max, t_hi);
        put_i(&mut out.entry, entry);
        let (usual, hits) = (_mm_movemask_ps(usual) as u32, _mm_movemask_ps(hits) as u32);
        // `hits` lie within `usual`; the rest are set up below.
        out.reached = out.reached & !(0xF << at) | hits << at;
        for (i, ray) in rays.iter().enumerate() {
            if usual >> i & 1 == 0 {
                out.set(at + i, setup(ray, span, depth));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// Every field of every setup as the scalar `setup` makes it, bit for bit, on rays from
    /// everywhere (inside, outside, on faces, along axes, degenerate) and spans of every kind.
    #[test]
    fn four_at_once_match_the_scalar_setup() {
        let mut rng = crate::test_rng::Rng(0x2545_f491_4f6c_dd1d);
        let special = [0.0, -0.0, 1.0, -1.0, 8.0, 16.0, 1e-30, -1e-30, 1e30, f32::INFINITY, f32::NAN, 1e-40];
        let mut value = |scale: f32| {
            let r = rng.next();
            if r.is_multiple_of(7) {
                special[(r >> 8) as usize % special.len()]
            } else {
                ((r >> 11) as f32 / (1u64 << 53) as f32 * 2.0 - 0.5) * scale
            }
        };
        let (mut compared, mut set_up) = (0, 0);
        for depth in [1, 4, 9, 20] {
            let side = (1u64 << depth) as f32;
            for round in 0..4000 {
                // Most rays aimed at a point of the cube, the rest anywhere.
                let rays: [Ray; 4] = std::array::from_fn(|i| {
                    let origin = Vec3::new(value(side * 3.0), value(side * 3.0), value(side * 3.0));
                    let aim = Vec3::new(value(side), value(side), value(side));
                    let dir = Vec3::new(value(2.0), value(2.0), value(2.0));
                    Ray::new(origin, if (round + i) % 4 == 0 { dir } else { aim - origin })
                });
                let t = value(side);
                for span in [
                    Span::default(),
                    Span { t_min: t, t_max: t + side },
                    Span { t_min: 0.0, t_max: value(side) },
                    Span { t_min: f32::NEG_INFINITY, t_max: f32::NAN },
                ] {
                    let mut stretch = Stretch::new();
                    stretch.reached = 0b1010_0101;
                    setup4(&rays, span, depth, &mut stretch, 4);
                    // The other rays' bits stay as they were.
                    assert_eq!(stretch.reached & !0xF0, 0b0101);
                    let got: [Option<crate::traverse::Setup>; 4] = std::array::from_fn(|i| stretch.get(4 + i));
                    for (ray, got) in rays.iter().zip(&got) {
                        let want = setup(ray, span, depth);
                        let bits = |s: &Option<crate::traverse::Setup>| {
                            s.map(|s| {
                                let f = |v: f32| v.to_bits();
                                (
                                    s.mirror,
                                    s.dir.map(f),
                                    f(s.t_scale),
                                    f(s.t_start),
                                    f(s.t_max),
                                    s.start_fx,
                                    s.entry_axis,
                                )
                            })
                        };
                        assert_eq!(bits(got), bits(&want), "depth {depth}, {ray:?}, {span:?}");
                        compared += 1;
                        set_up += usize::from(want.is_some());
                    }
                }
            }
        }
        assert!(set_up > compared / 10, "only {set_up} of {compared} rays reach the cube");
    }
}
