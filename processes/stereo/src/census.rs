//! Census transform (9x7 window, 62 bits in a `u64`) on 8-bit gray images.
//!
//! The transform runs on a border-replicated copy of the image so every pixel sees a full
//! window. Bits are built eight at a time in byte planes (`plane = 2*plane | (neighbour < centre)`),
//! which vectorises to wide byte compares, then interleaved into one `u64` per pixel.

/// Half-width of the census window (window is `2*RX+1` = 9 wide).
pub const RX: usize = 4;
/// Half-height of the census window (window is `2*RY+1` = 7 high).
pub const RY: usize = 3;
/// Number of bits of one census descriptor (window minus its centre).
pub const BITS: u32 = ((2 * RX + 1) * (2 * RY + 1) - 1) as u32;

/// Convert interleaved RGB to gray: `(77 R + 150 G + 29 B + 128) >> 8`.
pub fn rgb_to_gray(rgb: &[u8], gray: &mut [u8]) {
    for (g, p) in gray.iter_mut().zip(rgb.chunks_exact(3)) {
        *g = ((77 * p[0] as u32 + 150 * p[1] as u32 + 29 * p[2] as u32 + 128) >> 8) as u8;
    }
}

/// Quantise a floating-point intensity image in `[0, 1]` to 8 bits.
/// NaN maps to 0, values outside `[0, 1]` saturate. Lets callers holding f32 images
/// (possibly with NaN holes) use the matcher; such regions come out invalid, never a panic.
pub fn quantize_unit_f32(src: &[f32], dst: &mut [u8]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        // `as u8` saturates and maps NaN to 0.
        *d = (s * 255.0 + 0.5) as u8;
    }
}

/// Width of the padded image for an image `width` wide.
pub const fn padded_width(width: usize) -> usize {
    width + 2 * RX
}

/// Height of the padded image for an image `height` high.
pub const fn padded_height(height: usize) -> usize {
    height + 2 * RY
}

/// Copy `src` (`channels` = 1 gray or 3 RGB, row-major) into `dst`, a gray image of
/// `padded_width(w) x padded_height(h)` with the borders replicated.
pub fn pad_replicate(src: &[u8], channels: usize, w: usize, h: usize, dst: &mut [u8]) {
    let pw = padded_width(w);
    for y in 0..h {
        let drow = &mut dst[(y + RY) * pw..(y + RY + 1) * pw];
        if channels == 3 {
            rgb_to_gray(&src[y * w * 3..(y + 1) * w * 3], &mut drow[RX..RX + w]);
        } else {
            drow[RX..RX + w].copy_from_slice(&src[y * w..(y + 1) * w]);
        }
        let first = drow[RX];
        let last = drow[RX + w - 1];
        drow[..RX].fill(first);
        drow[RX + w..].fill(last);
    }
    for y in 0..RY {
        dst.copy_within((RY) * pw..(RY + 1) * pw, y * pw);
        let src_row = (RY + h - 1) * pw;
        dst.copy_within(src_row..src_row + pw, (RY + h + y) * pw);
    }
}

/// Smooth a padded gray image with the separable [1 2 1]/4 kernel (in place, `tmp` holds one
/// padded image); borders keep their replicated values. Makes the census less sensitive to
/// sensor noise in dark, weakly textured regions.
pub fn smooth_121(padded: &mut [u8], w: usize, h: usize, tmp: &mut [u8]) {
    let pw = padded_width(w);
    let ph = padded_height(h);
    // horizontal into tmp
    for y in 0..ph {
        let src = &padded[y * pw..(y + 1) * pw];
        let dst = &mut tmp[y * pw..(y + 1) * pw];
        dst[0] = src[0];
        dst[pw - 1] = src[pw - 1];
        for x in 1..pw - 1 {
            dst[x] = ((src[x - 1] as u16 + 2 * src[x] as u16 + src[x + 1] as u16 + 2) >> 2) as u8;
        }
    }
    // vertical back
    padded[..pw].copy_from_slice(&tmp[..pw]);
    padded[(ph - 1) * pw..].copy_from_slice(&tmp[(ph - 1) * pw..]);
    for y in 1..ph - 1 {
        let a = &tmp[(y - 1) * pw..y * pw];
        let b = &tmp[y * pw..(y + 1) * pw];
        let c = &tmp[(y + 1) * pw..(y + 2) * pw];
        let dst = &mut padded[y * pw..(y + 1) * pw];
        for x in 0..pw {
            dst[x] = ((a[x] as u16 + 2 * b[x] as u16 + c[x] as u16 + 2) >> 2) as u8;
        }
    }
}

/// Horizontal Sobel response of image rows `y0..y1` of a padded gray image, clipped to
/// `[-cap, cap]` and offset by `cap` (as OpenCV's SGBM prefilter does), into `out`, which holds
/// exactly those rows (`w` bytes each). Robust to brightness differences between the cameras.
#[inline(always)]
pub fn sobel_x_rows(padded: &[u8], w: usize, y0: usize, y1: usize, cap: u8, out: &mut [u8]) {
    let pw = padded_width(w);
    let cap_i = cap as i16;
    for yi in y0..y1 {
        let y = yi + RY;
        let a = &padded[(y - 1) * pw + RX - 1..(y - 1) * pw + RX + w + 1];
        let b = &padded[y * pw + RX - 1..y * pw + RX + w + 1];
        let c = &padded[(y + 1) * pw + RX - 1..(y + 1) * pw + RX + w + 1];
        let o = &mut out[(yi - y0) * w..(yi - y0 + 1) * w];
        for x in 0..w {
            let g = (a[x + 2] as i16 - a[x] as i16)
                + 2 * (b[x + 2] as i16 - b[x] as i16)
                + (c[x + 2] as i16 - c[x] as i16);
            o[x] = (g.clamp(-cap_i, cap_i) + cap_i) as u8;
        }
    }
}

/// Offsets (dy, dx) of the 62 neighbours, in the order their bits are produced.
const fn offsets() -> [(usize, usize); BITS as usize] {
    let mut out = [(0usize, 0usize); BITS as usize];
    let mut k = 0;
    let mut dy = 0;
    while dy < 2 * RY + 1 {
        let mut dx = 0;
        while dx < 2 * RX + 1 {
            if !(dy == RY && dx == RX) {
                out[k] = (dy, dx);
                k += 1;
            }
            dx += 1;
        }
        dy += 1;
    }
    out
}
const OFFSETS: [(usize, usize); BITS as usize] = offsets();

/// Census descriptors of image rows `y0..y1` from the padded gray image: bit = neighbour in
/// `padded` darker than the centre value taken from `centres` (the same image, or a smoothed
/// copy so that noise on the centre pixel does not flip many bits at once).
/// `planes` is scratch of at least `8*w` bytes; `out` receives `(y1-y0)*w` descriptors.
#[inline(always)]
pub fn census_rows(
    padded: &[u8],
    centres: &[u8],
    w: usize,
    y0: usize,
    y1: usize,
    planes: &mut [u8],
    out: &mut [u64],
) {
    let pw = padded_width(w);
    let planes = &mut planes[..8 * w];
    for y in y0..y1 {
        let centre = &centres[(y + RY) * pw + RX..(y + RY) * pw + RX + w];
        for (g, plane) in planes.chunks_exact_mut(w).enumerate() {
            plane.fill(0);
            let lo = (g * 8).min(BITS as usize);
            let hi = (lo + 8).min(BITS as usize);
            for &(dy, dx) in &OFFSETS[lo..hi] {
                let start = (y + dy) * pw + dx;
                let nb = &padded[start..start + w];
                for ((p, &n), &c) in plane.iter_mut().zip(nb).zip(centre) {
                    *p = p.wrapping_add(*p) | (n < c) as u8;
                }
            }
        }
        let orow = &mut out[(y - y0) * w..(y - y0 + 1) * w];
        let (p0, rest) = planes.split_at(w);
        let (p1, rest) = rest.split_at(w);
        let (p2, rest) = rest.split_at(w);
        let (p3, rest) = rest.split_at(w);
        let (p4, rest) = rest.split_at(w);
        let (p5, rest) = rest.split_at(w);
        let (p6, p7) = rest.split_at(w);
        for x in 0..w {
            orow[x] = u64::from_le_bytes([p0[x], p1[x], p2[x], p3[x], p4[x], p5[x], p6[x], p7[x]]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(img: &[u8], w: usize, h: usize, x: usize, y: usize) -> u32 {
        // number of neighbours darker than the centre, with clamped borders
        let c = img[y * w + x];
        let mut n = 0;
        for dy in -(RY as isize)..=RY as isize {
            for dx in -(RX as isize)..=RX as isize {
                if dx == 0 && dy == 0 {
                    continue;
                }
                let yy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
                let xx = (x as isize + dx).clamp(0, w as isize - 1) as usize;
                n += (img[yy * w + xx] < c) as u32;
            }
        }
        n
    }

    #[test]
    fn census_matches_naive_popcount_and_is_shift_invariant() {
        let (w, h) = (23, 17);
        let img: Vec<u8> = (0..w * h).map(|i| ((i * 7919 + 13) % 251) as u8).collect();
        let mut pad = vec![0u8; padded_width(w) * padded_height(h)];
        pad_replicate(&img, 1, w, h, &mut pad);
        let mut planes = vec![0u8; 8 * w];
        let mut out = vec![0u64; w * h];
        census_rows(&pad, &pad, w, 0, h, &mut planes, &mut out);
        for y in 0..h {
            for x in 0..w {
                assert_eq!(
                    out[y * w + x].count_ones(),
                    naive(&img, w, h, x, y),
                    "at {x},{y}"
                );
            }
        }
        // the same content shifted by 3 columns gives the same descriptors inside
        let shifted: Vec<u8> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                img[y * w + x.saturating_sub(3)]
            })
            .collect();
        pad_replicate(&shifted, 1, w, h, &mut pad);
        let mut out2 = vec![0u64; w * h];
        census_rows(&pad, &pad, w, 0, h, &mut planes, &mut out2);
        for y in 0..h {
            for x in 8..w - RX {
                assert_eq!(out2[y * w + x], out[y * w + x - 3]);
            }
        }
    }

    #[test]
    fn rgb_gray_weights() {
        let mut g = [0u8; 2];
        rgb_to_gray(&[255, 255, 255, 0, 0, 0], &mut g);
        assert_eq!(g, [255, 0]);
    }
}
