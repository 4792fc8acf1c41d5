//! The CPU-feature dispatch of the hot loops: [`SimdLevel`], the `RKHS_FORCE_BUILD` override,
//! and the `multiversion!` macro that compiles a loop once per level and picks one at run time.
//!
//! Every build performs the same IEEE operations in the same order: each fused multiply-add is
//! an explicit `mul_add` (an FMA instruction in the AVX2 and AVX-512 builds, a correctly
//! rounded `fma` call in the baseline build), LLVM never reassociates floating-point sums on its
//! own, and every reduction that is split into partial sums by hand (the four lanes of the
//! weighted sums and of `symv_lower`) has a fixed number of partial sums, combined in a fixed
//! order, whatever the vector width. So the builds differ in speed only, and results are the
//! same bits on every machine.

use std::sync::atomic::{AtomicU8, Ordering};

use crate::error::{Error, Result};

/// The builds of the crate's hot loops, from the most portable to the widest.
///
/// The crate compiles its kernel, evaluation and inverse-Gram loops once per level and takes,
/// at run time, the widest one the CPU supports ([`SimdLevel::detected`]), unless the
/// environment variable `RKHS_FORCE_BUILD` names another ([`SimdLevel::from_env`]). All levels
/// give bit-identical results; they differ only in speed. [`SimdLevel::active`] says which one
/// runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SimdLevel {
    /// Portable code for the compilation target (SSE2 on x86_64); fused multiply-adds are
    /// calls to a correctly rounded `fma`.
    Baseline,
    /// x86_64 with AVX2 and FMA: 256-bit vectors, four f64 lanes.
    Avx2,
    /// x86_64 with AVX-512 F, BW, DQ and VL (plus AVX2 and FMA): 512-bit vectors, eight f64
    /// lanes.
    Avx512,
}

/// The environment variable that forces the dispatch onto one build: `baseline`, `avx2` or
/// `avx512`. Read once, at the first dispatched call.
pub const FORCE_BUILD_VAR: &str = "RKHS_FORCE_BUILD";

impl SimdLevel {
    /// Every level, from the most portable to the widest.
    pub const ALL: [SimdLevel; 3] = [SimdLevel::Baseline, SimdLevel::Avx2, SimdLevel::Avx512];

    /// The name used by `RKHS_FORCE_BUILD`: `baseline`, `avx2` or `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            SimdLevel::Baseline => "baseline",
            SimdLevel::Avx2 => "avx2",
            SimdLevel::Avx512 => "avx512",
        }
    }

    /// Parses a name of [`SimdLevel::name`] (ASCII case ignored).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for any other string.
    pub fn parse(name: &str) -> Result<SimdLevel> {
        SimdLevel::ALL
            .into_iter()
            .find(|l| l.name().eq_ignore_ascii_case(name.trim()))
            .ok_or_else(|| Error::InvalidParameter {
                what: "RKHS_FORCE_BUILD",
                message: format!("unknown build {name:?}; expected baseline, avx2 or avx512"),
            })
    }

    /// Whether this CPU can run the build.
    pub fn is_supported(self) -> bool {
        match self {
            SimdLevel::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Avx512 => {
                SimdLevel::Avx2.is_supported()
                    && std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("avx512vl")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The widest level this CPU supports.
    pub fn detected() -> SimdLevel {
        SimdLevel::supported().last().unwrap_or(SimdLevel::Baseline)
    }

    /// The levels this CPU supports, from the most portable to the widest (always starting
    /// with [`SimdLevel::Baseline`]).
    pub fn supported() -> impl DoubleEndedIterator<Item = SimdLevel> {
        SimdLevel::ALL.into_iter().filter(|l| l.is_supported())
    }

    /// The level forced by the environment variable `RKHS_FORCE_BUILD`, if it is set and not
    /// empty.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when the variable names no build, or a build this CPU cannot
    /// run. The dispatch ignores such a setting and takes [`SimdLevel::detected`]; call this to
    /// report it.
    pub fn from_env() -> Result<Option<SimdLevel>> {
        let Some(value) = std::env::var_os(FORCE_BUILD_VAR) else {
            return Ok(None);
        };
        let value = value.to_string_lossy();
        if value.trim().is_empty() {
            return Ok(None);
        }
        let level = SimdLevel::parse(&value)?;
        if !level.is_supported() {
            return Err(Error::InvalidParameter {
                what: "RKHS_FORCE_BUILD",
                message: format!("this CPU cannot run the {} build", level.name()),
            });
        }
        Ok(Some(level))
    }

    /// The level the dispatched loops take: `RKHS_FORCE_BUILD` if it names a build this CPU
    /// can run, else [`SimdLevel::detected`]. Fixed at the first call.
    pub fn active() -> SimdLevel {
        #[cfg(test)]
        if let Some(l) = FORCED.with(std::cell::Cell::get) {
            return l;
        }
        match ACTIVE.load(Ordering::Relaxed) {
            UNSET => {
                let l = SimdLevel::from_env()
                    .ok()
                    .flatten()
                    .unwrap_or_else(SimdLevel::detected);
                ACTIVE.store(l as u8, Ordering::Relaxed);
                l
            }
            v => SimdLevel::ALL[usize::from(v)],
        }
    }
}

impl std::fmt::Display for SimdLevel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

const UNSET: u8 = u8::MAX;
static ACTIVE: AtomicU8 = AtomicU8::new(UNSET);

#[cfg(test)]
thread_local! {
    static FORCED: std::cell::Cell<Option<SimdLevel>> = const { std::cell::Cell::new(None) };
    static RAN: std::cell::Cell<Option<SimdLevel>> = const { std::cell::Cell::new(None) };
}

/// Runs `f` with every dispatched function of the crate taking the build `level` on this
/// thread (test builds only). `level` must be supported by the CPU.
#[cfg(test)]
pub(crate) fn with_level<R>(level: SimdLevel, f: impl FnOnce() -> R) -> R {
    assert!(level.is_supported(), "{level} is not supported here");
    struct Reset(Option<SimdLevel>);
    impl Drop for Reset {
        fn drop(&mut self) {
            FORCED.with(|c| c.set(self.0));
        }
    }
    let _reset = Reset(FORCED.with(|c| c.replace(Some(level))));
    f()
}

/// Records that a dispatched function ran its `level` build (test builds only).
#[cfg(test)]
#[inline]
pub(crate) fn note_ran(level: SimdLevel) {
    RAN.with(|c| c.set(Some(level)));
}

/// The build the last dispatched call on this thread ran, and forgets it (test builds only).
#[cfg(test)]
pub(crate) fn take_ran() -> Option<SimdLevel> {
    RAN.with(std::cell::Cell::take)
}

/// Defines a function whose body is compiled three times, for AVX-512, for AVX2 + FMA and for
/// the baseline target, and calls the build of [`SimdLevel::active`]. All builds perform the
/// same IEEE operations in the same order (see the module docs), so they return the same bits.
///
/// A second form, `fn name<const B: usize = [baseline, avx2, avx512]>(..)`, gives the body a
/// constant with one value per build (a block size chosen per vector width); it must not change
/// the results, only the speed.
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $crate::simd::multiversion! {
            $(#[$m])* $vis fn $name<const _UNUSED: usize = [0, 0, 0]>($($arg: $ty),*) $(-> $ret)? $body
        }
    };
    ($(#[$m:meta])* $vis:vis fn $name:ident<const $c:ident: usize = [$base:expr, $avx2:expr, $avx512:expr]>($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            #[allow(non_upper_case_globals)]
            fn inner<const $c: usize>($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl,avx2,fma")]
                fn avx512($($arg: $ty),*) $(-> $ret)? {
                    inner::<{ $avx512 }>($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    inner::<{ $avx2 }>($($arg),*)
                }
                match $crate::simd::SimdLevel::active() {
                    $crate::simd::SimdLevel::Avx512 => {
                        #[cfg(test)]
                        $crate::simd::note_ran($crate::simd::SimdLevel::Avx512);
                        // SAFETY: the active level is always one the CPU supports.
                        return unsafe { avx512($($arg),*) };
                    }
                    $crate::simd::SimdLevel::Avx2 => {
                        #[cfg(test)]
                        $crate::simd::note_ran($crate::simd::SimdLevel::Avx2);
                        // SAFETY: the active level is always one the CPU supports.
                        return unsafe { avx2($($arg),*) };
                    }
                    $crate::simd::SimdLevel::Baseline => {}
                }
            }
            #[cfg(test)]
            $crate::simd::note_ran($crate::simd::SimdLevel::Baseline);
            inner::<{ $base }>($($arg),*)
        }
    };
}
pub(crate) use multiversion;
