//! A vectorisable `exp` for the non-positive arguments of Gaussian kernels, and the
//! CPU-feature dispatch of the hot loops that use it.
//!
//! `f64::exp` is a libm call per element, which the compiler cannot vectorise. The kernel loops
//! here compute `exp` with a polynomial on a reduced argument written in plain multiplies and
//! adds (never fused), so the same bits come out whether the loop runs two or four lanes wide:
//! results are reproducible across machines. Accuracy: relative error below 2e-16 on
//! [-708, 0] (measured against `f64::exp` in the tests); arguments below -708 give 0.

/// Defines a function whose body is compiled twice, for AVX2 and for the baseline target, and
/// picks one at run time. Both builds perform the same IEEE operations in the same order (no
/// fused multiply-add), so they return the same bits.
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn inner($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                unsafe fn wide($($arg: $ty),*) $(-> $ret)? {
                    inner($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2, checked just above.
                    return unsafe { wide($($arg),*) };
                }
            }
            inner($($arg),*)
        }
    };
}
pub(crate) use multiversion;

const LOG2_E: f64 = std::f64::consts::LOG2_E;
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// 1.5 * 2^52: adding it rounds to an integer held in the low mantissa bits.
const SHIFTER: f64 = 6_755_399_441_055_744.0;
/// Below this the result is treated as 0 (exp(-708) ~ 3e-308, the edge of normal numbers).
pub(crate) const EXP_CUTOFF: f64 = -708.0;

/// Taylor coefficients 1/k!, k = 2..=13.
const C: [f64; 12] = [
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40320.0,
    1.0 / 362_880.0,
    1.0 / 3_628_800.0,
    1.0 / 39_916_800.0,
    1.0 / 479_001_600.0,
    1.0 / 6_227_020_800.0,
];

/// exp(x) for x <= 0, written so that a loop over it vectorises.
#[inline(always)]
pub(crate) fn exp_nonpos(x: f64) -> f64 {
    let xc = if x < EXP_CUTOFF { EXP_CUTOFF } else { x };
    let t = xc * LOG2_E + SHIFTER;
    let n = t - SHIFTER;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    // Horner on r, |r| <= ln2 / 2; the last two terms separately for accuracy.
    let mut p = C[11];
    p = p * r + C[10];
    p = p * r + C[9];
    p = p * r + C[8];
    p = p * r + C[7];
    p = p * r + C[6];
    p = p * r + C[5];
    p = p * r + C[4];
    p = p * r + C[3];
    p = p * r + C[2];
    p = p * r + C[1];
    p = p * r + C[0];
    let e = r + (r * r) * p + 1.0;
    // 2^n from the integer in the low bits of t.
    let bits = t.to_bits().wrapping_sub(SHIFTER.to_bits());
    let scale = f64::from_bits(bits.wrapping_add(1023).wrapping_shl(52));
    if x < EXP_CUTOFF { 0.0 } else { e * scale }
}

/// Replaces every element `v` of `values` (all `<= 0`) by `exp(v)`: the vectorised `exp` the
/// kernel loops use, public so that benchmarks can measure the floor of kernel evaluation.
pub fn exp_nonpositive_in_place(values: &mut [f64]) {
    exp_slice(values);
}

multiversion! {
    fn exp_slice(values: &mut [f64]) {
        for v in values.iter_mut() {
            *v = exp_nonpos(*v);
        }
    }
}
