//! Saxena et al.'s per-pixel grasp-point features (paper IV-A), computed only where they are
//! needed: the filter bank runs densely on the crop (three scales), the patch energies are box
//! sums of its responses, and a pixel's feature vector gathers the energies of its patch and the
//! neighbouring patches at each scale. Only the pixels of the search region R are gathered.
//!
//! The bank (17 filters, on YCbCr): the 9 Laws masks `a ⊗ b` with `a, b ∈ {L3, E3, S3}`
//! (`L3 = [1 2 1]`, `E3 = [-1 0 1]`, `S3 = [-1 2 -1]`) on Y; local averages (`L3 ⊗ L3`) on Cb and
//! Cr; the 6 Nevatia–Babu 5x5 oriented edge masks (0° to 150°) on Y. A patch is 3x3 pixels of
//! its scale (scale s halves the crop s times), its energies the sums of |response| and
//! response² over it; neighbours are the patches one patch away.
//!
//! [`FeatureSpec::saxena`] is Saxena's 459 values (17 filters × 3 scales × the patch and its 8
//! neighbours, squared energy); smaller specs choose filters, energies and neighbourhoods.

use serde::{Deserialize, Serialize};

/// Number of filters in the bank.
pub const FILTER_COUNT: usize = 17;

/// The filters' names, in bank order (the indices of [`FeatureSpec::filters`]).
pub const FILTER_NAMES: [&str; FILTER_COUNT] = [
    "laws_l3l3",
    "laws_l3e3",
    "laws_l3s3",
    "laws_e3l3",
    "laws_e3e3",
    "laws_e3s3",
    "laws_s3l3",
    "laws_s3e3",
    "laws_s3s3",
    "avg_cb",
    "avg_cr",
    "nb_0",
    "nb_30",
    "nb_60",
    "nb_90",
    "nb_120",
    "nb_150",
];

const L3: [f32; 3] = [1.0, 2.0, 1.0];
const E3: [f32; 3] = [-1.0, 0.0, 1.0];
const S3: [f32; 3] = [-1.0, 2.0, -1.0];

/// Nevatia–Babu 5x5 masks (row-major, /100), 0°, 30°, ..., 150°.
const NEVATIA_BABU: [[i8; 25]; 6] = [
    [
        -100, -100, 0, 100, 100, -100, -100, 0, 100, 100, -100, -100, 0, 100, 100, -100, -100, 0,
        100, 100, -100, -100, 0, 100, 100,
    ],
    [
        -100, 32, 100, 100, 100, -100, -78, 92, 100, 100, -100, -100, 0, 100, 100, -100, -100, -92,
        78, 100, -100, -100, -100, -32, 100,
    ],
    [
        100, 100, 100, 100, 100, -32, 78, 100, 100, 100, -100, -92, 0, 92, 100, -100, -100, -100,
        -78, 32, -100, -100, -100, -100, -100,
    ],
    [
        100, 100, 100, 100, 100, 100, 100, 100, 100, 100, 0, 0, 0, 0, 0, -100, -100, -100, -100,
        -100, -100, -100, -100, -100, -100,
    ],
    [
        100, 100, 100, 100, 100, 100, 100, 100, 78, -32, 100, 92, 0, -92, -100, 32, -78, -100,
        -100, -100, -100, -100, -100, -100, -100,
    ],
    [
        100, 100, 100, 32, -100, 100, 100, 92, -78, -100, 100, 100, 0, -100, -100, 100, 78, -92,
        -100, -100, 100, -32, -100, -100, -100,
    ],
];

/// How a patch's responses are summed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Energy {
    /// Sum of |response|.
    Absolute,
    /// Sum of response².
    Squared,
}

/// Which patches around a pixel contribute.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Neighbourhood {
    /// The pixel's patch only.
    Centre,
    /// The patch and its 4 edge neighbours.
    Cross,
    /// The patch and its 8 neighbours (Saxena's).
    Grid,
}

impl Neighbourhood {
    /// Patch offsets (in patches) around the centre.
    pub fn offsets(self) -> &'static [(i32, i32)] {
        const GRID: [(i32, i32); 9] = [
            (0, 0),
            (-1, -1),
            (0, -1),
            (1, -1),
            (-1, 0),
            (1, 0),
            (-1, 1),
            (0, 1),
            (1, 1),
        ];
        const CROSS: [(i32, i32); 5] = [(0, 0), (0, -1), (-1, 0), (1, 0), (0, 1)];
        match self {
            Neighbourhood::Centre => &GRID[..1],
            Neighbourhood::Cross => &CROSS,
            Neighbourhood::Grid => &GRID,
        }
    }
}

/// Which features a model uses; stored with the model.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FeatureSpec {
    /// Filter indices into [`FILTER_NAMES`], ascending.
    pub filters: Vec<u8>,
    /// Energies per filter and patch.
    pub energies: Vec<Energy>,
    /// Scales (1 to 3): the crop, then halved, then halved again.
    pub scales: u8,
    /// Patches per scale.
    pub neighbourhood: Neighbourhood,
    /// Square roots of the energies: a linear classifier then sees contrast rather than its
    /// square, whose heavy tail a few strong edges dominate.
    #[serde(default)]
    pub sqrt: bool,
}

/// A spec that cannot be computed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("feature spec: {0}")]
pub struct SpecError(pub String);

impl FeatureSpec {
    /// Saxena's full vector: 17 filters × 3 scales × 9 patches, squared energy = 459 values.
    pub fn saxena() -> Self {
        FeatureSpec {
            filters: (0..FILTER_COUNT as u8).collect(),
            energies: vec![Energy::Squared],
            scales: 3,
            neighbourhood: Neighbourhood::Grid,
            sqrt: false,
        }
    }

    /// Values per energy map pixel: filters × energies.
    pub fn channels(&self) -> usize {
        self.filters.len() * self.energies.len()
    }

    /// Length of a feature vector.
    pub fn len(&self) -> usize {
        self.channels() * self.scales as usize * self.neighbourhood.offsets().len()
    }

    /// Whether the vector is empty (never for a valid spec).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Checks indices, order and counts.
    pub fn validate(&self) -> Result<(), SpecError> {
        if self.filters.is_empty() || self.energies.is_empty() {
            return Err(SpecError("needs at least one filter and one energy".into()));
        }
        if !self.filters.windows(2).all(|w| w[0] < w[1]) {
            return Err(SpecError("filters must be ascending and distinct".into()));
        }
        if let Some(f) = self.filters.iter().find(|&&f| f as usize >= FILTER_COUNT) {
            return Err(SpecError(format!(
                "filter {f} is not in the 17-filter bank"
            )));
        }
        if !(1..=3).contains(&self.scales) {
            return Err(SpecError(format!(
                "scales = {}, expected 1 to 3",
                self.scales
            )));
        }
        Ok(())
    }

    /// Names of the vector's entries, in order (`scale/patch/filter/energy`).
    pub fn names(&self) -> Vec<String> {
        let mut out = Vec::with_capacity(self.len());
        for s in 0..self.scales {
            for (dx, dy) in self.neighbourhood.offsets() {
                for &f in &self.filters {
                    for e in &self.energies {
                        let e = match e {
                            Energy::Absolute => "abs",
                            Energy::Squared => "sq",
                        };
                        out.push(format!(
                            "s{s}/{dx:+}{dy:+}/{}/{e}",
                            FILTER_NAMES[f as usize]
                        ));
                    }
                }
            }
        }
        out
    }
}

/// Side of a patch in pixels of its scale.
const PATCH: i32 = 3;

/// Per-scale energy maps of a crop, ready for gathering at any pixel.
#[derive(Debug, Default)]
pub struct FeatureMaps {
    spec: Option<FeatureSpec>,
    /// Per scale: (width, height, interleaved maps: `channels` values per pixel).
    scales: Vec<(usize, usize, Vec<f32>)>,
    planes: [Vec<f32>; 3],
    small: [Vec<f32>; 3],
    response: Vec<f32>,
    tmp: Vec<f32>,
}

impl FeatureMaps {
    /// Computes the energy maps of a crop of `width x height` from its Y, Cb, Cr planes.
    pub fn compute(
        &mut self,
        spec: &FeatureSpec,
        width: usize,
        height: usize,
        y: &[f32],
        cb: &[f32],
        cr: &[f32],
    ) {
        self.spec = Some(spec.clone());
        self.scales
            .resize_with(spec.scales as usize, Default::default);
        for (p, src) in self.planes.iter_mut().zip([y, cb, cr]) {
            p.clear();
            p.extend_from_slice(src);
        }
        let (mut w, mut h) = (width, height);
        let channels = spec.channels();
        for s in 0..spec.scales as usize {
            if s > 0 {
                for (p, small) in self.planes.iter_mut().zip(self.small.iter_mut()) {
                    halve(p, w, h, small);
                    std::mem::swap(p, small);
                }
                w = w.div_ceil(2);
                h = h.div_ceil(2);
            }
            let (sw, sh, maps) = &mut self.scales[s];
            (*sw, *sh) = (w, h);
            maps.clear();
            maps.resize(w * h * channels, 0.0);
            for (k, &f) in spec.filters.iter().enumerate() {
                filter(
                    f as usize,
                    &self.planes,
                    w,
                    h,
                    &mut self.tmp,
                    &mut self.response,
                );
                for (e_i, e) in spec.energies.iter().enumerate() {
                    let c = k * spec.energies.len() + e_i;
                    energy_box(&self.response, w, h, *e, &mut self.tmp, maps, channels, c);
                }
            }
            if spec.sqrt {
                maps.iter_mut().for_each(|v| *v = v.sqrt());
            }
        }
    }

    /// The feature vector of crop pixel (x, y), appended to `out`.
    pub fn gather(&self, x: usize, y: usize, out: &mut Vec<f32>) {
        let spec = self.spec.as_ref().expect("compute before gather");
        let c = spec.channels();
        for (s, (w, h, maps)) in self.scales.iter().enumerate() {
            let (cx, cy) = ((x >> s) as i32, (y >> s) as i32);
            for &(dx, dy) in spec.neighbourhood.offsets() {
                let px = (cx + dx * PATCH).clamp(0, *w as i32 - 1) as usize;
                let py = (cy + dy * PATCH).clamp(0, *h as i32 - 1) as usize;
                let at = (py * w + px) * c;
                out.extend_from_slice(&maps[at..at + c]);
            }
        }
    }

    /// `w · x` of pixel (x, y)'s features without building the vector (`w` in gather order).
    pub fn dot(&self, x: usize, y: usize, weights: &[f32]) -> f32 {
        let spec = self.spec.as_ref().expect("compute before dot");
        let c = spec.channels();
        let mut acc = 0.0f32;
        let mut wi = 0;
        for (s, (w, h, maps)) in self.scales.iter().enumerate() {
            let (cx, cy) = ((x >> s) as i32, (y >> s) as i32);
            for &(dx, dy) in spec.neighbourhood.offsets() {
                let px = (cx + dx * PATCH).clamp(0, *w as i32 - 1) as usize;
                let py = (cy + dy * PATCH).clamp(0, *h as i32 - 1) as usize;
                let at = (py * w + px) * c;
                acc += maps[at..at + c]
                    .iter()
                    .zip(&weights[wi..wi + c])
                    .map(|(a, b)| a * b)
                    .sum::<f32>();
                wi += c;
            }
        }
        acc
    }
}

/// 2x2 box downsampling (the last odd row or column is averaged with itself).
fn halve(src: &[f32], w: usize, h: usize, out: &mut Vec<f32>) {
    let (w2, h2) = (w.div_ceil(2), h.div_ceil(2));
    out.clear();
    out.resize(w2 * h2, 0.0);
    for y in 0..h2 {
        let (r0, r1) = (2 * y, (2 * y + 1).min(h - 1));
        for x in 0..w2 {
            let (c0, c1) = (2 * x, (2 * x + 1).min(w - 1));
            out[y * w2 + x] =
                0.25 * (src[r0 * w + c0] + src[r0 * w + c1] + src[r1 * w + c0] + src[r1 * w + c1]);
        }
    }
}

/// Response of bank filter `f` on the planes (replicated borders) into `out`.
fn filter(
    f: usize,
    planes: &[Vec<f32>; 3],
    w: usize,
    h: usize,
    tmp: &mut Vec<f32>,
    out: &mut Vec<f32>,
) {
    out.clear();
    out.resize(w * h, 0.0);
    match f {
        0..=8 => {
            let rows = [L3, E3, S3];
            separable3(&planes[0], w, h, rows[f / 3], rows[f % 3], tmp, out);
        }
        9 | 10 => {
            separable3(&planes[f - 8], w, h, L3, L3, tmp, out);
            out.iter_mut().for_each(|v| *v *= 1.0 / 16.0);
        }
        _ => conv5(&planes[0], w, h, &NEVATIA_BABU[f - 11], out),
    }
}

/// `vertical ⊗ horizontal` 3-tap filter with replicated borders.
fn separable3(
    src: &[f32],
    w: usize,
    h: usize,
    vertical: [f32; 3],
    horizontal: [f32; 3],
    tmp: &mut Vec<f32>,
    out: &mut [f32],
) {
    tmp.clear();
    tmp.resize(w * h, 0.0);
    for y in 0..h {
        let row = &src[y * w..(y + 1) * w];
        let t = &mut tmp[y * w..(y + 1) * w];
        for x in 0..w {
            let l = row[x.saturating_sub(1)];
            let r = row[(x + 1).min(w - 1)];
            t[x] = horizontal[0] * l + horizontal[1] * row[x] + horizontal[2] * r;
        }
    }
    for y in 0..h {
        let (a, b, c) = (y.saturating_sub(1), y, (y + 1).min(h - 1));
        let (ra, rb, rc) = (
            &tmp[a * w..(a + 1) * w],
            &tmp[b * w..(b + 1) * w],
            &tmp[c * w..(c + 1) * w],
        );
        let o = &mut out[y * w..(y + 1) * w];
        for x in 0..w {
            o[x] = vertical[0] * ra[x] + vertical[1] * rb[x] + vertical[2] * rc[x];
        }
    }
}

/// A 5x5 mask (/100) with replicated borders.
fn conv5(src: &[f32], w: usize, h: usize, mask: &[i8; 25], out: &mut [f32]) {
    for y in 0..h {
        let rows: [usize; 5] = std::array::from_fn(|k| (y + k).saturating_sub(2).min(h - 1));
        let o = &mut out[y * w..(y + 1) * w];
        for (x, o) in o.iter_mut().enumerate() {
            let xs: [usize; 5] = std::array::from_fn(|k| (x + k).saturating_sub(2).min(w - 1));
            let mut acc = 0.0;
            for (ky, &ry) in rows.iter().enumerate() {
                let r = &src[ry * w..(ry + 1) * w];
                for (kx, &cx) in xs.iter().enumerate() {
                    acc += mask[ky * 5 + kx] as f32 * r[cx];
                }
            }
            *o = acc * 0.01;
        }
    }
}

/// 3x3 box sum of |r| or r² into channel `c` of the interleaved maps.
#[allow(clippy::too_many_arguments)]
fn energy_box(
    r: &[f32],
    w: usize,
    h: usize,
    e: Energy,
    tmp: &mut Vec<f32>,
    maps: &mut [f32],
    channels: usize,
    c: usize,
) {
    let energy = |v: f32| match e {
        Energy::Absolute => v.abs(),
        Energy::Squared => v * v,
    };
    // Horizontal sums of the energies straight from the responses, then vertical into the maps.
    tmp.clear();
    tmp.resize(w * h, 0.0);
    for y in 0..h {
        let (row, t) = (&r[y * w..(y + 1) * w], &mut tmp[y * w..(y + 1) * w]);
        for x in 0..w {
            t[x] =
                energy(row[x.saturating_sub(1)]) + energy(row[x]) + energy(row[(x + 1).min(w - 1)]);
        }
    }
    for y in 0..h {
        let (a, b, cc) = (y.saturating_sub(1), y, (y + 1).min(h - 1));
        for x in 0..w {
            maps[(y * w + x) * channels + c] = tmp[a * w + x] + tmp[b * w + x] + tmp[cc * w + x];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saxena_has_459_values_and_names() {
        let s = FeatureSpec::saxena();
        s.validate().unwrap();
        assert_eq!(s.len(), 459);
        assert_eq!(s.names().len(), 459);
        assert!(
            FeatureSpec {
                scales: 4,
                ..FeatureSpec::saxena()
            }
            .validate()
            .is_err()
        );
        assert!(
            FeatureSpec {
                filters: vec![3, 2],
                ..FeatureSpec::saxena()
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn nevatia_babu_masks_are_zero_mean_and_oriented() {
        for m in &NEVATIA_BABU {
            assert_eq!(m.iter().map(|&v| v as i32).sum::<i32>(), 0);
        }
        // A vertical step (dark left, bright right) excites the 0° mask most, the 90° not at all.
        let (w, h) = (12, 12);
        let y: Vec<f32> = (0..w * h)
            .map(|i| if i % w >= 6 { 1.0 } else { 0.0 })
            .collect();
        let planes = [y.clone(), vec![0.0; w * h], vec![0.0; w * h]];
        let (mut tmp, mut out) = (vec![], vec![]);
        let at = 6 * w + 6;
        filter(11, &planes, w, h, &mut tmp, &mut out);
        let r0 = out[at];
        filter(14, &planes, w, h, &mut tmp, &mut out);
        let r90 = out[at];
        assert!(r0 > 9.0 && r90.abs() < 1e-6, "{r0} {r90}");
    }

    #[test]
    fn gather_and_dot_agree() {
        let (w, h) = (40, 30);
        let y: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 11) as f32 / 11.0).collect();
        let cb: Vec<f32> = (0..w * h).map(|i| ((i * 7) % 5) as f32 / 20.0).collect();
        let spec = FeatureSpec::saxena();
        let mut maps = FeatureMaps::default();
        maps.compute(&spec, w, h, &y, &cb, &cb);
        let mut v = vec![];
        maps.gather(17, 9, &mut v);
        assert_eq!(v.len(), 459);
        let weights: Vec<f32> = (0..459).map(|k| (k % 7) as f32 - 3.0).collect();
        let direct: f32 = v.iter().zip(&weights).map(|(a, b)| a * b).sum();
        let fused = maps.dot(17, 9, &weights);
        assert!((direct - fused).abs() <= 1e-3 * direct.abs().max(1.0));
        // A flat image has zero energy everywhere but in the local averages.
        let flat = vec![0.5; w * h];
        maps.compute(&spec, w, h, &flat, &flat, &flat);
        v.clear();
        maps.gather(0, 0, &mut v);
        for (name, val) in spec.names().iter().zip(&v) {
            if name.contains("laws_l3l3") || name.contains("avg_") {
                assert!(*val > 0.0, "{name}");
            } else {
                assert!(val.abs() < 1e-6, "{name} = {val}");
            }
        }
    }
}
