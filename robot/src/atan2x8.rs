//! Eight `atan2` at once, for the IK's arm-angle sweep.
//!
//! The sweep spends a third of its time in libm's scalar `atan2` (six per elbow and arm
//! angle). This is the Cephes arctangent (rational approximation on |t| ≤ tan(π/8), error
//! within a few ulp of libm) written branch-free over 8 lanes, so the compiler turns it into
//! AVX2 code, picked at run time, with a plain build as fallback. (An AVX-512 build made the
//! IK slower here: its 8-lane divisions cost more than they save on 6 used lanes.)

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Lanes of one call.
pub const LANES: usize = 8;

/// `y[i].atan2(x[i])` for 8 lanes, within 1e-15 rad of libm for finite inputs, signed zeros
/// included, except `atan2(±0, −0)`: ±0 here, ±π in libm.
#[inline]
pub fn atan2x8(y: &[f64; LANES], x: &[f64; LANES]) -> [f64; LANES] {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports AVX2 and FMA (checked above)
            return unsafe { atan2x8_avx2(y, x) };
        }
    }
    atan2x8_plain(y, x)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn atan2x8_avx2(y: &[f64; LANES], x: &[f64; LANES]) -> [f64; LANES] {
    atan2x8_plain(y, x)
}

#[inline(always)]
fn atan2x8_plain(y: &[f64; LANES], x: &[f64; LANES]) -> [f64; LANES] {
    // Cephes atan.c: atan(t) = t + t z P(z) / Q(z), z = t², for |t| ≤ 0.66
    const P: [f64; 5] = [
        -8.750_608_600_031_904e-1,
        -1.615_753_718_733_365e1,
        -7.500_855_792_314_705e1,
        -1.228_866_684_490_136e2,
        -6.485_021_904_942_025e1,
    ];
    const Q: [f64; 5] = [
        2.485_846_490_142_306e1,
        1.650_270_098_316_988_5e2,
        4.328_810_604_912_903e2,
        4.853_903_996_359_137e2,
        1.945_506_571_482_614e2,
    ];
    const TAN_PI_8: f64 = 0.414_213_562_373_095_03;
    // low part of π/4, restoring the bits the reduced argument loses
    const PI_4_LO: f64 = 3.061_616_997_868_383e-17;
    let mut out = [0.0; LANES];
    for i in 0..LANES {
        let (ax, ay) = (x[i].abs(), y[i].abs());
        let (lo, hi) = (ax.min(ay), ax.max(ay));
        // t in [0, 1]: atan2 of the octant
        let t = if hi > 0.0 { lo / hi } else { 0.0 };
        let big = t > TAN_PI_8;
        let r = if big { (t - 1.0) / (t + 1.0) } else { t };
        let z = r * r;
        let p = (((P[0] * z + P[1]) * z + P[2]) * z + P[3]) * z + P[4];
        let q = ((((z + Q[0]) * z + Q[1]) * z + Q[2]) * z + Q[3]) * z + Q[4];
        let mut a = r + r * z * p / q;
        a += if big { FRAC_PI_4 + PI_4_LO } else { 0.0 };
        // back from the octant to the full circle
        a = if ay > ax { FRAC_PI_2 - a } else { a };
        a = if x[i] < 0.0 { PI - a } else { a };
        out[i] = if y[i].is_sign_negative() { -a } else { a };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    fn check(y: [f64; LANES], x: [f64; LANES]) -> f64 {
        let got = atan2x8(&y, &x);
        let plain = atan2x8_plain(&y, &x);
        let mut worst = 0.0f64;
        for i in 0..LANES {
            let want = y[i].atan2(x[i]);
            worst = worst
                .max((got[i] - want).abs())
                .max((plain[i] - want).abs());
        }
        worst
    }

    #[test]
    fn agrees_with_libm_over_the_circle() {
        let mut rng = StdRng::seed_from_u64(3);
        let mut worst = 0.0f64;
        for _ in 0..50_000 {
            let mut y = [0.0; LANES];
            let mut x = [0.0; LANES];
            for i in 0..LANES {
                // magnitudes over many decades, every quadrant
                let scale = 10f64.powi(rng.random_range(-12..=3));
                y[i] = rng.random_range(-1.0..1.0) * scale;
                x[i] = rng.random_range(-1.0..1.0) * scale;
            }
            worst = worst.max(check(y, x));
        }
        assert!(worst < 1e-15, "worst {worst:e}");
    }

    #[test]
    fn axes_octant_borders_and_zeros() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let t = 0.414_213_562_373_095_03;
        let cases = [
            (0.0, 1.0),
            (1.0, 0.0),
            (0.0, -1.0),
            (-1.0, 0.0),
            (s, s),
            (-s, -s),
            (t, 1.0),
            (1.0, -t),
            (1e-300, -1.0),
            (-1e-300, -1.0),
            (1.0, 1e-300),
            (0.0, 0.0),
        ];
        for chunk in cases.chunks(LANES) {
            let mut y = [1.0; LANES];
            let mut x = [1.0; LANES];
            for (i, (a, b)) in chunk.iter().enumerate() {
                y[i] = *a;
                x[i] = *b;
            }
            assert!(check(y, x) < 1e-15, "{chunk:?}");
        }
    }
}
