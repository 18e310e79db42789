//! Z-buffer rasterisation into a visibility buffer: per pixel the nearest triangle's index and
//! its 1/z (affine in screen space, so the depth test is exact for planar triangles). Shading
//! and ground truth are resolved afterwards by intersecting each pixel's ray with its triangle
//! ([`intersect`]), so depth, disparity and attributes are exact at the pixel centre and are
//! computed once per visible pixel. Triangles crossing the near plane are clipped.

/// A triangle in the left camera frame, prepared once per frame for both eyes.
#[derive(Debug, Clone, Copy)]
pub struct CamTri {
    /// Corner 0 and the edges to corners 1 and 2 (left camera frame, m).
    pub p0: [f32; 3],
    pub e1: [f32; 3],
    pub e2: [f32; 3],
    /// Corner shading normals (camera frame).
    pub n: [[f32; 3]; 3],
    /// Corner texture coordinates (m).
    pub uv: [[f32; 2]; 3],
    /// The same corner and edges in the owning object's frame (for region labels).
    pub lp0: [f32; 3],
    pub le1: [f32; 3],
    pub le2: [f32; 3],
    /// Index into the frame's material list.
    pub material: u16,
    /// Instance id (see `render::instance`).
    pub instance: u8,
    /// Plane `N · p = plane_d` with `N = e1 × e2`, and the dual vectors giving the barycentric
    /// weights of corners 1 and 2 of a point `p` in the plane as `(p − p0) · g1`, `(p − p0) · g2`.
    pub plane: [f32; 3],
    pub plane_d: f32,
    pub g1: [f32; 3],
    pub g2: [f32; 3],
    /// Lambert shading factor at the corners (view-independent, so shared by both eyes).
    pub shade: [f32; 3],
    /// Per eye (left, right): log2 of the pixel footprint at unit depth in texels of the
    /// triangle's material, including the slant of the triangle towards that eye.
    pub lod: [f32; 2],
}

impl CamTri {
    /// A triangle from corners (left camera frame) and its attributes; `shade` and `lod` are
    /// left at 1 and 0 for the renderer to fill.
    pub fn new(
        p: [[f32; 3]; 3],
        n: [[f32; 3]; 3],
        uv: [[f32; 2]; 3],
        local: [[f32; 3]; 3],
        material: u16,
        instance: u8,
    ) -> CamTri {
        let e1 = sub(p[1], p[0]);
        let e2 = sub(p[2], p[0]);
        let nrm = cross(e1, e2);
        let nn = dot(nrm, nrm);
        let (g1, g2) = if nn > 1e-30 {
            (
                cross(e2, nrm).map(|v| v / nn),
                cross(nrm, e1).map(|v| v / nn),
            )
        } else {
            ([0.0; 3], [0.0; 3])
        };
        CamTri {
            p0: p[0],
            e1,
            e2,
            n,
            uv,
            lp0: local[0],
            le1: sub(local[1], local[0]),
            le2: sub(local[2], local[0]),
            material,
            instance,
            plane: nrm,
            plane_d: dot(nrm, p[0]),
            g1,
            g2,
            shade: [1.0; 3],
            lod: [0.0; 2],
        }
    }
}

/// Pinhole intrinsics of one eye.
#[derive(Debug, Clone, Copy)]
pub struct Eye {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    /// Optical centre on the left camera's x axis (0 left eye, baseline right eye).
    pub x: f32,
}

/// No triangle at this pixel.
pub const NONE: u32 = u32::MAX;
/// Near clipping plane (m).
pub const NEAR: f32 = 0.02;

/// Nearest triangle per pixel.
#[derive(Debug, Clone)]
pub struct VisBuffer {
    pub width: usize,
    pub height: usize,
    pub inv_z: Vec<f32>,
    pub id: Vec<u32>,
}

impl VisBuffer {
    pub fn new(width: usize, height: usize) -> VisBuffer {
        VisBuffer {
            width,
            height,
            inv_z: vec![0.0; width * height],
            id: vec![NONE; width * height],
        }
    }

    pub fn clear(&mut self) {
        self.inv_z.fill(0.0);
        self.id.fill(NONE);
    }
}

#[inline]
fn add(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Rasterises all triangles for `eye` into `buf` (cleared first).
pub fn rasterize(tris: &[CamTri], eye: &Eye, buf: &mut VisBuffer) {
    buf.clear();
    let shift = [eye.x, 0.0, 0.0];
    for (id, t) in tris.iter().enumerate() {
        let a = sub(t.p0, shift);
        let v = [a, add(a, t.e1), add(a, t.e2)];
        // Back faces of closed meshes (every corner normal points away from the eye) are
        // hidden by front faces: skipping them halves the work on the table and floor boxes.
        if (0..3).all(|k| dot(t.n[k], v[k]) > 0.0) {
            continue;
        }
        let inside = v.map(|p| p[2] > NEAR);
        match inside.iter().filter(|&&b| b).count() {
            0 => continue,
            3 => raster_tri(&v, id as u32, eye, buf),
            _ => {
                // Sutherland–Hodgman against z = NEAR: at most 4 vertices, drawn as a fan.
                let mut poly: [[f32; 3]; 4] = [[0.0; 3]; 4];
                let mut n = 0;
                for i in 0..3 {
                    let (p, q) = (v[i], v[(i + 1) % 3]);
                    let (ip, iq) = (p[2] > NEAR, q[2] > NEAR);
                    if ip {
                        poly[n] = p;
                        n += 1;
                    }
                    if ip != iq {
                        let s = (NEAR - p[2]) / (q[2] - p[2]);
                        poly[n] = [p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1]), NEAR];
                        n += 1;
                    }
                }
                for k in 1..n.saturating_sub(1) {
                    raster_tri(&[poly[0], poly[k], poly[k + 1]], id as u32, eye, buf);
                }
            }
        }
    }
}

/// One triangle with all corners in front of the near plane.
fn raster_tri(v: &[[f32; 3]; 3], id: u32, eye: &Eye, buf: &mut VisBuffer) {
    let s = v.map(|p| {
        let w = 1.0 / p[2];
        [eye.fx * p[0] * w + eye.cx, eye.fy * p[1] * w + eye.cy, w]
    });
    let area =
        (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[1][1] - s[0][1]) * (s[2][0] - s[0][0]);
    if !area.is_finite() || area.abs() < 1e-9 {
        return;
    }
    let (w, h) = (buf.width as f32, buf.height as f32);
    let minx = s
        .iter()
        .map(|p| p[0])
        .fold(f32::INFINITY, f32::min)
        .ceil()
        .max(0.0);
    let maxx = s
        .iter()
        .map(|p| p[0])
        .fold(f32::NEG_INFINITY, f32::max)
        .floor()
        .min(w - 1.0);
    let miny = s
        .iter()
        .map(|p| p[1])
        .fold(f32::INFINITY, f32::min)
        .ceil()
        .max(0.0);
    let maxy = s
        .iter()
        .map(|p| p[1])
        .fold(f32::NEG_INFINITY, f32::max)
        .floor()
        .min(h - 1.0);
    if minx > maxx || miny > maxy {
        return;
    }
    let inv_area = 1.0 / area;
    // Edge k is opposite corner k: e_k(x, y) = A_k x + B_k y + C_k, normalised so that inside
    // the triangle every e_k is in [0, 1] and they are the barycentric weights.
    let edge = |a: [f32; 3], b: [f32; 3]| {
        let ea = -(b[1] - a[1]) * inv_area;
        let eb = (b[0] - a[0]) * inv_area;
        let ec = -(ea * a[0] + eb * a[1]);
        (ea, eb, ec)
    };
    let e = [edge(s[1], s[2]), edge(s[2], s[0]), edge(s[0], s[1])];
    let (x0, x1, y0, y1) = (minx as usize, maxx as usize, miny as usize, maxy as usize);
    const EPS: f32 = -1e-6;
    for y in y0..=y1 {
        let yf = y as f32;
        // The span of this row inside all three edges: e_k(x) = A_k x + r_k >= 0.
        let mut lo = x0 as f32;
        let mut hi = x1 as f32;
        let mut r = [0f32; 3];
        for k in 0..3 {
            r[k] = e[k].1 * yf + e[k].2;
            let a = e[k].0;
            if a > 0.0 {
                lo = lo.max(((EPS - r[k]) / a).ceil());
            } else if a < 0.0 {
                hi = hi.min(((EPS - r[k]) / a).floor());
            } else if r[k] < EPS {
                hi = -1.0;
            }
        }
        if lo > hi {
            continue;
        }
        let row = y * buf.width;
        for x in lo as usize..=hi as usize {
            let xf = x as f32;
            let b0 = e[0].0 * xf + r[0];
            let b1 = e[1].0 * xf + r[1];
            let b2 = e[2].0 * xf + r[2];
            if b0 < EPS || b1 < EPS || b2 < EPS {
                continue;
            }
            let iz = b0 * s[0][2] + b1 * s[1][2] + b2 * s[2][2];
            let i = row + x;
            if iz > buf.inv_z[i] {
                buf.inv_z[i] = iz;
                buf.id[i] = id;
            }
        }
    }
}

/// Intersection of the ray `o + t d` with triangle `t` (left camera frame): `(t, b1, b2)` with
/// the barycentric weights of corners 1 and 2 clamped into the triangle (pixels on an edge).
#[inline(always)]
pub fn intersect(tri: &CamTri, o: [f32; 3], d: [f32; 3]) -> Option<(f32, f32, f32)> {
    let nd = dot(tri.plane, d);
    if nd == 0.0 {
        return None;
    }
    let t = (tri.plane_d - dot(tri.plane, o)) / nd;
    let q = [
        o[0] + t * d[0] - tri.p0[0],
        o[1] + t * d[1] - tri.p0[1],
        o[2] + t * d[2] - tri.p0[2],
    ];
    let mut b1 = dot(q, tri.g1).clamp(0.0, 1.0);
    let mut b2 = dot(q, tri.g2).clamp(0.0, 1.0);
    let s = b1 + b2;
    if s > 1.0 {
        let inv = 1.0 / s;
        b1 *= inv;
        b2 *= inv;
    }
    (t > 0.0 && t.is_finite()).then_some((t, b1, b2))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri(p: [[f32; 3]; 3]) -> CamTri {
        CamTri::new(p, [[0.0, 0.0, -1.0]; 3], [[0.0; 2]; 3], p, 0, 1)
    }

    #[test]
    fn back_faces_are_culled() {
        let mut t = tri([[-0.5, -0.5, 2.0], [0.5, -0.5, 2.0], [0.5, 0.5, 2.0]]);
        let mut b = VisBuffer::new(64, 48);
        rasterize(&[t], &EYE, &mut b);
        assert!(b.id.contains(&0));
        t.n = [[0.0, 0.0, 1.0]; 3];
        rasterize(&[t], &EYE, &mut b);
        assert!(!b.id.contains(&0));
    }

    const EYE: Eye = Eye {
        fx: 100.0,
        fy: 100.0,
        cx: 31.5,
        cy: 23.5,
        x: 0.0,
    };

    #[test]
    fn nearer_triangle_wins_and_coverage_matches_area() {
        // A square 1 m wide at z = 2 covers 50x50 pixels; a smaller one in front wins.
        let far = [
            tri([[-0.5, -0.5, 2.0], [0.5, -0.5, 2.0], [0.5, 0.5, 2.0]]),
            tri([[-0.5, -0.5, 2.0], [0.5, 0.5, 2.0], [-0.5, 0.5, 2.0]]),
            tri([[-0.1, -0.1, 1.0], [0.1, -0.1, 1.0], [0.0, 0.1, 1.0]]),
        ];
        let mut b = VisBuffer::new(64, 48);
        rasterize(&far, &EYE, &mut b);
        let covered = b.id.iter().filter(|&&i| i != NONE).count();
        assert!((2300..=2700).contains(&covered), "{covered}");
        let centre = 24 * 64 + 32;
        assert_eq!(b.id[centre], 2);
        assert!((b.inv_z[centre] - 1.0).abs() < 1e-5);
        // Every pixel of the big square is covered once: no cracks along the shared diagonal.
        for y in 0..48 {
            for x in 0..64 {
                let inside = (x as f32 - 31.5).abs() < 24.5 && (y as f32 - 23.5).abs() < 24.5;
                if inside {
                    assert_ne!(b.id[y * 64 + x], NONE, "crack at {x},{y}");
                }
            }
        }
    }

    #[test]
    fn triangles_across_the_near_plane_are_clipped() {
        // A floor-like triangle from behind the camera to far in front.
        let t = [tri([[-5.0, 1.0, -1.0], [5.0, 1.0, -1.0], [0.0, 1.0, 10.0]])];
        let mut b = VisBuffer::new(64, 48);
        rasterize(&t, &EYE, &mut b);
        // Below the horizon (y > cy) the lower image half is covered, the upper half not.
        assert!(b.id[47 * 64 + 32] == 0 && b.id[5 * 64 + 32] == NONE);
        let (d, b1, b2) = intersect(&t[0], [0.0; 3], [0.0, 0.5, 1.0]).unwrap();
        assert!((d - 2.0).abs() < 1e-5 && b1 >= 0.0 && b2 >= 0.0);
        // The barycentric weights reproduce the hit point.
        let p = [0.0, 1.0, 2.0];
        let q: [f32; 3] = std::array::from_fn(|k| t[0].p0[k] + b1 * t[0].e1[k] + b2 * t[0].e2[k]);
        assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-5), "{q:?}");
        // From the right eye (origin shifted along x) the same plane is hit at the same depth.
        let (d2, _, _) = intersect(&t[0], [0.12, 0.0, 0.0], [0.0, 0.5, 1.0]).unwrap();
        assert!((d2 - 2.0).abs() < 1e-5);
    }
}
