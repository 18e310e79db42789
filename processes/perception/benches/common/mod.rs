//! Test images shared by the Canny benches: a Middlebury left image centre-cropped to 640x480
//! (grey) when `../shared/data` is present, else a generated textured image of that size.

use std::path::Path;

/// A grey image, row-major.
pub struct Gray {
    pub data: Vec<u8>,
    pub width: usize,
    pub height: usize,
    pub label: String,
    /// What the image was cut from.
    pub source: String,
}

impl Gray {
    /// The `w x h` window at the centre.
    pub fn centre_crop(&self, w: usize, h: usize) -> Gray {
        let (w, h) = (w.min(self.width), h.min(self.height));
        let (x0, y0) = ((self.width - w) / 2, (self.height - h) / 2);
        let data = (0..h)
            .flat_map(|y| {
                let s = (y0 + y) * self.width + x0;
                self.data[s..s + w].iter().copied()
            })
            .collect();
        Gray {
            data,
            width: w,
            height: h,
            label: format!("{w}x{h} centre of {}", self.source),
            source: self.source.clone(),
        }
    }
}

/// 640x480: Adirondack (Middlebury 2014, quarter size 718x496) centre-cropped, or a generated
/// image when the data set is missing.
pub fn frame_640x480() -> Gray {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/stereo/middlebury2014_Q/Adirondack/im0.png");
    if let Ok(img) = image::open(&p) {
        let g = img.to_luma8();
        let (w, h) = (g.width() as usize, g.height() as usize);
        if w >= 640 && h >= 480 {
            let full = Gray {
                data: g.into_raw(),
                width: w,
                height: h,
                label: format!("Adirondack {w}x{h}"),
                source: format!("Adirondack {w}x{h}"),
            };
            return full.centre_crop(640, 480);
        }
    }
    eprintln!(
        "no Middlebury image at {}; using a generated 640x480 image",
        p.display()
    );
    generated(640, 480)
}

/// Shapes (discs, bars) over a smooth shading and some noise: edges of every direction and
/// strength, like a table-top scene.
pub fn generated(w: usize, h: usize) -> Gray {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let mut data = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let (fx, fy) = (x as f64, y as f64);
            let mut v = 90.0 + 40.0 * (fx / 53.0).sin() * (fy / 37.0).cos();
            for k in 0..6 {
                let (cx, cy, r) = (
                    60.0 + 97.0 * k as f64,
                    80.0 + 61.0 * ((k * 5) % 7) as f64,
                    25.0 + 9.0 * k as f64,
                );
                if (fx - cx).hypot(fy - cy) < r {
                    v += if k % 2 == 0 { 70.0 } else { -50.0 };
                }
            }
            if (x / 40) % 4 == 1 && y > h / 2 {
                v += 35.0;
            }
            v += ((s >> 59) as f64) - 16.0;
            data[y * w + x] = v.clamp(0.0, 255.0) as u8;
        }
    }
    Gray {
        data,
        width: w,
        height: h,
        label: format!("generated {w}x{h}"),
        source: format!("generated {w}x{h}"),
    }
}
