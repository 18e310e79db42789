//! The few ROS 2 messages regrasp records, in CDR (XCDR1, little endian) as ROS 2 and Foxglove
//! read them: `sensor_msgs/msg/Image`, `CameraInfo` and `PointCloud2`.

/// Little-endian CDR encapsulation header.
const ENCAPSULATION: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Writes CDR; alignment is counted from the end of the encapsulation header.
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    pub fn new() -> Self {
        CdrWriter {
            buf: ENCAPSULATION.to_vec(),
        }
    }
    pub fn with_capacity(n: usize) -> Self {
        let mut buf = Vec::with_capacity(n + 64);
        buf.extend_from_slice(&ENCAPSULATION);
        CdrWriter { buf }
    }
    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }
    /// Appends the concatenation of `parts` as one `uint8[]`.
    pub fn bytes_concat(&mut self, parts: &[&[u8]]) {
        self.u32(parts.iter().map(|p| p.len()).sum::<usize>() as u32);
        for p in parts {
            self.buf.extend_from_slice(p);
        }
    }
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.f64(x);
        }
    }
    pub fn f64_array(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads CDR written by [`CdrWriter`] (or any little-endian XCDR1 writer).
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

/// A CDR message ended early or held an impossible length.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("malformed CDR at byte {at}: {what}")]
pub struct CdrError {
    pub at: usize,
    pub what: &'static str,
}

impl<'a> CdrReader<'a> {
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        if buf.len() < 4 {
            return Err(CdrError {
                at: 0,
                what: "shorter than the encapsulation header",
            });
        }
        if buf[1] != 0x01 {
            return Err(CdrError {
                at: 1,
                what: "not little-endian CDR",
            });
        }
        Ok(CdrReader { buf, pos: 4 })
    }
    fn align(&mut self, n: usize) {
        while !(self.pos - 4).is_multiple_of(n) {
            self.pos += 1;
        }
    }
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], CdrError> {
        if self.pos + n > self.buf.len() {
            return Err(CdrError { at: self.pos, what });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1, "u8")?[0])
    }
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        self.align(4);
        Ok(u32::from_le_bytes(self.take(4, "u32")?.try_into().unwrap()))
    }
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        self.align(4);
        Ok(i32::from_le_bytes(self.take(4, "i32")?.try_into().unwrap()))
    }
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        self.align(8);
        Ok(f64::from_le_bytes(self.take(8, "f64")?.try_into().unwrap()))
    }
    pub fn string(&mut self) -> Result<&'a str, CdrError> {
        let n = self.u32()? as usize;
        let raw = self.take(n, "string")?;
        let raw = raw.strip_suffix(&[0]).unwrap_or(raw);
        std::str::from_utf8(raw).map_err(|_| CdrError {
            at: self.pos,
            what: "string is not UTF-8",
        })
    }
    pub fn bytes(&mut self) -> Result<&'a [u8], CdrError> {
        let n = self.u32()? as usize;
        self.take(n, "byte sequence")
    }
    pub fn f64_seq(&mut self) -> Result<Vec<f64>, CdrError> {
        let n = self.u32()? as usize;
        if n > self.buf.len() {
            return Err(CdrError {
                at: self.pos,
                what: "sequence length",
            });
        }
        (0..n).map(|_| self.f64()).collect()
    }
    pub fn f64_array<const N: usize>(&mut self) -> Result<[f64; N], CdrError> {
        let mut a = [0.0; N];
        for v in a.iter_mut() {
            *v = self.f64()?;
        }
        Ok(a)
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq)]
pub struct RosHeader {
    pub stamp_ns: u64,
    pub frame_id: String,
}

fn write_header(w: &mut CdrWriter, h: &RosHeader) {
    w.i32((h.stamp_ns / 1_000_000_000) as i32);
    w.u32((h.stamp_ns % 1_000_000_000) as u32);
    w.string(&h.frame_id);
}

fn read_header(r: &mut CdrReader) -> Result<RosHeader, CdrError> {
    let sec = r.i32()?;
    let nsec = r.u32()?;
    let frame_id = r.string()?.to_string();
    Ok(RosHeader {
        stamp_ns: sec.max(0) as u64 * 1_000_000_000 + nsec as u64,
        frame_id,
    })
}

/// `sensor_msgs/msg/Image`, with the pixels borrowed from the message.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageView<'a> {
    pub header: RosHeader,
    pub height: u32,
    pub width: u32,
    pub encoding: &'a str,
    pub step: u32,
    pub data: &'a [u8],
}

pub fn write_image(
    header: &RosHeader,
    width: u32,
    height: u32,
    encoding: &str,
    channels: u32,
    data: &[u8],
) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(data.len() + 64);
    write_header(&mut w, header);
    w.u32(height);
    w.u32(width);
    w.string(encoding);
    w.u8(0);
    w.u32(width * channels);
    w.bytes(data);
    w.finish()
}

pub fn read_image(buf: &[u8]) -> Result<ImageView<'_>, CdrError> {
    let mut r = CdrReader::new(buf)?;
    let header = read_header(&mut r)?;
    let height = r.u32()?;
    let width = r.u32()?;
    let encoding = r.string()?;
    let _big_endian = r.u8()?;
    let step = r.u32()?;
    let data = r.bytes()?;
    Ok(ImageView {
        header,
        height,
        width,
        encoding,
        step,
        data,
    })
}

/// `sensor_msgs/msg/CameraInfo` of a rectified camera: K, R = I, P and the image size.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    pub header: RosHeader,
    pub width: u32,
    pub height: u32,
    pub k: [f64; 9],
    pub p: [f64; 12],
}

pub fn write_camera_info(c: &CameraInfo) -> Vec<u8> {
    let mut w = CdrWriter::new();
    write_header(&mut w, &c.header);
    w.u32(c.height);
    w.u32(c.width);
    w.string("plumb_bob");
    w.f64_seq(&[0.0; 5]);
    w.f64_array(&c.k);
    w.f64_array(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    w.f64_array(&c.p);
    w.u32(0); // binning_x
    w.u32(0); // binning_y
    for _ in 0..4 {
        w.u32(0); // roi x_offset, y_offset, height, width
    }
    w.u8(0); // roi do_rectify
    w.finish()
}

pub fn read_camera_info(buf: &[u8]) -> Result<CameraInfo, CdrError> {
    let mut r = CdrReader::new(buf)?;
    let header = read_header(&mut r)?;
    let height = r.u32()?;
    let width = r.u32()?;
    let _model = r.string()?;
    let _d = r.f64_seq()?;
    let k = r.f64_array::<9>()?;
    let _r = r.f64_array::<9>()?;
    let p = r.f64_array::<12>()?;
    Ok(CameraInfo {
        header,
        width,
        height,
        k,
        p,
    })
}

/// `sensor_msgs/msg/PointCloud2` of an organised xyz cloud (f32 x, y, z; NaN = no depth).
pub fn write_point_cloud_xyz(header: &RosHeader, width: u32, height: u32, xyz: &[u8]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(xyz.len() + 128);
    write_header(&mut w, header);
    w.u32(height);
    w.u32(width);
    w.u32(3);
    for (i, name) in ["x", "y", "z"].iter().enumerate() {
        w.string(name);
        w.u32(4 * i as u32);
        w.u8(7); // FLOAT32
        w.u32(1);
    }
    w.u8(0); // is_bigendian
    w.u32(12);
    w.u32(12 * width);
    w.bytes(xyz);
    w.u8(0); // is_dense: organised clouds hold NaNs
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_round_trip() {
        let h = RosHeader {
            stamp_ns: 3_000_000_007,
            frame_id: "camera_left".into(),
        };
        let data: Vec<u8> = (0..2 * 3 * 3).map(|i| i as u8).collect();
        let msg = write_image(&h, 3, 2, "rgb8", 3, &data);
        let v = read_image(&msg).unwrap();
        assert_eq!(v.header, h);
        assert_eq!((v.width, v.height, v.encoding, v.step), (3, 2, "rgb8", 9));
        assert_eq!(v.data, &data[..]);
        // Any truncation is an error, never a panic.
        for cut in 0..msg.len() {
            assert!(read_image(&msg[..cut]).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn camera_info_round_trip() {
        let c = CameraInfo {
            header: RosHeader {
                stamp_ns: 5,
                frame_id: "camera_right".into(),
            },
            width: 640,
            height: 480,
            k: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0],
            p: [
                500.0, 0.0, 330.0, -60.0, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
        };
        assert_eq!(read_camera_info(&write_camera_info(&c)).unwrap(), c);
    }

    #[test]
    fn alignment_follows_the_encapsulation_header() {
        let mut w = CdrWriter::new();
        w.u8(1);
        w.f64(2.0);
        let b = w.finish();
        assert_eq!(b.len(), 4 + 8 + 8);
        assert_eq!(&b[12..20], &2.0f64.to_le_bytes());
    }
}
