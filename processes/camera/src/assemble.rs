//! From captured frames to a StereoFrame payload: decode each eye, rectify it straight into the
//! loaned shared-memory sample, and fill the meta block with the rectified calibration.

use crate::bands;
use crate::calib::{CalibrationError, StereoRig};
use crate::capture::Frames;
use crate::config::{CalibrationFormat, CaptureConfig, Layout, PixelFormat};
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
    format: PixelFormat,
    swap_eyes: bool,
    /// One per eye, so the eyes decode in parallel.
    decoders: [Decoder; 2],
    /// With `threads = 2`: the thread that decodes and rectifies the left eye, kept for the
    /// process rather than spawned per frame (measured on a 2-core VM: a thread spawned per
    /// frame started ~1.7 ms late, about when the other eye was done; the kept one ~0.06 ms).
    /// `None` also when the thread could not be started (then the eyes run one after the other).
    pool: Option<rayon::ThreadPool>,
    encoding: ImageEncoding,
    width: u32,
    height: u32,
    maps: [RectifyMap; 2],
    /// Each eye decoded, before rectification.
    raw: [Vec<u8>; 2],
    calibration: StereoCalibration,
    pose: Pose,
    /// Side-by-side MJPEG: the maps moved into the frame's two windows (left eye first), to
    /// rectify the eyes where they are decoded ([`bands`]); `None` when they do not fit, or
    /// for comparisons ([`Assembler::copy_eyes_out`]): then the eyes are copied out first.
    in_frame: Option<[RectifyMap; 2]>,
}

impl Assembler {
    /// An assembler for `cfg`'s frames rectified by `rig`, placed at `pose` (`torso <- camera`).
    pub fn new(cfg: &CaptureConfig, rig: &StereoRig, pose: Pose) -> Assembler {
        let (w, h) = cfg.eye_size();
        let decoder = || Decoder::new(cfg.format, cfg.width, cfg.height, cfg.encoding);
        let n = decoder().eye_len(w, h);
        let maps = [
            RectifyMap::new(&rig.left, w, h, w, h),
            RectifyMap::new(&rig.right, w, h, w, h),
        ];
        // the left eye's window: the frame's left half unless the eyes are swapped
        let x0 = |eye: u32| if (eye == 1) != cfg.swap_eyes { w } else { 0 };
        let in_frame = (cfg.layout == Layout::SideBySide && cfg.format == PixelFormat::Mjpg)
            .then(|| {
                Some([
                    maps[0].in_frame(cfg.width, x0(0))?,
                    maps[1].in_frame(cfg.width, x0(1))?,
                ])
            })
            .flatten();
        Assembler {
            format: cfg.format,
            swap_eyes: cfg.swap_eyes,
            decoders: [decoder(), decoder()],
            pool: (cfg.threads >= 2)
                .then(|| {
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(1)
                        .thread_name(|_| "camera-eye".into())
                        .build()
                        .map_err(|e| tracing::warn!("camera: second thread not started: {e}"))
                        .ok()
                })
                .flatten(),
            encoding: cfg.encoding,
            width: w,
            height: h,
            maps,
            raw: [vec![0; n], vec![0; n]],
            calibration: rig.rectified(),
            pose,
            in_frame,
        }
    }

    /// Side-by-side MJPEG: copy the eyes out of the decoded frame, then rectify them (the
    /// path before [`bands`], kept to compare against: benches/capture.rs). The same bytes.
    pub fn copy_eyes_out(&mut self) {
        self.in_frame = None;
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
        let n = self.raw[0].len();
        let ch = self.encoding.channels();
        let (lo, ro) = out[..2 * n].split_at_mut(n);
        let [d0, d1] = &mut self.decoders;
        let [r0, r1] = &mut self.raw;
        let [m0, m1] = &self.maps;
        let pool = self.pool.as_ref();
        // Which part of the device frame(s) each eye is.
        let (first, second) = if self.swap_eyes { (1, 0) } else { (0, 1) };
        match frames {
            // One JPEG holds both eyes: decode it once, rectifying both straight from it.
            Frames::One(f) if self.format == PixelFormat::Mjpg && self.in_frame.is_some() => {
                let [f0, f1] = self.in_frame.as_ref().expect("checked just above");
                bands::decode_and_rectify(pool, d0, &f.data, [f0, f1], ch, [lo, ro])
            }
            // The same with the eyes copied out first, then rectified side by side.
            Frames::One(f) if self.format == PixelFormat::Mjpg => {
                if self.swap_eyes {
                    d0.decode_split(&f.data, r1, r0)?;
                } else {
                    d0.decode_split(&f.data, r0, r1)?;
                }
                both(pool, || m0.remap(r0, ch, lo), || m1.remap(r1, ch, ro));
                Ok(())
            }
            // Each eye decodes its own half (or its own device's frame) and rectifies it.
            Frames::One(f) => {
                let half = self.width as usize;
                let (ra, rb) = both(
                    pool,
                    || {
                        d0.decode_window(&f.data, first * half, half, r0)?;
                        m0.remap(r0, ch, lo);
                        Ok(())
                    },
                    || {
                        d1.decode_window(&f.data, second * half, half, r1)?;
                        m1.remap(r1, ch, ro);
                        Ok(())
                    },
                );
                ra.and(rb)
            }
            Frames::Two(l, r) => {
                let (fa, fb) = if self.swap_eyes { (r, l) } else { (l, r) };
                let (ra, rb) = both(
                    pool,
                    || {
                        d0.decode(&fa.data, r0)?;
                        m0.remap(r0, ch, lo);
                        Ok(())
                    },
                    || {
                        d1.decode(&fb.data, r1)?;
                        m1.remap(r1, ch, ro);
                        Ok(())
                    },
                );
                ra.and(rb)
            }
        }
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

/// Runs `a` and `b`: `a` on the pool's thread and `b` here when there is a pool (a panic in
/// `a` resumes here), else one after the other.
fn both<A: Send, B: Send>(
    pool: Option<&rayon::ThreadPool>,
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    let Some(pool) = pool else {
        return (a(), b());
    };
    let mut ra = None;
    let rb = pool.in_place_scope(|s| {
        s.spawn(|_| ra = Some(a()));
        b()
    });
    // the scope ends after the spawned job (or resumes its panic), so `ra` is set
    (ra.expect("in_place_scope returns after its jobs"), rb)
}
