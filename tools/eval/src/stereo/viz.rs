//! Pictures of disparity maps, for people who would rather look than read: a colour map with
//! black for invalid pixels, and a scene panel of ours | ground truth | errors.

use super::imgio::Image8;

/// A perceptually ordered colour ramp (dark blue → cyan → yellow → red) at t in [0, 1].
fn ramp(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [0.19, 0.07, 0.23],
        [0.16, 0.47, 0.93],
        [0.12, 0.85, 0.60],
        [0.95, 0.82, 0.20],
        [0.72, 0.08, 0.05],
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let i = (t as usize).min(STOPS.len() - 2);
    let f = t - i as f32;
    let c = |k: usize| ((STOPS[i][k] * (1.0 - f) + STOPS[i + 1][k] * f) * 255.0) as u8;
    [c(0), c(1), c(2)]
}

/// Colour-mapped disparity, `0..max_disparity` over the ramp; NaN is black.
pub fn disparity_image(disp: &[f32], width: usize, height: usize, max_disparity: f32) -> Image8 {
    let mut data = Vec::with_capacity(width * height * 3);
    for &d in &disp[..width * height] {
        data.extend_from_slice(&if d.is_finite() {
            ramp(d / max_disparity.max(1e-6))
        } else {
            [0, 0, 0]
        });
    }
    Image8 {
        width,
        height,
        channels: 3,
        data,
    }
}

/// Ours | ground truth | errors side by side. Errors: white where |ours - truth| <= 2 px, red
/// where it is larger or ours is invalid, grey where the pixel is not scored.
pub fn scene_panel(
    ours: &[f32],
    truth: &[f32],
    scored: &[bool],
    width: usize,
    height: usize,
    max_disparity: f32,
) -> Image8 {
    let a = disparity_image(ours, width, height, max_disparity);
    let b = disparity_image(truth, width, height, max_disparity);
    let mut data = Vec::with_capacity(3 * width * height * 3);
    for y in 0..height {
        let row = y * width;
        data.extend_from_slice(&a.data[row * 3..(row + width) * 3]);
        data.extend_from_slice(&b.data[row * 3..(row + width) * 3]);
        for x in 0..width {
            let i = row + x;
            let px = if !scored[i] {
                [96, 96, 96]
            } else if ours[i].is_finite() && (ours[i] - truth[i]).abs() <= 2.0 {
                [255, 255, 255]
            } else {
                [220, 30, 30]
            };
            data.extend_from_slice(&px);
        }
    }
    Image8 {
        width: 3 * width,
        height,
        channels: 3,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_is_black_and_the_ramp_is_ordered() {
        let img = disparity_image(&[f32::NAN, 0.0, 32.0, 64.0], 4, 1, 64.0);
        assert_eq!(&img.data[0..3], &[0, 0, 0]);
        assert_ne!(&img.data[3..6], &img.data[9..12]);
        let p = scene_panel(
            &[1.0, 9.0, f32::NAN],
            &[1.5, 1.0, 2.0],
            &[true, true, false],
            3,
            1,
            10.0,
        );
        assert_eq!(p.width, 9);
        assert_eq!(&p.data[18..21], &[255, 255, 255]);
        assert_eq!(&p.data[21..24], &[220, 30, 30]);
        assert_eq!(&p.data[24..27], &[96, 96, 96]);
    }
}
