//! Streaming reader of stereo pairs from an MCAP recording: a sans-io linear pass over the file
//! through a small buffer, so memory stays at one pair whatever the file size.

use crate::cdr;
use crate::mcap_write::CALIBRATION_METADATA;
use crate::pair::StereoPair;
use crate::{RecordingError, Result, io_err};
use shared_types::{ImageEncoding, Pose, StereoCalibration};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    LeftImage,
    RightImage,
    LeftInfo,
    RightInfo,
}

/// Half of a pair waiting for its partner.
#[derive(Default)]
struct Pending {
    seq: Option<u32>,
    time_ns: u64,
    width: u32,
    height: u32,
    encoding: Option<ImageEncoding>,
    data: Vec<u8>,
}

pub struct McapPairReader {
    file: File,
    reader: mcap::sans_io::LinearReader,
    st: ReaderState,
}

/// Everything but the byte reader, so records borrowed from the reader can be handled in place.
struct ReaderState {
    path: PathBuf,
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, Role>,
    /// The stereo stream being read (topic prefix); the first seen unless chosen.
    stream: Option<String>,
    left: Pending,
    right: Pending,
    metadata_calibration: Option<(StereoCalibration, Option<Pose>)>,
    left_info: Option<cdr::CameraInfo>,
    right_info: Option<cdr::CameraInfo>,
    pairs: u64,
    bytes_read: u64,
}

fn parse_calibration(
    m: &BTreeMap<String, String>,
) -> std::result::Result<(StereoCalibration, Option<Pose>), String> {
    let num = |k: &str| -> std::result::Result<f64, String> {
        m.get(k)
            .ok_or(format!("metadata `{CALIBRATION_METADATA}` lacks `{k}`"))?
            .parse::<f64>()
            .map_err(|_| format!("metadata `{k}` is not a number"))
    };
    let c = StereoCalibration {
        fx: num("fx")?,
        fy: num("fy")?,
        cx_left: num("cx_left")?,
        cx_right: num("cx_right")?,
        cy: num("cy")?,
        baseline_m: num("baseline_m")?,
    };
    c.validate().map_err(|e| e.to_string())?;
    let (r, t) = (
        m.get("camera_to_torso.rotation"),
        m.get("camera_to_torso.translation"),
    );
    if r.is_none() && t.is_none() {
        return Ok((c, None));
    }
    let mut pose = Pose::IDENTITY;
    if let Some(r) = r {
        pose.rotation =
            serde_json::from_str(r).map_err(|e| format!("camera_to_torso.rotation: {e}"))?;
    }
    if let Some(t) = t {
        pose.translation =
            serde_json::from_str(t).map_err(|e| format!("camera_to_torso.translation: {e}"))?;
    }
    Ok((c, Some(pose)))
}

/// Calibration from the two camera infos of a rectified pair.
fn calibration_from_infos(
    l: &cdr::CameraInfo,
    r: &cdr::CameraInfo,
) -> std::result::Result<StereoCalibration, String> {
    let fx = r.p[0];
    let c = StereoCalibration {
        fx: l.k[0],
        fy: l.k[4],
        cx_left: l.k[2],
        cx_right: r.k[2],
        cy: l.k[5],
        baseline_m: if fx != 0.0 { -r.p[3] / fx } else { 0.0 },
    };
    if (l.k[5] - r.k[5]).abs() > 1e-6 {
        return Err(format!(
            "not rectified: left cy {} differs from right cy {}",
            l.k[5], r.k[5]
        ));
    }
    c.validate().map_err(|e| e.to_string())?;
    Ok(c)
}

impl McapPairReader {
    pub fn open(path: &Path, stream: Option<&str>) -> Result<Self> {
        let file = File::open(path).map_err(|e| io_err(path, e))?;
        Ok(McapPairReader {
            file,
            reader: mcap::sans_io::LinearReader::new(),
            st: ReaderState {
                path: path.to_path_buf(),
                schemas: HashMap::new(),
                channels: HashMap::new(),
                stream: stream.map(str::to_string),
                left: Pending::default(),
                right: Pending::default(),
                metadata_calibration: None,
                left_info: None,
                right_info: None,
                pairs: 0,
                bytes_read: 0,
            },
        })
    }

    /// Bytes consumed from the file so far.
    pub fn bytes_read(&self) -> u64 {
        self.st.bytes_read
    }

    /// Reads the next complete pair into `pair` (reusing its buffers). `Ok(false)` at the end.
    pub fn next_into(&mut self, pair: &mut StereoPair) -> Result<bool> {
        let st = &mut self.st;
        loop {
            let event = match self.reader.next_event() {
                None => {
                    if st.pairs == 0 {
                        return Err(st.corrupt("no stereo pair found (no /<stream>/left/image_raw and right/image_raw channels)".into()));
                    }
                    return Ok(false);
                }
                Some(Err(e)) => {
                    let msg = match e {
                        mcap::McapError::UnexpectedEof => {
                            "file ends in the middle of a record (truncated?)".to_string()
                        }
                        e => e.to_string(),
                    };
                    return Err(st.corrupt(msg));
                }
                Some(Ok(ev)) => ev,
            };
            let (opcode, data) = match event {
                mcap::sans_io::LinearReadEvent::ReadRequest(n) => {
                    let buf = self.reader.insert(n.max(64 * 1024));
                    let got = match self.file.read(buf) {
                        Ok(g) => g,
                        Err(e) => return Err(io_err(&st.path, e)),
                    };
                    self.reader.notify_read(got);
                    st.bytes_read += got as u64;
                    continue;
                }
                mcap::sans_io::LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let record = match mcap::parse_record(opcode, data) {
                Ok(r) => r,
                Err(e) => return Err(st.corrupt(e.to_string())),
            };
            match record {
                mcap::records::Record::Schema { header, .. } => {
                    st.schemas.insert(header.id, header.name.clone());
                }
                mcap::records::Record::Channel(ch) => {
                    let schema = st.schemas.get(&ch.schema_id).cloned().unwrap_or_default();
                    if let Some(role) = st.role_of(&ch.topic, &schema) {
                        st.channels.insert(ch.id, role);
                    }
                }
                mcap::records::Record::Metadata(m) if m.name == CALIBRATION_METADATA => {
                    match parse_calibration(&m.metadata) {
                        Ok(c) => st.metadata_calibration = Some(c),
                        Err(message) => {
                            return Err(RecordingError::Calibration {
                                path: st.path.display().to_string(),
                                message,
                            });
                        }
                    }
                }
                mcap::records::Record::Message { header, data } => {
                    let Some(&role) = st.channels.get(&header.channel_id) else {
                        continue;
                    };
                    if st.take_message(role, header.sequence, header.log_time, &data, pair)?
                        == Some(true)
                    {
                        return Ok(true);
                    }
                }
                _ => {}
            }
        }
    }
}

impl ReaderState {
    fn corrupt(&self, message: String) -> RecordingError {
        RecordingError::Corrupt {
            path: self.path.display().to_string(),
            message: format!(
                "{message} (after {} complete pair(s), {} bytes read)",
                self.pairs, self.bytes_read
            ),
        }
    }

    fn role_of(&mut self, topic: &str, schema: &str) -> Option<Role> {
        let (prefix, role) = if let Some(p) = topic.strip_suffix("/left/image_raw") {
            (p, Role::LeftImage)
        } else if let Some(p) = topic.strip_suffix("/right/image_raw") {
            (p, Role::RightImage)
        } else if let Some(p) = topic.strip_suffix("/left/camera_info") {
            (p, Role::LeftInfo)
        } else if let Some(p) = topic.strip_suffix("/right/camera_info") {
            (p, Role::RightInfo)
        } else {
            return None;
        };
        let expected = match role {
            Role::LeftImage | Role::RightImage => crate::schemas::IMAGE_NAME,
            _ => crate::schemas::CAMERA_INFO_NAME,
        };
        if schema != expected {
            return None;
        }
        let prefix = prefix.trim_start_matches('/');
        match &self.stream {
            Some(s) if s != prefix => None,
            Some(_) => Some(role),
            None => {
                self.stream = Some(prefix.to_string());
                Some(role)
            }
        }
    }

    /// Handles one message of a stereo channel; `Some(true)` when `pair` was completed.
    fn take_message(
        &mut self,
        role: Role,
        seq: u32,
        time_ns: u64,
        data: &[u8],
        pair: &mut StereoPair,
    ) -> Result<Option<bool>> {
        match role {
            Role::LeftInfo | Role::RightInfo => {
                let info = cdr::read_camera_info(data)
                    .map_err(|e| self.corrupt(format!("camera_info: {e}")))?;
                if role == Role::LeftInfo {
                    self.left_info = Some(info);
                } else {
                    self.right_info = Some(info);
                }
                Ok(None)
            }
            Role::LeftImage | Role::RightImage => {
                let img = cdr::read_image(data).map_err(|e| self.corrupt(format!("image: {e}")))?;
                let encoding = match img.encoding {
                    "rgb8" => ImageEncoding::Rgb8,
                    "mono8" => ImageEncoding::Mono8,
                    other => {
                        return Err(self.corrupt(format!(
                            "unsupported image encoding `{other}` (rgb8 and mono8 are)"
                        )));
                    }
                };
                let expected = img.width as usize * img.height as usize * encoding.channels();
                if img.data.len() != expected
                    || img.step as usize != img.width as usize * encoding.channels()
                {
                    return Err(self.corrupt(format!(
                        "image of {}x{} {} holds {} bytes with step {}, expected {expected}",
                        img.width,
                        img.height,
                        img.encoding,
                        img.data.len(),
                        img.step
                    )));
                }
                let p = if role == Role::LeftImage {
                    &mut self.left
                } else {
                    &mut self.right
                };
                p.seq = Some(seq);
                p.time_ns = time_ns;
                p.width = img.width;
                p.height = img.height;
                p.encoding = Some(encoding);
                p.data.clear();
                p.data.extend_from_slice(img.data);
                if self.left.seq.is_none() || self.left.seq != self.right.seq {
                    return Ok(None);
                }
                // Both halves of one index: complete the pair.
                let (calibration, pose) = self.calibration()?;
                let (l, r) = (&mut self.left, &mut self.right);
                if (l.width, l.height, l.encoding) != (r.width, r.height, r.encoding) {
                    return Err(RecordingError::Corrupt {
                        path: self.path.display().to_string(),
                        message: format!(
                            "pair {}: left is {}x{}, right is {}x{}",
                            seq, l.width, l.height, r.width, r.height
                        ),
                    });
                }
                pair.index = self.pairs;
                pair.time_ns = l.time_ns;
                pair.width = l.width;
                pair.height = l.height;
                pair.encoding = l.encoding.unwrap_or_default();
                std::mem::swap(&mut pair.left, &mut l.data);
                std::mem::swap(&mut pair.right, &mut r.data);
                pair.calibration = calibration;
                pair.camera_to_torso = pose;
                l.seq = None;
                r.seq = None;
                self.pairs += 1;
                Ok(Some(true))
            }
        }
    }

    fn calibration(&self) -> Result<(StereoCalibration, Option<Pose>)> {
        if let Some(c) = self.metadata_calibration {
            return Ok(c);
        }
        match (&self.left_info, &self.right_info) {
            (Some(l), Some(r)) => {
                calibration_from_infos(l, r)
                    .map(|c| (c, None))
                    .map_err(|message| RecordingError::Calibration {
                        path: self.path.display().to_string(),
                        message,
                    })
            }
            _ => Err(RecordingError::Calibration {
                path: self.path.display().to_string(),
                message: format!(
                    "missing calibration: no `{CALIBRATION_METADATA}` metadata and no left/right camera_info before the first pair"
                ),
            }),
        }
    }
}
