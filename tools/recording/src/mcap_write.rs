//! Writing recordings: stereo pairs as `sensor_msgs/msg/Image` + `CameraInfo` (CDR), clouds as
//! `PointCloud2`, everything else as JSON; the calibration as a `regrasp.calibration` metadata
//! record. Channels are named `/<stream>/left/image_raw`, `/<stream>/right/camera_info`, ...

use crate::cdr::{self, CameraInfo, RosHeader};
use crate::{RecordingError, Result, io_err, schemas};
use shared_types::{ImageEncoding, Pose, StereoCalibration};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Chunk compression of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    None,
    #[default]
    Lz4,
    Zstd,
}

impl std::str::FromStr for Compression {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "none" => Ok(Compression::None),
            "lz4" => Ok(Compression::Lz4),
            "zstd" => Ok(Compression::Zstd),
            _ => Err(format!(
                "unknown compression `{s}`; expected none, lz4 or zstd"
            )),
        }
    }
}

/// Name of the metadata record holding the stereo calibration.
pub const CALIBRATION_METADATA: &str = "regrasp.calibration";

/// Calibration as metadata key/values (numbers as decimal strings, pose as JSON arrays).
pub fn calibration_metadata(
    c: &StereoCalibration,
    pose: &Pose,
    width: u32,
    height: u32,
) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    for (k, v) in [
        ("fx", c.fx),
        ("fy", c.fy),
        ("cx_left", c.cx_left),
        ("cx_right", c.cx_right),
        ("cy", c.cy),
        ("baseline_m", c.baseline_m),
    ] {
        m.insert(k.to_string(), format!("{v:?}"));
    }
    m.insert("width".into(), width.to_string());
    m.insert("height".into(), height.to_string());
    m.insert(
        "camera_to_torso.rotation".into(),
        serde_json::to_string(&pose.rotation).unwrap_or_default(),
    );
    m.insert(
        "camera_to_torso.translation".into(),
        serde_json::to_string(&pose.translation).unwrap_or_default(),
    );
    m
}

/// The two `CameraInfo`s of a rectified pair: the right projection carries `-fx * baseline`.
pub fn camera_infos(
    c: &StereoCalibration,
    width: u32,
    height: u32,
    stamp_ns: u64,
) -> (CameraInfo, CameraInfo) {
    let k = |cx: f64| [c.fx, 0.0, cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0];
    let p = |cx: f64, tx: f64| [c.fx, 0.0, cx, tx, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0];
    let left = CameraInfo {
        header: RosHeader {
            stamp_ns,
            frame_id: "camera".into(),
        },
        width,
        height,
        k: k(c.cx_left),
        p: p(c.cx_left, 0.0),
    };
    let right = CameraInfo {
        header: RosHeader {
            stamp_ns,
            frame_id: "camera_right".into(),
        },
        width,
        height,
        k: k(c.cx_right),
        p: p(c.cx_right, -c.fx * c.baseline_m),
    };
    (left, right)
}

pub struct RecordingWriter {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: HashMap<String, u16>,
    seq: HashMap<u16, u32>,
    calibration_written: bool,
    messages: u64,
}

impl RecordingWriter {
    pub fn create(path: &Path, compression: Compression) -> Result<Self> {
        let file = File::create(path).map_err(|e| io_err(path, e))?;
        let compression = match compression {
            Compression::None => None,
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::Zstd => Some(mcap::Compression::Zstd),
        };
        let writer = mcap::WriteOptions::new()
            .compression(compression)
            .profile("ros2")
            .library(concat!("regrasp ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(4 * 1024 * 1024))
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| Self::err(path, e))?;
        Ok(RecordingWriter {
            path: path.to_path_buf(),
            writer: Some(writer),
            channels: HashMap::new(),
            seq: HashMap::new(),
            calibration_written: false,
            messages: 0,
        })
    }

    fn err(path: &Path, e: mcap::McapError) -> RecordingError {
        RecordingError::Invalid {
            path: path.display().to_string(),
            message: format!("MCAP write failed: {e}"),
        }
    }

    fn w(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>> {
        let path = self.path.display().to_string();
        self.writer.as_mut().ok_or(RecordingError::Invalid {
            path,
            message: "recording already finished".into(),
        })
    }

    fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema_encoding: &str,
        schema: &str,
        message_encoding: &str,
    ) -> Result<u16> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let path = self.path.clone();
        let w = self.w()?;
        let sid = w
            .add_schema(schema_name, schema_encoding, schema.as_bytes())
            .map_err(|e| Self::err(&path, e))?;
        let id = w
            .add_channel(sid, topic, message_encoding, &BTreeMap::new())
            .map_err(|e| Self::err(&path, e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn write(
        &mut self,
        channel: u16,
        sequence: Option<u32>,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<()> {
        let sequence = sequence.unwrap_or_else(|| {
            let s = self.seq.entry(channel).or_insert(0);
            *s += 1;
            *s
        });
        let path = self.path.clone();
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence,
            log_time,
            publish_time,
        };
        self.w()?
            .write_to_known_channel(&header, data)
            .map_err(|e| Self::err(&path, e))?;
        self.messages += 1;
        Ok(())
    }

    /// Stores the calibration once, as a metadata record.
    pub fn write_calibration(
        &mut self,
        c: &StereoCalibration,
        pose: &Pose,
        width: u32,
        height: u32,
    ) -> Result<()> {
        if self.calibration_written {
            return Ok(());
        }
        let path = self.path.clone();
        let metadata = mcap::records::Metadata {
            name: CALIBRATION_METADATA.into(),
            metadata: calibration_metadata(c, pose, width, height),
        };
        self.w()?
            .write_metadata(&metadata)
            .map_err(|e| Self::err(&path, e))?;
        self.calibration_written = true;
        Ok(())
    }

    /// Writes one stereo pair: both images, both camera infos. `index` becomes the MCAP sequence
    /// of the four messages so a reader pairs them.
    #[allow(clippy::too_many_arguments)]
    pub fn write_stereo(
        &mut self,
        stream: &str,
        index: u32,
        log_time_ns: u64,
        width: u32,
        height: u32,
        encoding: ImageEncoding,
        left: &[u8],
        right: &[u8],
        calibration: &StereoCalibration,
        camera_to_torso: &Pose,
    ) -> Result<()> {
        self.write_calibration(calibration, camera_to_torso, width, height)?;
        let ch = encoding.channels() as u32;
        for (side, data, frame) in [("left", left, "camera"), ("right", right, "camera_right")] {
            let id = self.channel(
                &format!("/{stream}/{side}/image_raw"),
                schemas::IMAGE_NAME,
                "ros2msg",
                &schemas::image(),
                "cdr",
            )?;
            let msg = cdr::write_image(
                &RosHeader {
                    stamp_ns: log_time_ns,
                    frame_id: frame.into(),
                },
                width,
                height,
                encoding.ros_name(),
                ch,
                data,
            );
            self.write(id, Some(index), log_time_ns, log_time_ns, &msg)?;
        }
        let (li, ri) = camera_infos(calibration, width, height, log_time_ns);
        for (side, info) in [("left", li), ("right", ri)] {
            let id = self.channel(
                &format!("/{stream}/{side}/camera_info"),
                schemas::CAMERA_INFO_NAME,
                "ros2msg",
                &schemas::camera_info(),
                "cdr",
            )?;
            self.write(
                id,
                Some(index),
                log_time_ns,
                log_time_ns,
                &cdr::write_camera_info(&info),
            )?;
        }
        Ok(())
    }

    /// Writes an organised xyz cloud (`12 * width * height` bytes of little-endian f32).
    pub fn write_point_cloud(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        frame_id: &str,
        width: u32,
        height: u32,
        xyz: &[u8],
    ) -> Result<()> {
        let id = self.channel(
            topic,
            schemas::POINT_CLOUD2_NAME,
            "ros2msg",
            &schemas::point_cloud2(),
            "cdr",
        )?;
        let msg = cdr::write_point_cloud_xyz(
            &RosHeader {
                stamp_ns: log_time_ns,
                frame_id: frame_id.into(),
            },
            width,
            height,
            xyz,
        );
        self.write(id, None, log_time_ns, log_time_ns, &msg)
    }

    /// Writes a JSON message on `topic`.
    pub fn write_json(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        value: &serde_json::Value,
    ) -> Result<()> {
        let title = topic.trim_start_matches('/').replace('/', ".");
        let id = self.channel(
            topic,
            &format!("regrasp.{title}"),
            "jsonschema",
            &schemas::json_object(&title),
            "json",
        )?;
        let data = serde_json::to_vec(value).unwrap_or_default();
        self.write(id, None, log_time_ns, log_time_ns, &data)
    }

    /// Writes an already-encoded CDR message of a ROS 2 type on `topic`.
    pub fn write_cdr(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &str,
        sequence: u32,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<()> {
        let id = self.channel(topic, schema_name, "ros2msg", schema, "cdr")?;
        self.write(id, Some(sequence), log_time_ns, log_time_ns, data)
    }

    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<()> {
        let path = self.path.clone();
        if let Some(mut w) = self.writer.take() {
            w.finish().map_err(|e| Self::err(&path, e))?;
        }
        Ok(())
    }
}

impl Drop for RecordingWriter {
    fn drop(&mut self) {
        if let Some(mut w) = self.writer.take() {
            let _ = w.finish();
        }
    }
}
