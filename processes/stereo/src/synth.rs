//! Synthetic random-dot stereo pairs with exact ground truth, for tests and benches.

/// A generated rectified pair with its left ground truth.
#[derive(Debug, Clone)]
pub struct SynthPair {
    pub width: usize,
    pub height: usize,
    /// Gray left image.
    pub left: Vec<u8>,
    /// Gray right image.
    pub right: Vec<u8>,
    /// Left disparity (pixels).
    pub gt: Vec<f32>,
    /// True where the left pixel is visible in the right image.
    pub nonocc: Vec<bool>,
}

struct XorShift(u64);
impl XorShift {
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }
}

/// Random-dot texture: 2x2-pixel dots (so the texture survives the census window) of random grey.
fn texture(w: usize, h: usize, seed: u64) -> Vec<u8> {
    let mut rng = XorShift(seed | 1);
    let (bw, bh) = (w.div_ceil(2), h.div_ceil(2));
    let blocks: Vec<u8> = (0..bw * bh).map(|_| (rng.next() >> 56) as u8).collect();
    (0..w * h)
        .map(|i| blocks[(i / w / 2) * bw + (i % w) / 2])
        .collect()
}

/// A background plane at disparity `bg` with a fronto-parallel rectangle `[x0, x1) x [y0, y1)`
/// at disparity `fg > bg` in front of it, both random-dot textured.
pub fn random_dot_pair(
    width: usize,
    height: usize,
    bg: usize,
    fg: usize,
    rect: (usize, usize, usize, usize),
    seed: u64,
) -> SynthPair {
    let (x0, x1, y0, y1) = rect;
    let tw = width + fg + 4;
    let tb = texture(tw, height, seed);
    let tf = texture(
        tw,
        height,
        seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xABCD,
    );
    let in_fg = |x: usize, y: usize| x >= x0 && x < x1 && y >= y0 && y < y1;
    let n = width * height;
    let (mut left, mut right) = (vec![0u8; n], vec![0u8; n]);
    let (mut gt, mut nonocc) = (vec![0f32; n], vec![false; n]);
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            // left view: textures indexed by left coordinate
            if in_fg(x, y) {
                left[i] = tf[y * tw + x];
                gt[i] = fg as f32;
                nonocc[i] = x >= fg;
            } else {
                left[i] = tb[y * tw + x];
                gt[i] = bg as f32;
                // visible in the right view unless the foreground covers it there
                nonocc[i] = x >= bg && !in_fg(x - bg + fg, y);
            }
            // right view at column x sees the foreground point x+fg if that lies in the rectangle
            right[i] = if in_fg(x + fg, y) {
                tf[y * tw + x + fg]
            } else {
                tb[y * tw + x + bg]
            };
        }
    }
    SynthPair {
        width,
        height,
        left,
        right,
        gt,
        nonocc,
    }
}
