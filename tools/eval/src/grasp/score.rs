//! One scene's figures from its ground truth and the perception outcome: pure functions, no
//! I/O, so known cases can be fabricated in tests.

use glam::{Quat, Vec3};
use perception::Perception;
use perception::synthesis::metric::{HandSymmetry, orientation_error};
use serde::Serialize;
use shared_types::Component;

/// Instance id of the object to regrasp in the ground truth (`synth::render::instance`).
pub const OBJECT_INSTANCE: u8 = synth::render::instance::OBJECT;

/// The per-pixel ground truth a scene is scored against (left image, row-major).
#[derive(Debug, Clone, Copy)]
pub struct SceneTruth<'a> {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Instance ids ([`OBJECT_INSTANCE`] = the object).
    pub instance: &'a [u8],
    /// 1 + grasp region index, 0 = not graspable.
    pub grasp: &'a [u8],
    /// The object's class name.
    pub class: &'a str,
}

/// The annotated hand rotations (`torso <- hand`) at a pixel (row-major index), `None` where
/// there is no annotation.
pub type Annotations<'a> = dyn Fn(usize) -> Option<Vec<Quat>> + 'a;

/// One hand's grasp point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HandScore {
    /// Left-image pixel (column, row).
    pub pixel: [u32; 2],
    /// The grasp label there (1 + region index, 0 = not graspable).
    pub label: u8,
    /// Some pixel within [`TOLERANCE_PX`] is graspable.
    pub in_region_tolerant: bool,
    /// Smallest angle (deg) from the predicted hand rotation to an annotated one of the region
    /// at the pixel (`None` without an annotation there).
    pub orientation_error_deg: Option<f32>,
}

/// Radius (px) of the tolerant variant of "in a graspable region".
pub const TOLERANCE_PX: u32 = 2;

/// Per-component times of one frame (ms), `None` for a component that did not run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ComponentTimes {
    pub denoising: Option<f64>,
    pub pixel_selection: Option<f64>,
    pub classification: Option<f64>,
    pub orientation: Option<f64>,
    pub nearest_neighbour: Option<f64>,
}

impl ComponentTimes {
    /// From [`Perception::timings`].
    pub fn from_timings(t: &[(Component, u64, u64)]) -> Self {
        let mut c = ComponentTimes::default();
        for &(comp, s, e) in t {
            let ms = Some(e.saturating_sub(s) as f64 / 1e6);
            match comp {
                Component::Denoising => c.denoising = ms,
                Component::PixelSelection => c.pixel_selection = ms,
                Component::Classification => c.classification = ms,
                Component::Orientation => c.orientation = ms,
                Component::NearestNeighbour => c.nearest_neighbour = ms,
                _ => {}
            }
        }
        c
    }

    /// Classification + orientation + nearest neighbour (the grasp-synthesis budget),
    /// when all three ran.
    pub fn synthesis(&self) -> Option<f64> {
        Some(self.classification? + self.orientation? + self.nearest_neighbour?)
    }
}

/// Isolation quality of C^G.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IsolationScore {
    /// Points of C^G.
    pub points: usize,
    /// Share of C^G pixels whose instance id is the object's (NaN for an empty C^G).
    pub precision: f64,
    /// Share of the object's pixels with stereo depth that are in C^G (NaN when none has
    /// depth).
    pub recall: f64,
    /// Object pixels with stereo depth.
    pub object_pixels_with_depth: usize,
}

/// Everything measured on one scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneScore {
    /// Frame index.
    pub index: u32,
    /// Object name.
    pub object: String,
    /// True class.
    pub class: String,
    /// Perception status (`ok` when there is a pair and orientations).
    pub status: String,
    /// Why not, in words.
    pub reason: Option<String>,
    /// Predicted class name.
    pub predicted_class: Option<String>,
    /// Right-hand point.
    pub right: Option<HandScore>,
    /// Left-hand point.
    pub left: Option<HandScore>,
    /// Both pixels have a grasp label > 0 (false without a pair).
    pub both_in_region: bool,
    /// Both within [`TOLERANCE_PX`] of a graspable pixel.
    pub both_in_region_tolerant: bool,
    /// Isolation, when an object was isolated.
    pub isolation: Option<IsolationScore>,
    /// Search space: image, crop, region R, good points.
    pub search_space: Option<[usize; 4]>,
    /// Component times.
    pub times_ms: ComponentTimes,
}

/// The grasp label at `pixel`, 0 outside the image.
pub fn label_at(truth: &SceneTruth<'_>, pixel: [u32; 2]) -> u8 {
    let (x, y) = (pixel[0] as usize, pixel[1] as usize);
    if x >= truth.width || y >= truth.height {
        return 0;
    }
    truth.grasp.get(y * truth.width + x).copied().unwrap_or(0)
}

/// Where a grasp pixel fell, for the reason of a failure: `graspable`, `on the object, N px
/// from a graspable region` (or `more than max_px`), `off the object`.
pub fn describe_pixel(truth: &SceneTruth<'_>, pixel: [u32; 2], max_px: u32) -> String {
    if label_at(truth, pixel) > 0 {
        return "graspable".into();
    }
    let (x, y) = (pixel[0] as usize, pixel[1] as usize);
    let on_object = x < truth.width
        && y < truth.height
        && truth.instance.get(y * truth.width + x) == Some(&OBJECT_INSTANCE);
    let near = (1..=max_px).find(|&r| near_region(truth, pixel, r));
    let place = if on_object {
        "on the object"
    } else {
        "off the object"
    };
    match near {
        Some(r) => format!("{place}, {r} px from a graspable region"),
        None => format!("{place}, more than {max_px} px from a graspable region"),
    }
}

/// Whether some pixel within `radius` (Euclidean, px) of `pixel` has a grasp label > 0.
pub fn near_region(truth: &SceneTruth<'_>, pixel: [u32; 2], radius: u32) -> bool {
    let r = radius as i64;
    let (px, py) = (pixel[0] as i64, pixel[1] as i64);
    (-r..=r).any(|dy| {
        (-r..=r).any(|dx| {
            let (x, y) = (px + dx, py + dy);
            dx * dx + dy * dy <= r * r
                && x >= 0
                && y >= 0
                && label_at(truth, [x as u32, y as u32]) > 0
        })
    })
}

/// Precision and recall of C^G (`object_pixels`, row-major indices) against the instance ids;
/// "with depth" means a finite point in `cloud`.
pub fn isolation_score(
    truth: &SceneTruth<'_>,
    cloud: &[Vec3],
    object_pixels: &[u32],
) -> IsolationScore {
    let n = truth.width * truth.height;
    let mut in_cg = vec![false; n];
    let mut hits = 0usize;
    for &p in object_pixels {
        let p = p as usize;
        if p < n {
            in_cg[p] = true;
            if truth.instance[p] == OBJECT_INSTANCE {
                hits += 1;
            }
        }
    }
    let (mut with_depth, mut found) = (0usize, 0usize);
    for k in 0..n.min(cloud.len()) {
        if truth.instance[k] == OBJECT_INSTANCE && cloud[k].is_finite() {
            with_depth += 1;
            found += in_cg[k] as usize;
        }
    }
    let share = |a: usize, b: usize| {
        if b == 0 {
            f64::NAN
        } else {
            a as f64 / b as f64
        }
    };
    IsolationScore {
        points: object_pixels.len(),
        precision: share(hits, object_pixels.len()),
        recall: share(found, with_depth),
        object_pixels_with_depth: with_depth,
    }
}

fn hand(
    truth: &SceneTruth<'_>,
    pixel: [u32; 2],
    rotation: Quat,
    annotations: &Annotations<'_>,
) -> HandScore {
    let label = label_at(truth, pixel);
    let orientation_error_deg = if label > 0 {
        annotations(pixel[1] as usize * truth.width + pixel[0] as usize)
            .and_then(|a| orientation_error(rotation, &a, HandSymmetry::None))
            .map(f32::to_degrees)
    } else {
        None
    };
    HandScore {
        pixel,
        label,
        in_region_tolerant: near_region(truth, pixel, TOLERANCE_PX),
        orientation_error_deg,
    }
}

/// Scores one scene. `object_pixels` is C^G's pixels ([`perception::Perceiver::object`]),
/// `cloud` the organised stereo cloud perception ran on, `annotations` the annotated hand
/// rotations at a pixel (the training's labelling, [`training::grasps::orientation_entry`]).
pub fn score_scene(
    index: u32,
    object: &str,
    truth: &SceneTruth<'_>,
    p: &Perception,
    object_pixels: &[u32],
    cloud: &[Vec3],
    annotations: &Annotations<'_>,
) -> SceneScore {
    let (right, left) = match &p.grasps {
        Some(g) => (
            Some(hand(
                truth,
                g.right.pixel,
                g.right_rotation.rotation,
                annotations,
            )),
            Some(hand(
                truth,
                g.left.pixel,
                g.left_rotation.rotation,
                annotations,
            )),
        ),
        None => (None, None),
    };
    let both = |f: &dyn Fn(&HandScore) -> bool| match (&right, &left) {
        (Some(r), Some(l)) => f(r) && f(l),
        _ => false,
    };
    SceneScore {
        index,
        object: object.to_string(),
        class: truth.class.to_string(),
        status: p.status.name().to_string(),
        reason: p.reason.clone(),
        predicted_class: p.class.as_ref().map(|c| c.1.clone()),
        both_in_region: both(&|h| h.label > 0),
        both_in_region_tolerant: both(&|h| h.in_region_tolerant),
        right,
        left,
        isolation: p
            .isolation
            .as_ref()
            .map(|_| isolation_score(truth, cloud, object_pixels)),
        search_space: p
            .selection
            .as_ref()
            .map(|s| [s.space.image, s.space.crop, s.space.region, s.space.good]),
        times_ms: ComponentTimes::from_timings(&p.timings),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pixel_is_described_by_where_it_fell() {
        // 10 x 4 px: object in columns 2..8, graspable in columns 2..4
        let (w, h) = (10usize, 4usize);
        let instance: Vec<u8> = (0..w * h)
            .map(|k| {
                if (2..8).contains(&(k % w)) {
                    OBJECT_INSTANCE
                } else {
                    0
                }
            })
            .collect();
        let grasp: Vec<u8> = (0..w * h)
            .map(|k| u8::from((2..4).contains(&(k % w))))
            .collect();
        let truth = SceneTruth {
            width: w,
            height: h,
            instance: &instance,
            grasp: &grasp,
            class: "can",
        };
        assert_eq!(describe_pixel(&truth, [3, 1], 5), "graspable");
        assert_eq!(
            describe_pixel(&truth, [5, 1], 5),
            "on the object, 2 px from a graspable region"
        );
        assert_eq!(
            describe_pixel(&truth, [9, 1], 5),
            "off the object, more than 5 px from a graspable region"
        );
        assert_eq!(
            describe_pixel(&truth, [40, 1], 5),
            "off the object, more than 5 px from a graspable region"
        );
    }
}
