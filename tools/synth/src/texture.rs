//! Materials: a base colour modulated by a procedural, tileable value-noise texture. The noise
//! is band-limited to features of `feature_m` metres and up, so a surface seen from ~1 m has
//! texture at the scale of a few pixels everywhere: what a stereo matcher needs.

use crate::error::{Result, invalid};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Texels per tile side (a power of two, so wrapping is a mask).
pub const TILE: usize = 256;
/// Octaves of value noise: lattice cells of 2, 4, 8, 16, 32 texels.
const OCTAVES: usize = 5;

/// Procedural texture parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TextureSpec {
    /// Size of the finest features (m).
    pub feature_m: f64,
    /// Modulation depth in 0..=1: the albedo varies by ±`contrast`.
    pub contrast: f64,
    /// Seed of the pattern; 0 derives one from the material name.
    pub seed: u64,
}

impl Default for TextureSpec {
    fn default() -> Self {
        TextureSpec {
            feature_m: 0.004,
            contrast: 0.6,
            seed: 0,
        }
    }
}

/// A material as written in an object file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    pub name: String,
    /// Linear RGB albedo in 0..=1.
    pub color: [f64; 3],
    #[serde(default)]
    pub texture: TextureSpec,
}

impl MaterialSpec {
    pub fn validate(&self, path: &Path, field: &str) -> Result<()> {
        if self.color.iter().any(|c| !(0.0..=1.0).contains(c)) {
            return Err(invalid(
                path,
                format!("{field}.color"),
                format!("components must be in 0..=1, got {:?}", self.color),
            ));
        }
        let t = &self.texture;
        if !(t.feature_m.is_finite() && t.feature_m > 0.0) {
            return Err(invalid(
                path,
                format!("{field}.texture.feature_m"),
                format!("must be > 0 m, got {}", t.feature_m),
            ));
        }
        if !(0.0..=1.0).contains(&t.contrast) {
            return Err(invalid(
                path,
                format!("{field}.texture.contrast"),
                format!("must be in 0..=1, got {}", t.contrast),
            ));
        }
        Ok(())
    }
}

/// A material ready for shading: colour and a tile of albedo factors.
#[derive(Debug, Clone)]
pub struct Material {
    pub name: String,
    pub color: [f32; 3],
    /// Tile texel size (m) at level 0.
    pub texel_m: f32,
    /// Mip pyramid of albedo factors around 1: level l is `(TILE >> l)²`, 2x2 box-filtered,
    /// so a surface seen from afar is integrated over the pixel as a camera does, instead of
    /// aliasing (which would make the two eyes see different values at the same point).
    pub mips: Vec<Vec<f32>>,
    /// 1 / texel size (1/m) per mip level.
    pub inv_texel: Vec<f32>,
}

fn hash64(mut x: u64) -> u64 {
    // splitmix64 finaliser
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

fn name_seed(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

impl Material {
    pub fn new(spec: &MaterialSpec) -> Material {
        let seed = if spec.texture.seed == 0 {
            name_seed(&spec.name)
        } else {
            spec.texture.seed
        };
        let mips = mip_pyramid(noise_tile(seed, spec.texture.contrast as f32));
        let texel_m = (spec.texture.feature_m / 2.0) as f32;
        let inv_texel = (0..mips.len())
            .map(|l| 1.0 / (texel_m * (1u32 << l) as f32))
            .collect();
        Material {
            name: spec.name.clone(),
            color: spec.color.map(|c| c as f32),
            texel_m,
            mips,
            inv_texel,
        }
    }

    /// Albedo at surface coordinates `uv` (m) for a pixel footprint of `footprint_m` metres on
    /// the surface: trilinear (bilinear in the two nearest mip levels), wrapping.
    #[inline]
    pub fn albedo(&self, uv: [f32; 2], footprint_m: f32) -> [f32; 3] {
        self.albedo_at_lod(
            uv,
            fast_log2(footprint_m.max(1e-9)) - fast_log2(self.texel_m),
        )
    }

    /// [`Material::albedo`] at mip level `lod` (log2 of the footprint in level-0 texels).
    #[inline(always)]
    pub fn albedo_at_lod(&self, uv: [f32; 2], lod: f32) -> [f32; 3] {
        let top = (self.mips.len() - 1) as f32;
        let lod = lod.clamp(0.0, top);
        let l0 = lod as usize; // lod >= 0: truncation is floor
        let t = lod - l0 as f32;
        let mut f = self.sample(l0, uv);
        if t > 0.0 && l0 + 1 < self.mips.len() {
            f += t * (self.sample(l0 + 1, uv) - f);
        }
        self.color.map(|c| c * f)
    }

    #[inline(always)]
    fn sample(&self, level: usize, uv: [f32; 2]) -> f32 {
        let size = TILE >> level;
        let inv_texel = self.inv_texel[level];
        let (x0, fx) = split(uv[0] * inv_texel - 0.5);
        let (y0, fy) = split(uv[1] * inv_texel - 0.5);
        let m = size - 1;
        let (x0, y0) = ((x0 as usize) & m, (y0 as usize) & m);
        let (x1, y1) = ((x0 + 1) & m, (y0 + 1) & m);
        let t = &self.mips[level];
        let a = t[y0 * size + x0] + fx * (t[y0 * size + x1] - t[y0 * size + x0]);
        let b = t[y1 * size + x0] + fx * (t[y1 * size + x1] - t[y1 * size + x0]);
        a + fy * (b - a)
    }
}

/// Integer floor and fraction without a libm call (the baseline x86-64 target has no `roundss`).
#[inline]
fn split(x: f32) -> (i64, f32) {
    let i = x as i64;
    let i = if (i as f32) > x { i - 1 } else { i };
    (i, x - i as f32)
}

/// log2 of a positive finite `x` to about 0.01: exponent bits plus a quadratic in the mantissa
/// (mip selection needs no more).
#[inline]
pub fn fast_log2(x: f32) -> f32 {
    let b = x.to_bits();
    let e = ((b >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((b & 0x007f_ffff) | 0x3f80_0000) - 1.0;
    e as f32 + m * (1.346_57 - 0.346_57 * m)
}

/// Levels of 2x2 box filtering down to 4x4 texels.
pub fn mip_pyramid(tile: Vec<f32>) -> Vec<Vec<f32>> {
    let mut levels = vec![tile];
    let mut size = TILE;
    while size > 4 {
        let half = size / 2;
        let prev = &levels[levels.len() - 1];
        let next: Vec<f32> = (0..half * half)
            .map(|i| {
                let (x, y) = (2 * (i % half), 2 * (i / half));
                0.25 * (prev[y * size + x]
                    + prev[y * size + x + 1]
                    + prev[(y + 1) * size + x]
                    + prev[(y + 1) * size + x + 1])
            })
            .collect();
        levels.push(next);
        size = half;
    }
    levels
}

/// Periodic multi-octave value noise, normalised to mean 1 and range 1 ± `contrast`.
pub fn noise_tile(seed: u64, contrast: f32) -> Vec<f32> {
    let mut acc = vec![0f32; TILE * TILE];
    let mut weight = 1.0f32;
    for o in 0..OCTAVES {
        let cell = 2usize << o;
        let period = TILE / cell;
        let lattice: Vec<f32> = (0..period * period)
            .map(|i| {
                (hash64(seed ^ hash64((o as u64) << 40 | i as u64)) >> 40) as f32
                    / (1u64 << 24) as f32
            })
            .collect();
        for y in 0..TILE {
            let (gy, fy) = (y / cell, (y % cell) as f32 / cell as f32);
            let sy = fy * fy * (3.0 - 2.0 * fy);
            for x in 0..TILE {
                let (gx, fx) = (x / cell, (x % cell) as f32 / cell as f32);
                let sx = fx * fx * (3.0 - 2.0 * fx);
                let l = |i: usize, j: usize| lattice[(j % period) * period + (i % period)];
                let a = l(gx, gy) + sx * (l(gx + 1, gy) - l(gx, gy));
                let b = l(gx, gy + 1) + sx * (l(gx + 1, gy + 1) - l(gx, gy + 1));
                acc[y * TILE + x] += weight * (a + sy * (b - a));
            }
        }
        // Finer octaves dominate slightly less than 1/f: fine detail is what stereo needs.
        weight *= 0.75;
    }
    let n = acc.len() as f32;
    let mean = acc.iter().sum::<f32>() / n;
    let sd = (acc.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / n)
        .sqrt()
        .max(1e-6);
    acc.iter()
        .map(|v| 1.0 + contrast * ((v - mean) / (2.0 * sd)).clamp(-1.0, 1.0))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tile_has_contrast_and_wraps_smoothly() {
        let t = noise_tile(7, 0.5);
        let (lo, hi) = t
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(
            lo >= 0.5 - 1e-6 && hi <= 1.5 + 1e-6 && hi - lo > 0.6,
            "{lo} {hi}"
        );
        // Periodic: the step across the wrap is no larger than steps inside the tile.
        let max_step_inside = (0..TILE - 1)
            .map(|x| (t[x + 1] - t[x]).abs())
            .fold(0.0, f32::max);
        assert!((t[0] - t[TILE - 1]).abs() <= max_step_inside + 1e-6);
        assert_ne!(noise_tile(8, 0.5), t);
    }

    #[test]
    fn fast_log2_is_close() {
        for x in [1e-4f32, 0.003, 0.5, 1.0, 1.7, 3.0, 1000.0] {
            assert!((fast_log2(x) - x.log2()).abs() < 0.01, "{x}");
        }
        assert_eq!(split(-1.25), (-2, 0.75));
        assert_eq!(split(2.5), (2, 0.5));
    }

    #[test]
    fn albedo_is_the_colour_times_the_tile() {
        let m = Material::new(&MaterialSpec {
            name: "x".into(),
            color: [0.5, 0.25, 1.0],
            texture: TextureSpec::default(),
        });
        let a = m.albedo([0.0101, 0.0203], 0.0);
        assert!((a[0] / a[2] - 0.5).abs() < 1e-5 && (a[1] / a[2] - 0.25).abs() < 1e-5);
        // Wrapping: one tile period further gives the same albedo.
        let p = TILE as f32 * m.texel_m;
        let b = m.albedo([0.0101 + p, 0.0203 - p], 0.0);
        // Seen from far away, the texture averages out to the colour.
        let far = m.albedo([0.0101, 0.0203], 10.0);
        assert!((far[2] - 1.0).abs() < 0.1, "{far:?}");
        assert!((a[2] - b[2]).abs() < 1e-3, "{a:?} {b:?}");
    }
}
