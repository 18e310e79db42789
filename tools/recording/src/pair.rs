//! One rectified stereo pair as read from a source, with its calibration and timing.

use shared_types::{ImageEncoding, Pose, StereoCalibration};

#[derive(Debug, Clone, Default)]
pub struct StereoPair {
    /// Position in the source, from 0.
    pub index: u64,
    /// Capture time, ns (recording log time, or index / fps for folders).
    pub time_ns: u64,
    pub width: u32,
    pub height: u32,
    pub encoding: ImageEncoding,
    pub left: Vec<u8>,
    pub right: Vec<u8>,
    pub calibration: StereoCalibration,
    /// `torso <- camera`, when the source knows it (a Middlebury folder or a bare `calib.txt`
    /// does not; the consumer then decides, e.g. the camera's mounted pose).
    pub camera_to_torso: Option<Pose>,
}

impl StereoPair {
    /// Bytes of one image.
    pub fn image_len(&self) -> usize {
        self.width as usize * self.height as usize * self.encoding.channels()
    }

    /// Checks that both images have the size the header says.
    pub fn check(&self) -> Result<(), String> {
        let n = self.image_len();
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "pair {} has an empty image ({}x{})",
                self.index, self.width, self.height
            ));
        }
        if self.left.len() != n || self.right.len() != n {
            return Err(format!(
                "pair {}: expected {} bytes per image for {}x{} {}, got left {} and right {}",
                self.index,
                n,
                self.width,
                self.height,
                self.encoding.ros_name(),
                self.left.len(),
                self.right.len()
            ));
        }
        Ok(())
    }

    /// FNV-1a of both images, to compare content across processes.
    pub fn checksum(&self) -> u64 {
        checksum(&[&self.left, &self.right])
    }
}

/// FNV-1a 64 over several byte slices in order.
pub fn checksum(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for &b in *p {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}
