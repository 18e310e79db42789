//! The crop I^R (paper Fig. 2(c)): the left image around the projection of C^G, as the grey
//! image Canny runs on and the YCbCr planes the grasp-point features are computed on.

use crate::object::ObjectCloud;

/// A pixel rectangle of the left image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rect {
    /// First column.
    pub x: u32,
    /// First row.
    pub y: u32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

impl Rect {
    /// Pixels inside.
    pub fn area(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Whether image pixel (x, y) is inside.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x && y >= self.y && x < self.x + self.width && y < self.y + self.height
    }
}

/// The bounding rectangle of the object's pixels, grown by `margin_px` on each side and
/// clipped to the image; `None` for an object without pixels.
pub fn object_rect(object: &ObjectCloud, margin_px: u32) -> Option<Rect> {
    let w = object.width;
    if w == 0 || object.pixels.is_empty() {
        return None;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
    for &i in &object.pixels {
        let (x, y) = (i % w, i / w);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    let x0 = x0.saturating_sub(margin_px);
    let y0 = y0.saturating_sub(margin_px);
    let x1 = (x1 + margin_px).min(w - 1);
    let y1 = (y1 + margin_px).min(object.height - 1);
    Some(Rect {
        x: x0,
        y: y0,
        width: x1 - x0 + 1,
        height: y1 - y0 + 1,
    })
}

/// The crop's pixels: grey (BT.601 luma, 8 bit) for the edge detector, and Y, Cb, Cr in
/// `[0, 1]` (Cb and Cr centred on 0) for the filter bank. Row-major, `rect.width` per row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Crop {
    /// Where the crop lies in the image.
    pub rect: Rect,
    /// Grey levels.
    pub gray: Vec<u8>,
    /// Luma.
    pub y: Vec<f32>,
    /// Blue-difference chroma.
    pub cb: Vec<f32>,
    /// Red-difference chroma.
    pub cr: Vec<f32>,
}

/// Pixel layout of the image a crop is cut from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channels {
    /// Three bytes, red first.
    Rgb,
    /// One grey byte (the chroma planes are zero).
    Gray,
}

impl Channels {
    /// Bytes per pixel.
    pub fn bytes(self) -> usize {
        match self {
            Channels::Rgb => 3,
            Channels::Gray => 1,
        }
    }
}

/// Cuts `rect` out of an image of `width` pixels per row into `out` (buffers reused).
pub fn cut(image: &[u8], width: usize, channels: Channels, rect: Rect, out: &mut Crop) {
    let n = rect.area();
    out.rect = rect;
    for v in [&mut out.y, &mut out.cb, &mut out.cr] {
        v.clear();
        v.reserve(n);
    }
    out.gray.clear();
    out.gray.reserve(n);
    let c = channels.bytes();
    for row in rect.y..rect.y + rect.height {
        let start = (row as usize * width + rect.x as usize) * c;
        let line = &image[start..start + rect.width as usize * c];
        match channels {
            Channels::Rgb => {
                for px in line.chunks_exact(3) {
                    let (r, g, b) = (px[0] as f32, px[1] as f32, px[2] as f32);
                    let y = 0.299 * r + 0.587 * g + 0.114 * b;
                    out.gray.push((y + 0.5) as u8);
                    out.y.push(y * (1.0 / 255.0));
                    out.cb.push((b - y) * (0.564 / 255.0));
                    out.cr.push((r - y) * (0.713 / 255.0));
                }
            }
            Channels::Gray => {
                for &g in line {
                    out.gray.push(g);
                    out.y.push(g as f32 * (1.0 / 255.0));
                    out.cb.push(0.0);
                    out.cr.push(0.0);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::object::Plane;

    #[test]
    fn rect_grows_and_clips() {
        let o = ObjectCloud {
            points: vec![],
            pixels: vec![2 * 10 + 1, 5 * 10 + 8],
            width: 10,
            height: 8,
            table: Plane::default(),
        };
        let r = object_rect(&o, 2).unwrap();
        assert_eq!(
            r,
            Rect {
                x: 0,
                y: 0,
                width: 10,
                height: 8
            }
        );
        let r = object_rect(&o, 0).unwrap();
        assert_eq!((r.x, r.y, r.width, r.height), (1, 2, 8, 4));
        assert!(object_rect(&ObjectCloud::default(), 3).is_none());
    }

    #[test]
    fn cut_converts_to_ycbcr() {
        // 2x2 image: red, green, blue, white.
        let img = [255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255];
        let mut c = Crop::default();
        cut(
            &img,
            2,
            Channels::Rgb,
            Rect {
                x: 0,
                y: 0,
                width: 2,
                height: 2,
            },
            &mut c,
        );
        assert_eq!(c.gray, vec![76, 150, 29, 255]);
        assert!(c.cr[0] > 0.4 && c.cb[2] > 0.4 && c.cb[3].abs() < 1e-6);
    }
}
