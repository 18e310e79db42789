//! Pixel selection (paper IV-A, Fig. 2(c)-(d)): crop the image around C^G, Canny on the crop,
//! the search region R (3x3 windows around edge pixels), the classifier at every pixel of R, and
//! the exact best pair of good points.

use crate::canny::{CannyParams, CannyScratch, canny};
use crate::classifier::FoldedModel;
use crate::crop::{Channels, Crop, Rect, cut, object_rect};
use crate::features::{FeatureMaps, FeatureSpec};
use crate::object::ObjectCloud;
use crate::pair::{AlternativeParams, Candidate, alternatives, assign_hands, inset, select_pair};
use crate::region::edge_windows;
use crate::shape::{ObjectShape, features_or_neutral};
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
    /// A good point needs its neighbours' agreement: at least `min_support` of the pixels of R
    /// within `support_radius_px` (a square window) must be good points too (0 radius: the
    /// paper's test alone). The paper's pair score pulls both points to the extremes of the good
    /// region, where a lone misclassified pixel or the rim of a graspable part sits; this drops
    /// isolated points and keeps the pair a few pixels inside the part.
    pub support_radius_px: u32,
    /// The share of R's pixels around a good point that must be good (see `support_radius_px`).
    pub min_support: f32,
    /// A good point lies on a smooth patch: the surface normals a few pixels to each side
    /// turn by at most this much (degrees) from its own (0: no test). A hand needs a face to
    /// close on, not the rim between an end face and the side, which the texture classifier
    /// takes for the side and the pair score seeks out.
    pub max_crease_deg: f32,
    /// Pairs offered besides the paper's best one, for the planner to fall back on when both
    /// hands cannot hold that one at once (0: the paper's pair alone).
    pub alternative_pairs: usize,
    /// The two points of an alternative pair at least this far apart (m).
    pub alternative_min_separation_m: f32,
    /// An alternative moves a hand at least this far (px) from every pair before it.
    pub alternative_shift_px: f32,
    /// Alternatives may also use points whose P is only above this (with the same support
    /// and height tests at this level): the paper's 0.9 leaves the good region of a part
    /// narrower than the part, too narrow for two hands side by side. The paper's pair
    /// always takes `min_probability`; at or above it, alternatives do too.
    pub alternative_min_probability: f32,
    /// Each point of a selected pair (the paper's and the alternatives) moves this many
    /// pixels into the good region ([`crate::pair::inset`]; 0: the pair as selected).
    pub pair_inset_px: f32,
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
            support_radius_px: 3,
            min_support: 0.7,
            max_crease_deg: 0.0,
            alternative_pairs: AlternativeParams::default().count,
            alternative_min_separation_m: AlternativeParams::default().min_separation_m,
            alternative_shift_px: AlternativeParams::default().min_shift_px,
            alternative_min_probability: 0.7,
            pair_inset_px: 0.0,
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
    /// The good points, then the points good at `alternative_min_probability` only: what
    /// alternatives pair.
    fallback: Vec<Candidate>,
    level: Vec<Candidate>,
    canny: CannyScratch,
    mark: Vec<bool>,
    maps: FeatureMaps,
    on_object: Vec<bool>,
    order: Vec<(f32, u32)>,
    support: SupportCounts,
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
    /// Ground-truth grasp labels (one per pixel, > 0 = graspable) taken as P in place of the
    /// classifier's: evaluation's upper bound on what perfect grasp points give. `None` in the
    /// process.
    pub oracle: Option<&'a [u8]>,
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
    let shape = model
        .uses_shape()
        .then(|| ObjectShape::of(object))
        .flatten();
    for &i in &s.region {
        let (x, y) = (i as usize % cw, i as usize / cw);
        let (ix, iy) = (x + rect.x as usize, y + rect.y as usize);
        let p = match input.oracle {
            Some(labels) => f32::from(labels.get(iy * w + ix).is_some_and(|&l| l > 0)),
            None => {
                let f = features_or_neutral(shape.as_ref(), input.cloud, w, h, ix, iy);
                model.probability(&s.maps, x, y, &f)
            }
        };
        s.probabilities.push(p);
    }
    let tests = GoodPointTests {
        region: &s.region,
        probabilities: &s.probabilities,
        on_object: &s.on_object,
        cloud: input.cloud,
        object,
        rect,
        crop_width: cw,
        crop_height: ch,
        params,
    };
    tests.collect(params.min_probability, &mut s.support, &mut s.candidates);
    space.good = s.candidates.len();
    let best = select_pair(&s.candidates, &mut s.order);
    // The alternatives' points: the good ones, then those good at the fallback level only.
    s.fallback.clear();
    s.fallback.extend_from_slice(&s.candidates);
    if params.alternative_pairs > 0 && params.alternative_min_probability < params.min_probability {
        tests.collect(
            params.alternative_min_probability,
            &mut s.support,
            &mut s.level,
        );
        append_new_points(&s.candidates, &s.level, &mut s.fallback);
    }
    // the paper's pair moves in among the good points, an alternative among its own level's
    let hands = |points: &[Candidate], p: crate::pair::Pair| {
        let (a, b) = (
            inset(points, p.a, params.pair_inset_px),
            inset(points, p.b, params.pair_inset_px),
        );
        let (r, l) = assign_hands(points[a], points[b], input.left_base);
        (r, l, p.score)
    };
    let alternatives = alternatives(
        &s.fallback,
        best,
        &AlternativeParams {
            count: params.alternative_pairs,
            min_separation_m: params.alternative_min_separation_m,
            min_shift_px: params.alternative_shift_px,
            ..AlternativeParams::default()
        },
    )
    .into_iter()
    .map(|p| hands(&s.fallback, p))
    .collect();
    let pair = best
        .map(|p| hands(&s.candidates, p))
        .ok_or(PixelFailure::TooFewGoodPoints {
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

/// Appends to `out` the points of `level` that are not in `good`. A point good at 0.9 is good
/// at any lower level too (its P passes, and its neighbours good at 0.9 are good there, so its
/// support can only grow), so `good` is a subsequence of `level`, both in R's order: one merge.
/// Appended after the good points, the pair indices of [`select_pair`] on `good` stay valid.
fn append_new_points(good: &[Candidate], level: &[Candidate], out: &mut Vec<Candidate>) {
    let mut good = good.iter().peekable();
    for c in level {
        if good.peek().is_some_and(|g| g.pixel == c.pixel) {
            good.next();
        } else {
            out.push(*c);
        }
    }
}

/// The good-point tests of one frame: P above a level, on C^G (eroded), the support of the
/// neighbours at that level, and the height above the table.
struct GoodPointTests<'a> {
    region: &'a [u32],
    probabilities: &'a [f32],
    on_object: &'a [bool],
    cloud: &'a [Vec3],
    object: &'a ObjectCloud,
    rect: Rect,
    crop_width: usize,
    crop_height: usize,
    params: &'a PixelParams,
}

impl GoodPointTests<'_> {
    /// Pixels either side at which the crease test reads the normals.
    const CREASE_STEP: usize = 3;

    /// Whether the surface around image pixel `(x, y)` is smooth (see `max_crease_deg`): a
    /// normal missing on a side (no depth, the image border) does not count against it.
    fn smooth(&self, x: usize, y: usize) -> bool {
        let deg = self.params.max_crease_deg;
        if deg <= 0.0 {
            return true;
        }
        let (w, h) = (self.object.width as usize, self.object.height as usize);
        let at = |x: usize, y: usize| crate::shape::normal(self.cloud, w, h, x, y);
        let Some(n) = at(x, y) else {
            return true;
        };
        let cos_max = deg.to_radians().cos();
        let s = Self::CREASE_STEP;
        [
            (x.wrapping_sub(s), y),
            (x + s, y),
            (x, y.wrapping_sub(s)),
            (x, y + s),
        ]
        .into_iter()
        .filter(|&(x, y)| x < w && y < h)
        .filter_map(|(x, y)| at(x, y))
        .all(|m| n.dot(m).abs() >= cos_max)
    }

    /// The pixels of R good at P > `level`, in R's order, into `out`.
    fn collect(&self, level: f32, support: &mut SupportCounts, out: &mut Vec<Candidate>) {
        let (cw, p) = (self.crop_width, self.params);
        let good =
            |k: usize| self.probabilities[k] > level && self.on_object[self.region[k] as usize];
        if p.support_radius_px > 0 {
            support.count(cw, self.crop_height, self.region, good);
        }
        let w = self.object.width as usize;
        out.clear();
        for (k, &i) in self.region.iter().enumerate() {
            let (x, y) = (i as usize % cw, i as usize / cw);
            if !good(k) || !support.agrees(x, y, p.support_radius_px, p.min_support) {
                continue;
            }
            let (ix, iy) = (x as u32 + self.rect.x, y as u32 + self.rect.y);
            let point = self.cloud[iy as usize * w + ix as usize];
            if point.is_finite()
                && self.object.table.height(point) >= p.min_height_m
                && self.smooth(ix as usize, iy as usize)
            {
                out.push(Candidate {
                    pixel: [ix, iy],
                    probability: self.probabilities[k],
                    point,
                });
            }
        }
    }
}

/// Summed-area tables of R and of its good points over the crop, so the support of a point
/// (good pixels of R around it over all pixels of R around it) costs four lookups.
#[derive(Debug, Default)]
struct SupportCounts {
    width: usize,
    height: usize,
    /// `(width + 1) × (height + 1)` prefix sums: pixels of R, good pixels of R.
    region: Vec<u32>,
    good: Vec<u32>,
}

impl SupportCounts {
    fn count(&mut self, w: usize, h: usize, region: &[u32], good: impl Fn(usize) -> bool) {
        let stride = w + 1;
        self.width = w;
        self.height = h;
        for t in [&mut self.region, &mut self.good] {
            t.clear();
            t.resize(stride * (h + 1), 0);
        }
        for (k, &i) in region.iter().enumerate() {
            let (x, y) = (i as usize % w, i as usize / w);
            self.region[(y + 1) * stride + x + 1] = 1;
            self.good[(y + 1) * stride + x + 1] = good(k) as u32;
        }
        for t in [&mut self.region, &mut self.good] {
            for y in 1..=h {
                for x in 1..=w {
                    let i = y * stride + x;
                    t[i] += t[i - 1] + t[i - stride] - t[i - stride - 1];
                }
            }
        }
    }

    /// Whether at least `min_share` of R's pixels in the window of `radius` around `(x, y)`
    /// (clipped to the crop) are good; always true with radius 0.
    fn agrees(&self, x: usize, y: usize, radius: u32, min_share: f32) -> bool {
        if radius == 0 {
            return true;
        }
        let r = radius as usize;
        let (x0, y0) = (x.saturating_sub(r), y.saturating_sub(r));
        let (x1, y1) = ((x + r + 1).min(self.width), (y + r + 1).min(self.height));
        let stride = self.width + 1;
        let sum = |t: &[u32]| {
            t[y1 * stride + x1] + t[y0 * stride + x0] - t[y0 * stride + x1] - t[y1 * stride + x0]
        };
        let region = sum(&self.region);
        region > 0 && sum(&self.good) as f32 >= min_share * region as f32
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
    fn the_fallback_level_adds_its_new_points_after_the_good_ones() {
        let c = |x: u32, p: f32| super::Candidate {
            pixel: [x, 0],
            probability: p,
            point: glam::Vec3::new(x as f32, 0.0, 0.0),
        };
        let good = [c(2, 0.95), c(5, 0.97)];
        let level = [c(1, 0.8), c(2, 0.95), c(3, 0.75), c(5, 0.97), c(6, 0.71)];
        let mut out = good.to_vec();
        super::append_new_points(&good, &level, &mut out);
        let pixels: Vec<u32> = out.iter().map(|c| c.pixel[0]).collect();
        assert_eq!(pixels, [2, 5, 1, 3, 6]);
    }

    #[test]
    fn the_crease_test_keeps_faces_and_drops_the_fold_between_them() {
        use crate::object::ObjectCloud;
        use glam::Vec3;
        // A roof over a 30x20 image: z rises 5 mm a pixel up to column 15, then falls (a 90°
        // fold at x = 15), flat along y.
        let (w, h) = (30usize, 20usize);
        let cloud: Vec<Vec3> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                Vec3::new(0.005 * x, 0.005 * y, 0.005 * (15.0 - (x - 15.0).abs()))
            })
            .collect();
        let object = ObjectCloud::organised(&cloud, w, h, 1.0);
        let params = |deg: f32| super::PixelParams {
            max_crease_deg: deg,
            ..Default::default()
        };
        let tests = |p: &super::PixelParams| {
            let t = super::GoodPointTests {
                region: &[],
                probabilities: &[],
                on_object: &[],
                cloud: &cloud,
                object: &object,
                rect: super::Rect::default(),
                crop_width: w,
                crop_height: h,
                params: p,
            };
            [
                t.smooth(7, 10),
                t.smooth(22, 10),
                t.smooth(15, 10),
                t.smooth(13, 10),
            ]
        };
        // on either face: smooth; on the fold and 2 px from it: not
        assert_eq!(tests(&params(30.0)), [true, true, false, false]);
        // no test: every point passes
        assert_eq!(tests(&params(0.0)), [true; 4]);
    }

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

    #[test]
    fn support_drops_lone_points_and_keeps_the_core() {
        // R is the whole 9x9 crop; good points: a 5x5 block at (1..6, 1..6) and one lone pixel.
        let (w, h) = (9usize, 9usize);
        let region: Vec<u32> = (0..(w * h) as u32).collect();
        let lone = 7 * w + 7;
        let good = |k: usize| ((1..6).contains(&(k % w)) && (1..6).contains(&(k / w))) || k == lone;
        let mut s = super::SupportCounts::default();
        s.count(w, h, &region, good);
        // The block's centre: 9 of its 9 neighbours good; its corner (1, 1): 4 of 9.
        assert!(s.agrees(3, 3, 1, 0.6));
        assert!(!s.agrees(1, 1, 1, 0.6));
        assert!(s.agrees(1, 1, 1, 0.4));
        assert!(!s.agrees(7, 7, 1, 0.2));
        // Radius 0 is the paper's test alone.
        assert!(s.agrees(7, 7, 0, 1.0));
        // Clipped at the crop's corner: the window (0..2, 0..2) holds 1 good of 4.
        assert!(s.agrees(0, 0, 1, 0.25) && !s.agrees(0, 0, 1, 0.3));
    }
}
