//! From captured frames to a StereoFrame payload: decode each eye, rectify it straight into the
//! loaned shared-memory sample, and fill the meta block with the rectified calibration.

use crate::calib::{CalibrationError, StereoRig};
use crate::capture::Frames;
use crate::config::{CalibrationFormat, CaptureConfig, Layout};
use crate::decode::{DecodeError, Decoder};
use crate::rectify::RectifyMap;
use shared_types::{Component, Header, ImageEncoding, Pose, StereoCalibration, StereoFrameMeta};

/// Loads and checks the rig of `cfg`'s `[capture.calibration]` against the eye size.
pub fn load_rig(cfg: &CaptureConfig) -> Result<StereoRig, CalibrationError> {
    let files = &cfg.calibration.files;
    let rig = match cfg.calibration.format {
        CalibrationFormat::Ros => StereoRig::from_ros_files(&files[0], &files[1])?,
        CalibrationFormat::Opencv => StereoRig::from_opencv_files(files)?,
    };
    let (w, h) = cfg.eye_size();
    rig.validate(w, h)?;
    Ok(rig)
}

/// Decodes and rectifies frames of one camera configuration; built once at start-up (the maps).
pub struct Assembler {
    layout: Layout,
    swap_eyes: bool,
    decoder: Decoder,
    encoding: ImageEncoding,
    width: u32,
    height: u32,
    maps: [RectifyMap; 2],
    /// Each eye decoded, before rectification.
    raw: [Vec<u8>; 2],
    calibration: StereoCalibration,
    pose: Pose,
}

impl Assembler {
    /// An assembler for `cfg`'s frames rectified by `rig`, placed at `pose` (`torso <- camera`).
    pub fn new(cfg: &CaptureConfig, rig: &StereoRig, pose: Pose) -> Assembler {
        let (w, h) = cfg.eye_size();
        let decoder = Decoder::new(cfg.format, cfg.width, cfg.height, cfg.encoding);
        let n = decoder.eye_len(w, h);
        Assembler {
            layout: cfg.layout,
            swap_eyes: cfg.swap_eyes,
            decoder,
            encoding: cfg.encoding,
            width: w,
            height: h,
            maps: [
                RectifyMap::new(&rig.left, w, h, w, h),
                RectifyMap::new(&rig.right, w, h, w, h),
            ],
            raw: [vec![0; n], vec![0; n]],
            calibration: rig.rectified(),
            pose,
        }
    }

    /// Bytes of the payload (both rectified images).
    pub fn payload_len(&self) -> usize {
        2 * self.raw[0].len()
    }

    /// The rectified calibration the frames carry.
    pub fn calibration(&self) -> StereoCalibration {
        self.calibration
    }

    /// Decodes `frames` and writes both rectified images into `out` (left, then right).
    pub fn assemble(&mut self, frames: &Frames, out: &mut [u8]) -> Result<(), DecodeError> {
        let [a, b] = &mut self.raw;
        let (left, right) = if self.swap_eyes { (b, a) } else { (a, b) };
        match (frames, self.layout) {
            (Frames::One(f), _) => self.decoder.decode_split(&f.data, left, right)?,
            (Frames::Two(l, r), _) => {
                self.decoder.decode(&l.data, left)?;
                self.decoder.decode(&r.data, right)?;
            }
        }
        let n = self.raw[0].len();
        let ch = self.encoding.channels();
        let (lo, ro) = out[..2 * n].split_at_mut(n);
        self.maps[0].remap(&self.raw[0], ch, lo);
        self.maps[1].remap(&self.raw[1], ch, ro);
        Ok(())
    }

    /// The meta block of frame `seq` captured at `capture_ns`, acquisition stamped from the
    /// capture to `now_ns`.
    pub fn meta(&self, seq: u64, capture_ns: u64, now_ns: u64) -> StereoFrameMeta {
        let mut header = Header::new(seq, capture_ns);
        header.set_stamp(Component::Acquisition, capture_ns, now_ns);
        StereoFrameMeta {
            header,
            width: self.width,
            height: self.height,
            encoding: self.encoding as u32,
            source_index: 0,
            calibration: self.calibration,
            camera_to_torso: self.pose,
        }
    }
}
