//! Run-time choice of the instruction set: [`Isa::detect`] reads the CPU's features once per
//! matcher, and the functions here route each kernel to its AVX-512, AVX2 or baseline build.
//!
//! The AVX2 builds are the portable kernels compiled again inside `#[target_feature]` wrappers
//! (the auto-vectoriser then uses 256-bit lanes); the AVX-512 builds are the explicit row
//! kernels of [`crate::avx512`]. Every build gives the same bits.

use crate::census;
use crate::sweep::{Ctx, Stripe, sweep_stripe};

/// Which instruction set the kernels were compiled for at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512 (F, BW, VL, VBMI, VPOPCNTDQ).
    Avx512,
    /// AVX2 + POPCNT.
    Avx2,
    /// Whatever the build target provides.
    Baseline,
}

impl Isa {
    /// The best instruction set of this CPU.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512bw")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512vpopcntdq")
                && std::arch::is_x86_feature_detected!("avx512vbmi")
                && std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("popcnt")
            {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("popcnt")
            {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }

    /// Whether this CPU can run the kernels built for `self`.
    pub fn is_available(self) -> bool {
        let best = Isa::detect();
        match self {
            Isa::Baseline => true,
            Isa::Avx2 => best != Isa::Baseline,
            Isa::Avx512 => best == Isa::Avx512,
        }
    }
}

/// Census descriptors of padded rows `y0..y1` ([`census::census_rows`]).
pub(crate) fn census_rows(
    isa: Isa,
    pad: &[u8],
    cen: &[u8],
    w: usize,
    y0: usize,
    y1: usize,
    planes: &mut [u8],
    out: &mut [u64],
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx512` is only selected when the CPU reports these features.
        Isa::Avx512 => unsafe { crate::avx512::census_rows(pad, cen, w, y0, y1, planes, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only selected when the CPU reports AVX2 and POPCNT.
        Isa::Avx2 => unsafe { census_avx2(pad, cen, w, y0, y1, planes, out) },
        _ => census::census_rows(pad, cen, w, y0, y1, planes, out),
    }
}

/// The aggregation sweep of one stripe ([`sweep_stripe`]; the AVX-512 one when `dint` allows).
pub(crate) fn stripe(isa: Isa, st: &mut Stripe, ctx: &Ctx, out: &mut [f32], ok: &mut [u8]) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx512` is only selected when the CPU reports these features.
        Isa::Avx512 => unsafe { stripe_avx512(st, ctx, out, ok) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only selected when the CPU reports AVX2 and POPCNT.
        Isa::Avx2 => unsafe { stripe_avx2(st, ctx, out, ok) },
        _ => sweep_stripe::<false, false>(st, ctx, out, ok),
    }
}

/// NaN-aware 3x3 median of output rows `y0..y1` ([`crate::refine::median3x3_keys_rows`]).
pub(crate) fn median_rows(
    isa: Isa,
    keys: &[u32],
    src: &[f32],
    w: usize,
    h: usize,
    y0: usize,
    y1: usize,
    out: &mut [f32],
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: only selected when the CPU reports AVX2 (and AVX-512 for `Avx512`).
        Isa::Avx512 | Isa::Avx2 => unsafe { median_avx2(keys, src, w, h, y0, y1, out) },
        _ => crate::refine::median3x3_keys_rows(keys, src, w, h, y0, y1, out),
    }
}

/// Invalidates rows `y0..y1` inside saturated / black plateaus
/// ([`crate::refine::invalidate_saturated_rows`]).
pub(crate) fn saturated_rows(
    isa: Isa,
    pad: &[u8],
    w: usize,
    y0: usize,
    y1: usize,
    scratch: &mut [u8],
    out: &mut [f32],
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: only selected when the CPU reports AVX2 (and AVX-512 for `Avx512`).
        Isa::Avx512 => unsafe { crate::avx512::saturated_rows(pad, w, y0, y1, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: only selected when the CPU reports AVX2.
        Isa::Avx2 => unsafe { saturated_avx2(pad, w, y0, y1, scratch, out) },
        _ => crate::refine::invalidate_saturated_rows(pad, w, y0, y1, scratch, out),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn saturated_avx2(
    pad: &[u8],
    w: usize,
    y0: usize,
    y1: usize,
    scratch: &mut [u8],
    out: &mut [f32],
) {
    crate::refine::invalidate_saturated_rows(pad, w, y0, y1, scratch, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn median_avx2(
    keys: &[u32],
    src: &[f32],
    w: usize,
    h: usize,
    y0: usize,
    y1: usize,
    out: &mut [f32],
) {
    crate::refine::median3x3_keys_rows(keys, src, w, h, y0, y1, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt,bmi1,bmi2")]
unsafe fn census_avx2(
    pad: &[u8],
    cen: &[u8],
    w: usize,
    y0: usize,
    y1: usize,
    planes: &mut [u8],
    out: &mut [u64],
) {
    census::census_rows(pad, cen, w, y0, y1, planes, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(
    enable = "avx512f,avx512bw,avx512vl,avx512vbmi,avx512vpopcntdq,avx2,popcnt,bmi1,bmi2"
)]
unsafe fn stripe_avx512(st: &mut Stripe, ctx: &Ctx, out: &mut [f32], ok: &mut [u8]) {
    if crate::avx512::supports(ctx.dint) {
        // SAFETY: same features as this function; `dint` checked.
        unsafe { crate::sweep::sweep_stripe_avx512(st, ctx, out, ok) }
    } else {
        sweep_stripe::<true, true>(st, ctx, out, ok)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt,bmi1,bmi2")]
unsafe fn stripe_avx2(st: &mut Stripe, ctx: &Ctx, out: &mut [f32], ok: &mut [u8]) {
    sweep_stripe::<true, false>(st, ctx, out, ok)
}
