//! A vectorisable `exp` for the non-positive arguments of Gaussian kernels (the hot loops that
//! use it are dispatched on the CPU's features by `crate::simd`).
//!
//! `f64::exp` is a libm call per element, which the compiler cannot vectorise. The kernel loops
//! here compute `exp` with a polynomial on a reduced argument written with explicit fused
//! multiply-adds (`f64::mul_add`). A fused multiply-add is one correctly rounded IEEE operation,
//! so it gives the same bits whether it runs as an FMA instruction, at any vector width, or
//! as a call to the `fma` of Rust's compiler-builtins (correctly rounded in software on a CPU
//! without FMA); LLVM never fuses a plain `a * b + c` on its own.
//! So results are reproducible across machines, and only machines without FMA hardware
//! are slower. Accuracy: relative error below 4e-16 on [-708, 0] (measured against `f64::exp` in
//! the tests); arguments below -708 give 0.

use crate::simd::multiversion;

const LOG2_E: f64 = std::f64::consts::LOG2_E;
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// 1.5 * 2^52: adding it rounds to an integer held in the low mantissa bits.
const SHIFTER: f64 = 6_755_399_441_055_744.0;
/// Below this the result is treated as 0 (exp(-708) ~ 3e-308, the edge of normal numbers).
pub(crate) const EXP_CUTOFF: f64 = -708.0;

/// exp(r) = 1 + r + r^2 (1/2 + r q(r)) on |r| <= ln2 / 2, with q of degree 8 interpolating
/// (exp(r) - 1 - r - r^2 / 2) / r^3 at the Chebyshev nodes of [-0.3466, 0.3466]: the
/// approximation error is below 4e-17 relative (exact arithmetic), so the result is limited by
/// rounding. Degree 11 in r in all, where a Taylor series needs degree 13.
const Q: [f64; 9] = [
    0.166_666_666_666_666_66,
    0.041_666_666_666_651_36,
    0.008_333_333_333_332_155,
    0.001_388_888_890_587_911_6,
    0.000_198_412_698_543_367_46,
    2.480_153_639_353_969_4e-5,
    2.755_728_007_074_595_4e-6,
    2.761_380_417_063_004e-7,
    2.509_555_260_772_805e-8,
];

/// exp(x) for x <= 0, written so that a loop over it vectorises.
#[inline(always)]
pub(crate) fn exp_nonpos(x: f64) -> f64 {
    let xc = if x < EXP_CUTOFF { EXP_CUTOFF } else { x };
    let t = xc.mul_add(LOG2_E, SHIFTER);
    let n = t - SHIFTER;
    // Cody-Waite reduction; n * LN2_HI is exact (the low 21 bits of LN2_HI are zero), and the
    // fused second step keeps the low part's product unrounded.
    let r = (-n).mul_add(LN2_LO, (-n).mul_add(LN2_HI, xc));
    let r2 = r * r;
    // q(r) by Estrin's scheme: the same value as Horner up to rounding, in half the
    // dependency depth, so several evaluations overlap in the pipelines.
    let r4 = r2 * r2;
    let a = Q[1].mul_add(r, Q[0]);
    let b = Q[3].mul_add(r, Q[2]);
    let c = Q[5].mul_add(r, Q[4]);
    let d = Q[7].mul_add(r, Q[6]);
    let ab = b.mul_add(r2, a);
    let cd = d.mul_add(r2, c);
    let q = Q[8].mul_add(r4 * r4, cd.mul_add(r4, ab));
    // 1 + r + r^2 (1/2 + r q), the last addition separate so that the small terms are summed
    // first.
    let e = r2.mul_add(r.mul_add(q, 0.5), r) + 1.0;
    // 2^n: the integer n sits in the low bits of t; shifting it into the exponent field
    // and adding the bias gives the bits of 2^n (n >= -1021 here, so 2^n is normal).
    let scale = f64::from_bits((t.to_bits() << 52).wrapping_add(1023 << 52));
    if x < EXP_CUTOFF { 0.0 } else { e * scale }
}

/// Replaces every element `v` of `values` (all `<= 0`) by `exp(v)`: the vectorised `exp` the
/// kernel loops use, reachable (as `rkhs::bench::exp_nonpositive_in_place`, with the
/// `bench-internals` feature) so that benchmarks can measure the floor of kernel evaluation.
#[cfg(any(test, feature = "bench-internals"))]
pub fn exp_nonpositive_in_place(values: &mut [f64]) {
    exp_slice(values);
}

multiversion! {
    #[cfg(any(test, feature = "bench-internals"))]
    fn exp_slice(values: &mut [f64]) {
        for v in values.iter_mut() {
            *v = exp_nonpos(*v);
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn vectorised_exp_matches_libm() {
        let mut xs: Vec<f64> = (0..200_000)
            .map(|i| -750.0 * (f64::from(i) / 200_000.0).powi(3))
            .collect();
        xs.extend([0.0, -0.0, -1e-300, -708.0, -707.9, -709.0, -1e308]);
        let mut ys = xs.clone();
        super::exp_nonpositive_in_place(&mut ys);
        for (&x, &y) in xs.iter().zip(&ys) {
            let e = x.exp();
            if x < super::EXP_CUTOFF {
                assert!(y == 0.0, "exp({x}) = {y}, expected the cutoff 0");
            } else {
                let rel = ((y - e) / e).abs();
                assert!(rel <= 4e-16, "exp({x}) = {y}, libm {e}, rel {rel:e}");
            }
        }
    }
}
