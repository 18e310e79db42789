//! Synthetic recordings: a replayable MCAP (the stereo pair on `/stereo_frame/...` with its
//! calibration, as `regrasp replay` reads it) with the ground truth beside each frame.
//!
//! Ground-truth channels (MCAP sequence = frame index, as for the images):
//!
//! | topic | schema | content |
//! |---|---|---|
//! | `/synth/ground_truth/disparity` | `sensor_msgs/msg/Image`, encoding `32FC1` | left disparity (px), little-endian f32, `inf` = no surface |
//! | `/synth/ground_truth/instance` | `sensor_msgs/msg/Image`, `mono8` | instance ids: 0 none, 1 floor, 2 table, 3 object, 4+k clutter k |
//! | `/synth/ground_truth/grasp` | `sensor_msgs/msg/Image`, `mono8` | 1 + grasp region index of the object, 0 = not graspable |
//! | `/synth/ground_truth/depth` | `sensor_msgs/msg/Image`, `32FC1` | depth along the optical axis (m), `inf` = no surface |
//! | `/synth/ground_truth/normal` | `sensor_msgs/msg/Image`, `32FC3` | unit surface normal (camera frame, facing the camera), 0 = no surface |
//! | `/synth/ground_truth/visible_right` | `sensor_msgs/msg/Image`, `mono8` | 1 where the surface point is also seen by the right eye (non-occluded) |
//! | `/synth/ground_truth` | JSON ([`GroundTruthMeta`]) | scene (object, class, placement, poses, clutter), camera pose, calibration |

use crate::camera::{StereoCamera, iso_to_pose, pose_to_iso};
use crate::error::{Result, SynthError, io_err};
use crate::render::{GroundTruth, RenderedPair};
use crate::scene::Scene;
use recording::cdr::{self, RosHeader};
use recording::mcap_write::RecordingWriter;
use recording::schemas;
use serde::{Deserialize, Serialize};
use shared_types::{ImageEncoding, Pose};
use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};

pub const STREAM: &str = "stereo_frame";
pub const TOPIC_META: &str = "/synth/ground_truth";
pub const TOPIC_DISPARITY: &str = "/synth/ground_truth/disparity";
pub const TOPIC_INSTANCE: &str = "/synth/ground_truth/instance";
pub const TOPIC_GRASP: &str = "/synth/ground_truth/grasp";
pub const TOPIC_DEPTH: &str = "/synth/ground_truth/depth";
pub const TOPIC_NORMAL: &str = "/synth/ground_truth/normal";
pub const TOPIC_VISIBLE_RIGHT: &str = "/synth/ground_truth/visible_right";

/// Calibration numbers as JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationJson {
    pub fx: f64,
    pub fy: f64,
    pub cx_left: f64,
    pub cx_right: f64,
    pub cy: f64,
    pub baseline_m: f64,
}

/// The JSON message of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruthMeta {
    pub index: u32,
    pub width: u32,
    pub height: u32,
    pub scene: Scene,
    /// `torso <- camera` (left eye).
    #[serde(with = "crate::camera::pose_serde")]
    pub camera_to_torso: Pose,
    /// `camera <- object`.
    #[serde(with = "crate::camera::pose_serde")]
    pub object_to_camera: Pose,
    pub calibration: CalibrationJson,
    /// Names of the object's grasp regions; grasp label k is region k − 1.
    pub grasp_regions: Vec<String>,
}

/// One frame's ground truth as read back.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruthFrame {
    pub meta: GroundTruthMeta,
    pub disparity: Vec<f32>,
    pub depth: Vec<f32>,
    pub normal: Vec<[f32; 3]>,
    pub visible_right: Vec<u8>,
    pub instance: Vec<u8>,
    pub grasp: Vec<u8>,
}

pub fn calibration_json(camera: &StereoCamera) -> CalibrationJson {
    let c = &camera.calibration;
    CalibrationJson {
        fx: c.fx,
        fy: c.fy,
        cx_left: c.cx_left,
        cx_right: c.cx_right,
        cy: c.cy,
        baseline_m: c.baseline_m,
    }
}

pub fn meta_for(
    scene: &Scene,
    camera: &StereoCamera,
    grasp_regions: Vec<String>,
) -> GroundTruthMeta {
    let obj = pose_to_iso(&scene.object_to_torso);
    GroundTruthMeta {
        index: scene.index,
        width: camera.width,
        height: camera.height,
        scene: scene.clone(),
        camera_to_torso: camera.pose(),
        object_to_camera: iso_to_pose(&(camera.camera_to_torso.inverse() * obj)),
        calibration: calibration_json(camera),
        grasp_regions,
    }
}

fn image_msg(
    stamp_ns: u64,
    w: u32,
    h: u32,
    encoding: &str,
    bytes_per_px: u32,
    data: &[u8],
) -> Vec<u8> {
    cdr::write_image(
        &RosHeader {
            stamp_ns,
            frame_id: "camera".into(),
        },
        w,
        h,
        encoding,
        bytes_per_px,
        data,
    )
}

/// Writes one frame: the stereo pair (and, with the first frame, the calibration) and its
/// ground truth.
pub fn write_frame(
    w: &mut RecordingWriter,
    time_ns: u64,
    camera: &StereoCamera,
    pair: &RenderedPair,
    meta: &GroundTruthMeta,
) -> Result<()> {
    let (wd, ht) = (pair.width as u32, pair.height as u32);
    let i = meta.index;
    w.write_stereo(
        STREAM,
        i,
        time_ns,
        wd,
        ht,
        ImageEncoding::Rgb8,
        &pair.left,
        &pair.right,
        &camera.calibration,
        &camera.pose(),
    )?;
    let floats =
        |v: &mut dyn Iterator<Item = f32>| -> Vec<u8> { v.flat_map(|x| x.to_le_bytes()).collect() };
    let disp = floats(&mut pair.gt.disparity.iter().copied());
    let depth = floats(&mut pair.gt.depth.iter().copied());
    let normal = floats(&mut pair.gt.normal.iter().flatten().copied());
    let schema = schemas::image();
    for (topic, encoding, bytes_per_pixel, data) in [
        (TOPIC_DISPARITY, "32FC1", 4, &disp),
        (TOPIC_DEPTH, "32FC1", 4, &depth),
        (TOPIC_NORMAL, "32FC3", 12, &normal),
        (TOPIC_VISIBLE_RIGHT, "mono8", 1, &pair.gt.visible_right),
    ] {
        w.write_cdr(
            topic,
            schemas::IMAGE_NAME,
            &schema,
            i,
            time_ns,
            &image_msg(time_ns, wd, ht, encoding, bytes_per_pixel, data),
        )?;
    }
    w.write_cdr(
        TOPIC_INSTANCE,
        schemas::IMAGE_NAME,
        &schema,
        i,
        time_ns,
        &image_msg(time_ns, wd, ht, "mono8", 1, &pair.gt.instance),
    )?;
    w.write_cdr(
        TOPIC_GRASP,
        schemas::IMAGE_NAME,
        &schema,
        i,
        time_ns,
        &image_msg(time_ns, wd, ht, "mono8", 1, &pair.gt.grasp),
    )?;
    let json = serde_json::to_value(meta)
        .map_err(|e| SynthError::Usage(format!("ground truth JSON: {e}")))?;
    w.write_json(TOPIC_META, time_ns, &json)?;
    Ok(())
}

#[derive(Default)]
struct Partial {
    meta: Option<GroundTruthMeta>,
    disparity: Option<Vec<f32>>,
    depth: Option<Vec<f32>>,
    normal: Option<Vec<[f32; 3]>>,
    visible_right: Option<Vec<u8>>,
    instance: Option<Vec<u8>>,
    grasp: Option<Vec<u8>>,
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// Reads every frame's ground truth of a recording written by [`write_frame`], in index order.
/// Streams the file; holds the ground truth (not the images) in memory.
pub fn read_ground_truth(path: &Path) -> Result<Vec<GroundTruthFrame>> {
    let bad = |m: String| SynthError::GroundTruth {
        path: PathBuf::from(path),
        message: m,
    };
    let mut file = std::fs::File::open(path).map_err(|e| io_err(path, e))?;
    let mut reader = mcap::sans_io::LinearReader::new();
    let mut topics: HashMap<u16, String> = HashMap::new();
    let mut frames: BTreeMap<u32, Partial> = BTreeMap::new();
    while let Some(event) = reader.next_event() {
        let event = event.map_err(|e| bad(format!("corrupt MCAP: {e}")))?;
        let (opcode, data) = match event {
            mcap::sans_io::LinearReadEvent::ReadRequest(n) => {
                let buf = reader.insert(n.max(64 * 1024));
                let got = file.read(buf).map_err(|e| io_err(path, e))?;
                reader.notify_read(got);
                continue;
            }
            mcap::sans_io::LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        match mcap::parse_record(opcode, data)
            .map_err(|e| bad(format!("corrupt MCAP record: {e}")))?
        {
            mcap::records::Record::Channel(ch) if ch.topic.starts_with(TOPIC_META) => {
                topics.insert(ch.id, ch.topic.clone());
            }
            mcap::records::Record::Message { header, data } => {
                let Some(topic) = topics.get(&header.channel_id) else {
                    continue;
                };
                match topic.as_str() {
                    TOPIC_META => {
                        let m: GroundTruthMeta = serde_json::from_slice(&data)
                            .map_err(|e| bad(format!("{TOPIC_META}: {e}")))?;
                        let index = m.index;
                        frames.entry(index).or_default().meta = Some(m);
                    }
                    t => {
                        let img = cdr::read_image(&data).map_err(|e| bad(format!("{t}: {e:?}")))?;
                        let n = img.width as usize * img.height as usize;
                        let f = frames.entry(header.sequence).or_default();
                        match (t, img.encoding) {
                            (TOPIC_DISPARITY, "32FC1") if img.data.len() == 4 * n => {
                                f.disparity = Some(f32s(img.data));
                            }
                            (TOPIC_DEPTH, "32FC1") if img.data.len() == 4 * n => {
                                f.depth = Some(f32s(img.data));
                            }
                            (TOPIC_NORMAL, "32FC3") if img.data.len() == 12 * n => {
                                let v = f32s(img.data);
                                f.normal =
                                    Some(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
                            }
                            (TOPIC_VISIBLE_RIGHT, "mono8") if img.data.len() == n => {
                                f.visible_right = Some(img.data.to_vec())
                            }
                            (TOPIC_INSTANCE, "mono8") if img.data.len() == n => {
                                f.instance = Some(img.data.to_vec())
                            }
                            (TOPIC_GRASP, "mono8") if img.data.len() == n => {
                                f.grasp = Some(img.data.to_vec())
                            }
                            (
                                TOPIC_DISPARITY | TOPIC_DEPTH | TOPIC_NORMAL | TOPIC_VISIBLE_RIGHT
                                | TOPIC_INSTANCE | TOPIC_GRASP,
                                e,
                            ) => {
                                return Err(bad(format!(
                                    "{t}: unexpected encoding `{e}` or size {} for {}x{}",
                                    img.data.len(),
                                    img.width,
                                    img.height
                                )));
                            }
                            _ => {}
                        }
                    }
                }
            }
            _ => {}
        }
    }
    frames
        .into_iter()
        .map(|(i, p)| {
            let missing = |what: &str| bad(format!("frame {i} lacks its {what}"));
            let meta = p.meta.ok_or_else(|| missing(TOPIC_META))?;
            let disparity = p.disparity.ok_or_else(|| missing(TOPIC_DISPARITY))?;
            let n = meta.width as usize * meta.height as usize;
            if disparity.len() != n {
                return Err(bad(format!(
                    "frame {i}: disparity has {} pixels, expected {n}",
                    disparity.len()
                )));
            }
            Ok(GroundTruthFrame {
                meta,
                disparity,
                depth: p.depth.ok_or_else(|| missing(TOPIC_DEPTH))?,
                normal: p.normal.ok_or_else(|| missing(TOPIC_NORMAL))?,
                visible_right: p
                    .visible_right
                    .ok_or_else(|| missing(TOPIC_VISIBLE_RIGHT))?,
                instance: p.instance.ok_or_else(|| missing(TOPIC_INSTANCE))?,
                grasp: p.grasp.ok_or_else(|| missing(TOPIC_GRASP))?,
            })
        })
        .collect()
}

impl GroundTruthFrame {
    /// Whether this frame matches rendered ground truth exactly.
    pub fn matches(&self, gt: &GroundTruth) -> bool {
        let same = |a: &[f32], b: &[f32]| {
            a.len() == b.len()
                && a.iter()
                    .zip(b)
                    .all(|(x, y)| x == y || (x.is_infinite() && y.is_infinite()))
        };
        same(&self.disparity, &gt.disparity)
            && same(&self.depth, &gt.depth)
            && self.normal == gt.normal
            && self.visible_right == gt.visible_right
            && self.instance == gt.instance
            && self.grasp == gt.grasp
    }
}
