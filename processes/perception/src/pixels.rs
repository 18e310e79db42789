//! Pixel selection (paper IV-A, Fig. 2(c)-(d)): crop the image around C^G, Canny on the crop,
//! the search region R (3x3 windows around edge pixels), the classifier at every pixel of R, and
//! the exact best pair of good points.

use crate::canny::{CannyParams, CannyScratch, canny};
use crate::classifier::FoldedModel;
use crate::crop::{Channels, Crop, Rect, cut, object_rect};
use crate::features::{FeatureMaps, FeatureSpec};
use crate::object::ObjectCloud;
use crate::pair::{AlternativeParams, Candidate, alternatives, assign_hands, select_pair};
use crate::region::edge_windows;
use glam::Vec3;
use serde::Deserialize;

/// Tuning of [`select_pixels`].
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PixelParams {
    /// Pixels added around C^G's bounding rectangle.
    pub margin_px: u32,
    /// Canny's hysteresis thresholds (gradient magnitude, L1).
    pub canny_low: f32,
    /// Upper threshold.
    pub canny_high: f32,
    /// A good grasp point has P above this (paper: 0.9).
    pub min_probability: f32,
    /// ... and its point at least this high above the table (paper: 5 cm).
    pub min_height_m: f32,
    /// Pair candidates must be pixels of C^G (not of clutter or background in the crop).
    pub on_object_only: bool,
    /// ... and not on its outline: C^G's mask is eroded by this many pixels first, since stereo
    /// fattens foreground edges onto the table behind them.
    pub erode_px: u32,
    /// Pairs offered besides the paper's best one, for the planner to fall back on when both
    /// hands cannot hold that one at once (0: the paper's pair alone).
    pub alternative_pairs: usize,
    /// The two points of an alternative pair at least this far apart (m).
    pub alternative_min_separation_m: f32,
    /// An alternative moves a hand at least this far (px) from every pair before it.
    pub alternative_shift_px: f32,
}

impl Default for PixelParams {
    fn default() -> Self {
        PixelParams {
            margin_px: 8,
            canny_low: 40.0,
            canny_high: 100.0,
            min_probability: 0.9,
            min_height_m: 0.05,
            on_object_only: true,
            erode_px: 1,
            alternative_pairs: AlternativeParams::default().count,
            alternative_min_separation_m: AlternativeParams::default().min_separation_m,
            alternative_shift_px: AlternativeParams::default().min_shift_px,
        }
    }
}

/// Why pixel selection found no pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PixelFailure {
    /// C^G has no pixels.
    #[error("the object has no pixels")]
    EmptyObject,
    /// Canny found no edge in the crop.
    #[error("no edges in the {width}x{height} crop")]
    NoEdges {
        /// Crop width.
        width: u32,
        /// Crop height.
        height: u32,
    },
    /// Fewer than two pixels pass the probability and height tests.
    #[error("{good} good grasp points among {region} pixels (two needed)")]
    TooFewGoodPoints {
        /// Good points.
        good: usize,
        /// Pixels classified.
        region: usize,
    },
}

/// The search-space sizes (the paper's 307,200 → 38,339 → 12,429).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SearchSpace {
    /// Pixels of the image.
    pub image: usize,
    /// Pixels of the crop.
    pub crop: usize,
    /// Pixels of R (classified).
    pub region: usize,
    /// Good grasp points (pair candidates).
    pub good: usize,
}

/// The outcome of pixel selection.
#[derive(Debug, Clone, PartialEq)]
pub struct PixelSelection {
    /// The crop I^R.
    pub rect: Rect,
    /// Search-space sizes.
    pub space: SearchSpace,
    /// `(right hand, left hand)` and the pair score, or why not.
    pub pair: Result<(Candidate, Candidate, f32), PixelFailure>,
    /// Further pairs by falling score, as `pair` (see [`PixelParams::alternative_pairs`]).
    pub alternatives: Vec<(Candidate, Candidate, f32)>,
}

/// Buffers of [`select_pixels`], kept across frames; after a call they hold the crop, its
/// edges, R and R's probabilities (for figures).
#[derive(Debug, Default)]
pub struct PixelScratch {
    /// The crop.
    pub crop: Crop,
    /// Canny edges of the crop (255 = edge).
    pub edges: Vec<u8>,
    /// R as crop indices.
    pub region: Vec<u32>,
    /// P at each pixel of R.
    pub probabilities: Vec<f32>,
    /// The good points.
    pub candidates: Vec<Candidate>,
    canny: CannyScratch,
    mark: Vec<bool>,
    maps: FeatureMaps,
    on_object: Vec<bool>,
    order: Vec<(f32, u32)>,
}

/// What [`select_pixels`] reads.
#[derive(Debug, Clone, Copy)]
pub struct PixelInput<'a> {
    /// The left image.
    pub image: &'a [u8],
    /// Its layout.
    pub channels: Channels,
    /// The organised cloud (torso frame, one point per pixel, NaN = none).
    pub cloud: &'a [Vec3],
    /// C^G.
    pub object: &'a ObjectCloud,
    /// The left arm's base (torso frame), for the hand assignment.
    pub left_base: Vec3,
}

/// Runs pixel selection with a folded model of `spec`'s features.
pub fn select_pixels(
    input: PixelInput<'_>,
    spec: &FeatureSpec,
    model: &FoldedModel,
    params: &PixelParams,
    s: &mut PixelScratch,
) -> PixelSelection {
    let object = input.object;
    let (w, h) = (object.width as usize, object.height as usize);
    let mut space = SearchSpace {
        image: w * h,
        ..Default::default()
    };
    let Some(rect) = object_rect(object, params.margin_px) else {
        return PixelSelection {
            rect: Rect::default(),
            space,
            pair: Err(PixelFailure::EmptyObject),
            alternatives: Vec::new(),
        };
    };
    space.crop = rect.area();
    cut(input.image, w, input.channels, rect, &mut s.crop);
    let (cw, ch) = (rect.width as usize, rect.height as usize);
    s.edges.clear();
    s.edges.resize(cw * ch, 0);
    let cp = CannyParams {
        low: params.canny_low,
        high: params.canny_high,
        l2_gradient: false,
    };
    if canny(&s.crop.gray, cw, ch, &cp, &mut s.canny, &mut s.edges).is_err() {
        // Crops smaller than the detector's support have no usable edges.
        s.edges.fill(0);
    }
    edge_windows(&s.edges, cw, ch, &mut s.mark, &mut s.region);
    space.region = s.region.len();
    s.probabilities.clear();
    s.candidates.clear();
    if s.region.is_empty() {
        return PixelSelection {
            rect,
            space,
            pair: Err(PixelFailure::NoEdges {
                width: rect.width,
                height: rect.height,
            }),
            alternatives: Vec::new(),
        };
    }
    s.maps
        .compute(spec, cw, ch, &s.crop.y, &s.crop.cb, &s.crop.cr);
    s.on_object.clear();
    s.on_object.resize(cw * ch, !params.on_object_only);
    if params.on_object_only {
        for &i in &object.pixels {
            let (x, y) = (i % object.width, i / object.width);
            if rect.contains(x, y) {
                s.on_object[((y - rect.y) * rect.width + (x - rect.x)) as usize] = true;
            }
        }
    }
    for _ in 0..if params.on_object_only {
        params.erode_px
    } else {
        0
    } {
        erode(&mut s.on_object, cw, ch, &mut s.mark);
    }
    for &i in &s.region {
        let (x, y) = (i as usize % cw, i as usize / cw);
        let p = model.probability(&s.maps, x, y);
        s.probabilities.push(p);
        if p <= params.min_probability || !s.on_object[i as usize] {
            continue;
        }
        let (ix, iy) = (x as u32 + rect.x, y as u32 + rect.y);
        let point = input.cloud[iy as usize * w + ix as usize];
        if point.is_finite() && object.table.height(point) >= params.min_height_m {
            s.candidates.push(Candidate {
                pixel: [ix, iy],
                probability: p,
                point,
            });
        }
    }
    space.good = s.candidates.len();
    let best = select_pair(&s.candidates, &mut s.order);
    let hands = |p: crate::pair::Pair| {
        let (r, l) = assign_hands(s.candidates[p.a], s.candidates[p.b], input.left_base);
        (r, l, p.score)
    };
    let alternatives = alternatives(
        &s.candidates,
        best,
        &AlternativeParams {
            count: params.alternative_pairs,
            min_separation_m: params.alternative_min_separation_m,
            min_shift_px: params.alternative_shift_px,
            ..AlternativeParams::default()
        },
    )
    .into_iter()
    .map(hands)
    .collect();
    let pair = best.map(hands).ok_or(PixelFailure::TooFewGoodPoints {
        good: s.candidates.len(),
        region: s.region.len(),
    });
    PixelSelection {
        rect,
        space,
        pair,
        alternatives,
    }
}

/// One step of 4-neighbour erosion of a mask (the border counts as outside); `tmp` is scratch.
fn erode(mask: &mut [bool], w: usize, h: usize, tmp: &mut Vec<bool>) {
    tmp.clear();
    tmp.extend_from_slice(mask);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            mask[i] = tmp[i]
                && x > 0
                && y > 0
                && x + 1 < w
                && y + 1 < h
                && tmp[i - 1]
                && tmp[i + 1]
                && tmp[i - w]
                && tmp[i + w];
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn erosion_peels_one_pixel() {
        let (w, h) = (6, 5);
        let mut m: Vec<bool> = (0..w * h)
            .map(|i| (1..5).contains(&(i % w)) && (1..4).contains(&(i / w)))
            .collect();
        super::erode(&mut m, w, h, &mut vec![]);
        let kept: Vec<usize> = (0..w * h).filter(|&i| m[i]).collect();
        assert_eq!(kept, vec![2 * w + 2, 2 * w + 3]);
    }
}
