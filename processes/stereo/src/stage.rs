//! The stereo stage: a StereoFrame's meta and bytes in, an organised point cloud out (camera or
//! torso frame), reusing its buffers across frames. [`StereoStage::run`] is the pure function;
//! the [`runtime::Stage`] impl publishes its result as a PointCloud.

use crate::StereoError;
use crate::cloud::{CloudError, RigidTransform, StereoIntrinsics, disparity_to_cloud_in};
use crate::matcher::{SgmMatcher, SgmParams};
use runtime::{Fault, In, Msg, Out, Port, Stage, StageFault, StepContext, Writer};
use serde::Deserialize;
use shared_types::topic::Meta as _;
use shared_types::{
    CalibrationError, FrameId, Header, Point3f, PointCloud, PointCloudMeta, StereoFrame,
    StereoFrameMeta, UnknownValue,
};

/// Frame of the published points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CloudFrame {
    /// The left camera's optical frame.
    Camera,
    /// The torso frame (through the frame's `camera_to_torso`).
    #[default]
    Torso,
}

impl From<CloudFrame> for FrameId {
    fn from(f: CloudFrame) -> FrameId {
        match f {
            CloudFrame::Camera => FrameId::Camera,
            CloudFrame::Torso => FrameId::Torso,
        }
    }
}

/// What the stereo stage can fail at.
#[derive(Debug, thiserror::Error)]
pub enum StereoStageError {
    /// A setting is out of range (start-up).
    #[error("settings.{key}: {message}")]
    Setting {
        /// The key under `[process.settings]`.
        key: &'static str,
        /// What was expected.
        message: String,
    },
    /// A matcher parameter is out of range (start-up).
    #[error("settings.sgm")]
    Sgm(#[source] StereoError),
    /// The matcher's threads could not be started.
    #[error("cannot start the matcher's threads")]
    ThreadPool(#[source] rayon::ThreadPoolBuildError),
    /// The frame's encoding is unknown.
    #[error(transparent)]
    Encoding(UnknownValue),
    /// The frame has no pixels.
    #[error("empty frame {width}x{height}")]
    Empty {
        /// Pixels per row.
        width: usize,
        /// Rows.
        height: usize,
    },
    /// The payload does not match the meta block.
    #[error("frame of {width}x{height} {encoding} carries {got} bytes, expected {expected}")]
    Payload {
        /// Pixels per row.
        width: usize,
        /// Rows.
        height: usize,
        /// The ROS encoding name.
        encoding: &'static str,
        /// Bytes received.
        got: usize,
        /// Bytes the meta block implies.
        expected: usize,
    },
    /// The output cloud has the wrong size for the frame.
    #[error("cloud has {got} points, expected {expected}")]
    CloudSize {
        /// Points given.
        got: usize,
        /// One per left pixel.
        expected: usize,
    },
    /// The frame's calibration cannot be used.
    #[error(transparent)]
    Calibration(CalibrationError),
    /// The frame's camera pose has a NaN or infinity.
    #[error("camera_to_torso has a non-finite value")]
    CameraPose,
    /// The search range does not fit the image.
    #[error("disparities {min}..{max} do not fit a {width}-pixel-wide image")]
    Range {
        /// First disparity searched.
        min: usize,
        /// One past the last.
        max: usize,
        /// Image width.
        width: usize,
    },
    /// The matcher refused the pair.
    #[error(transparent)]
    Matcher(StereoError),
    /// The disparities could not become a cloud.
    #[error(transparent)]
    Cloud(CloudError),
}

impl StageFault for StereoStageError {
    fn fault(&self) -> Fault {
        match self {
            StereoStageError::Setting { .. }
            | StereoStageError::Sgm(_)
            | StereoStageError::ThreadPool(_) => Fault::Stage,
            _ => Fault::Input,
        }
    }
}

/// `[process.settings]` of the stereo process; every key is optional (defaults: `Default`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StereoSettings {
    /// Disparities searched: `min_disparity .. min_disparity + num_disparities` (pixels).
    pub num_disparities: usize,
    /// Smallest disparity searched: points farther than `fx · baseline / min_disparity` are
    /// not matched, and the matcher's work shrinks with the range (0 = search from infinity).
    pub min_disparity: usize,
    /// Frame of the published points.
    pub frame: CloudFrame,
    /// Worker threads of the matcher.
    pub threads: usize,
    /// Matcher parameters (any `SgmParams` field).
    pub sgm: SgmParams,
}

impl Default for StereoSettings {
    fn default() -> Self {
        StereoSettings {
            num_disparities: 64,
            min_disparity: 0,
            frame: CloudFrame::Torso,
            threads: 2,
            sgm: SgmParams::default(),
        }
    }
}

pub struct StereoStage {
    settings: StereoSettings,
    matcher: Option<SgmMatcher>,
    disparity: Vec<f32>,
    /// With `min_disparity` > 0: the pair cropped so the matcher searches from 0, and its
    /// disparities before the shift back
    shifted: Shifted,
    pool: rayon::ThreadPool,
}

#[derive(Default)]
struct Shifted {
    left: Vec<u8>,
    right: Vec<u8>,
    disparity: Vec<f32>,
}

impl Shifted {
    /// Left columns `dmin..w` and right columns `0..w − dmin` of a `w`-wide image with `c`
    /// bytes per pixel: left pixel x then matches right x − d − dmin at cropped disparity d.
    fn crop(&mut self, left: &[u8], right: &[u8], w: usize, c: usize, dmin: usize) {
        let wc = w - dmin;
        self.left.clear();
        self.right.clear();
        for (l, r) in left.chunks_exact(w * c).zip(right.chunks_exact(w * c)) {
            self.left.extend_from_slice(&l[dmin * c..]);
            self.right.extend_from_slice(&r[..wc * c]);
        }
    }

    /// The cropped disparities as full-width ones: shifted by `dmin`, NaN in the first `dmin`
    /// columns (no match can be that far left).
    fn expand(&self, w: usize, dmin: usize, out: &mut [f32]) {
        let wc = w - dmin;
        for (o, d) in out.chunks_exact_mut(w).zip(self.disparity.chunks_exact(wc)) {
            o[..dmin].fill(f32::NAN);
            for (o, d) in o[dmin..].iter_mut().zip(d) {
                *o = d + dmin as f32;
            }
        }
    }
}

impl StereoStage {
    /// Checks the settings and starts the matcher's threads.
    pub fn new(settings: StereoSettings) -> Result<Self, StereoStageError> {
        settings.sgm.validate().map_err(StereoStageError::Sgm)?;
        if settings.threads < 1 {
            return Err(StereoStageError::Setting {
                key: "threads",
                message: format!("expected at least 1, got {}", settings.threads),
            });
        }
        if !(1..=crate::matcher::MAX_DISPARITIES).contains(&settings.num_disparities) {
            return Err(StereoStageError::Setting {
                key: "num_disparities",
                message: format!(
                    "expected 1..={}, got {}",
                    crate::matcher::MAX_DISPARITIES,
                    settings.num_disparities
                ),
            });
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(settings.threads)
            .build()
            .map_err(StereoStageError::ThreadPool)?;
        Ok(StereoStage {
            settings,
            matcher: None,
            disparity: Vec::new(),
            shifted: Shifted::default(),
            pool,
        })
    }

    /// The frame of the published points.
    pub fn frame(&self) -> CloudFrame {
        self.settings.frame
    }

    /// The last disparity map (pixels, NaN = invalid).
    pub fn disparity(&self) -> &[f32] {
        &self.disparity
    }

    /// Matches the pair in `data` (left image, then right) and writes one point per left pixel
    /// into `out` (NaN where there is no depth). Returns the number of valid points.
    pub fn run(
        &mut self,
        meta: &StereoFrameMeta,
        data: &[u8],
        out: &mut [[f32; 3]],
    ) -> Result<usize, StereoStageError> {
        let enc = meta.encoding().map_err(StereoStageError::Encoding)?;
        let (w, h) = (meta.width as usize, meta.height as usize);
        if w == 0 || h == 0 {
            return Err(StereoStageError::Empty {
                width: w,
                height: h,
            });
        }
        if data.len() != meta.payload_len() {
            return Err(StereoStageError::Payload {
                width: w,
                height: h,
                encoding: enc.ros_name(),
                got: data.len(),
                expected: meta.payload_len(),
            });
        }
        if out.len() != w * h {
            return Err(StereoStageError::CloudSize {
                got: out.len(),
                expected: w * h,
            });
        }
        meta.calibration
            .validate()
            .map_err(StereoStageError::Calibration)?;
        if !meta.camera_to_torso.is_finite() {
            return Err(StereoStageError::CameraPose);
        }
        let dmin = self.settings.min_disparity;
        if dmin + self.settings.num_disparities >= w {
            return Err(StereoStageError::Range {
                min: dmin,
                max: dmin + self.settings.num_disparities,
                width: w,
            });
        }
        let wc = w - dmin;
        if self
            .matcher
            .as_ref()
            .is_none_or(|m| m.width() != wc || m.height() != h)
        {
            self.matcher = Some(
                SgmMatcher::new(
                    wc,
                    h,
                    self.settings.num_disparities,
                    self.settings.sgm.clone(),
                )
                .map_err(StereoStageError::Matcher)?,
            );
            self.disparity = vec![f32::NAN; w * h];
            self.shifted.disparity = vec![f32::NAN; wc * h];
        }
        let matcher = self.matcher.as_mut().expect("set above");
        let n = meta.image_len();
        let (left, right) = data.split_at(n);
        if dmin == 0 {
            let disparity = &mut self.disparity;
            self.pool
                .install(|| matcher.compute(left, right, disparity))
                .map_err(StereoStageError::Matcher)?;
        } else {
            let shifted = &mut self.shifted;
            shifted.crop(left, right, w, enc.channels(), dmin);
            let (l, r, d) = (&shifted.left, &shifted.right, &mut shifted.disparity);
            self.pool
                .install(|| matcher.compute(l, r, d))
                .map_err(StereoStageError::Matcher)?;
            shifted.expand(w, dmin, &mut self.disparity);
        }
        let c = &meta.calibration;
        let k = StereoIntrinsics {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx_left,
            cy: c.cy,
            baseline_m: c.baseline_m,
            doffs: c.doffs(),
        };
        let t = match self.settings.frame {
            CloudFrame::Camera => RigidTransform::IDENTITY,
            CloudFrame::Torso => {
                let r = &meta.camera_to_torso.rotation;
                RigidTransform::new(
                    [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]],
                    meta.camera_to_torso.translation,
                )
                .map_err(StereoStageError::Cloud)?
            }
        };
        disparity_to_cloud_in(&self.disparity, w, h, &k, &t, out).map_err(StereoStageError::Cloud)
    }
}

/// The meta block of the cloud made from `frame`: same size, the points' frame, how many have
/// depth, and the camera pose so a consumer can move points between the frames.
pub fn cloud_meta(
    header: Header,
    frame: &StereoFrameMeta,
    points_in: CloudFrame,
    valid_points: usize,
) -> PointCloudMeta {
    PointCloudMeta {
        header,
        width: frame.width,
        height: frame.height,
        frame: FrameId::from(points_in).into(),
        valid_points: valid_points.min(u32::MAX as usize) as u32,
        camera_to_torso: frame.camera_to_torso,
    }
}

impl Stage for StereoStage {
    type Input = In<StereoFrame>;
    type Output = Out<PointCloud>;
    type Error = StereoStageError;
    const INPUTS: &'static [Port] = &[Port::new("frame")];
    const OUTPUTS: &'static [Port] = &[Port::new("cloud")];

    fn process(
        &mut self,
        _ctx: &StepContext,
        frame: Msg<'_, StereoFrame>,
        out: &mut Writer<'_, PointCloud>,
    ) -> Result<(), StereoStageError> {
        let m = frame.meta;
        out.try_publish(m.width as usize * m.height as usize, |cloud| {
            let valid = self.run(m, frame.data, Point3f::as_arrays_mut(cloud.data))?;
            *cloud.meta = cloud_meta(*cloud.meta.header(), m, self.frame(), valid);
            Ok::<_, StereoStageError>(())
        })?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::{ImageEncoding, StereoCalibration};

    fn meta(w: usize, h: usize, encoding: ImageEncoding) -> StereoFrameMeta {
        StereoFrameMeta {
            width: w as u32,
            height: h as u32,
            encoding: encoding.into(),
            calibration: StereoCalibration {
                fx: 500.0,
                fy: 500.0,
                cx_left: w as f64 / 2.0,
                cx_right: w as f64 / 2.0,
                cy: h as f64 / 2.0,
                baseline_m: 0.12,
            },
            camera_to_torso: shared_types::Pose::IDENTITY,
            ..Default::default()
        }
    }

    /// Disparities of `pair` with the stage searching `dmin..dmin + n`.
    fn stage_disparity(pair: &crate::synth::SynthPair, dmin: usize, n: usize) -> Vec<f32> {
        let (w, h) = (pair.width, pair.height);
        let mut stage = StereoStage::new(StereoSettings {
            num_disparities: n,
            min_disparity: dmin,
            frame: CloudFrame::Camera,
            threads: 1,
            ..Default::default()
        })
        .unwrap();
        let data = [pair.left.as_slice(), pair.right.as_slice()].concat();
        let mut cloud = vec![[0f32; 3]; w * h];
        stage
            .run(&meta(w, h, ImageEncoding::Mono8), &data, &mut cloud)
            .unwrap();
        // the cloud agrees with the disparity: z = fx · b / d
        let (x, y) = (w / 2, h / 2);
        let d = stage.disparity()[y * w + x];
        assert!((cloud[y * w + x][2] - 60.0 / d).abs() < 1e-3, "{d}");
        stage.disparity().to_vec()
    }

    #[test]
    fn a_shifted_search_range_finds_the_same_disparities() {
        // background at 40 px, a square at 52 px: both inside 32..64
        let (w, h) = (240, 160);
        let pair = crate::synth::random_dot_pair(w, h, 40, 52, (80, 160, 50, 110), 7);
        let full = stage_disparity(&pair, 0, 64);
        let shifted = stage_disparity(&pair, 32, 32);
        let mut compared = 0;
        for y in 0..h {
            for x in 0..w {
                let (a, b) = (full[y * w + x], shifted[y * w + x]);
                if x < 32 {
                    assert!(b.is_nan(), "column {x} cannot match below disparity 32");
                } else if a.is_finite() && b.is_finite() && x >= 64 {
                    compared += 1;
                    assert!((a - b).abs() <= 1.0, "({x}, {y}): {a} vs {b}");
                }
            }
        }
        assert!(
            compared > (w - 64) * h * 8 / 10,
            "{compared} pixels compared"
        );
        // and the matches are right: the square's centre is at 52 px
        let c = shifted[80 * w + 120];
        assert!((c - 52.0).abs() < 0.5, "{c}");
    }

    #[test]
    fn a_range_wider_than_the_image_is_an_error() {
        let pair = crate::synth::random_dot_pair(64, 32, 10, 20, (20, 40, 10, 20), 1);
        let mut stage = StereoStage::new(StereoSettings {
            num_disparities: 32,
            min_disparity: 40,
            threads: 1,
            ..Default::default()
        })
        .unwrap();
        let data = [pair.left.as_slice(), pair.right.as_slice()].concat();
        let mut cloud = vec![[0f32; 3]; 64 * 32];
        let err = stage
            .run(&meta(64, 32, ImageEncoding::Mono8), &data, &mut cloud)
            .unwrap_err();
        assert!(err.to_string().contains("40..72"), "{err}");
        assert_eq!(err.fault(), Fault::Input);
    }

    #[test]
    fn the_stage_publishes_one_torso_cloud_per_frame() {
        let (w, h) = (96, 48);
        let pair = crate::synth::random_dot_pair(w, h, 8, 12, (30, 60, 10, 30), 3);
        let stage = StereoStage::new(StereoSettings {
            num_disparities: 32,
            threads: 1,
            ..Default::default()
        })
        .unwrap();
        let mut m = meta(w, h, ImageEncoding::Mono8);
        m.header = Header::new(5, 1_000);
        m.header
            .set_stamp(shared_types::Component::Acquisition, 1_000, 2_000);
        m.camera_to_torso.translation = [0.0, 0.0, 1.0];
        let data = [pair.left.as_slice(), pair.right.as_slice()].concat();
        let mut h_ =
            runtime::harness::Harness::new(stage).stamping(&[shared_types::Component::Acquisition]);
        let out = h_.step(&runtime::OwnedMsg::new(m, data)).unwrap();
        assert_eq!(out.len(), 1);
        let cloud = &out[0];
        assert_eq!((cloud.meta.width, cloud.meta.height), (w as u32, h as u32));
        assert_eq!(cloud.meta.frame(), Ok(FrameId::Torso));
        assert_eq!(cloud.meta.camera_to_torso, m.camera_to_torso);
        let valid = cloud.data.iter().filter(|p| p.is_valid()).count();
        assert_eq!(cloud.meta.valid_points as usize, valid);
        assert!(valid > w * h / 2, "{valid} valid points");
        // torso z = camera z + 1 for the identity rotation
        assert!(
            cloud
                .data
                .iter()
                .filter(|p| p.is_valid())
                .all(|p| p.z > 1.0)
        );
        // the header is the frame's, acquisition extended to the end of matching
        assert_eq!(cloud.meta.header.seq, 5);
        let acq = cloud
            .meta
            .header
            .stamp(shared_types::Component::Acquisition);
        assert_eq!(acq.start_ns, 1_000);
        assert!(acq.end_ns > 2_000);
    }

    #[test]
    fn a_frame_with_a_bad_calibration_is_rejected_not_fatal() {
        let stage = StereoStage::new(StereoSettings {
            num_disparities: 16,
            threads: 1,
            ..Default::default()
        })
        .unwrap();
        let mut m = meta(64, 32, ImageEncoding::Mono8);
        m.calibration.baseline_m = f64::NAN;
        let mut h = runtime::harness::Harness::new(stage);
        let err = h
            .step(&runtime::OwnedMsg::new(m, vec![0; 2 * 64 * 32]))
            .unwrap_err();
        assert!(matches!(err, StereoStageError::Calibration(c) if c.field == "baseline_m"));
        assert_eq!(err.fault(), Fault::Input);
        let settings_err = StereoStage::new(StereoSettings {
            threads: 0,
            ..Default::default()
        })
        .err()
        .unwrap();
        assert_eq!(
            settings_err.to_string(),
            "settings.threads: expected at least 1, got 0"
        );
        assert_eq!(settings_err.fault(), Fault::Stage);
    }
}
