//! Procedural shapes of the object files (lathe profiles, boxes, cylinders; an object is the
//! union of its parts) and their tessellation into [`Mesh`]es. Texture coordinates are surface
//! lengths in metres: arc length around the axis and along the profile for lathes, face-plane
//! coordinates for boxes.

use crate::error::{Result, invalid};
use crate::mesh::{Mesh, Triangle, axis_rotation};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::path::Path;

/// Segments around the axis of lathes and cylinders (silhouette error r·(1−cos(π/n)) is
/// 0.06 mm at r = 5 cm).
pub const AROUND: usize = 64;

/// Adjacent profile segments meeting at less than this angle share a smooth normal.
const SMOOTH_ANGLE: f64 = 0.5; // rad, ~29°

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    #[default]
    Z,
}

/// One part of an object, in object coordinates (m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Part {
    /// A solid of revolution: `profile` is a list of `[r, h]` (radius, height along `axis` from
    /// `base`), from the axis at the bottom, outwards, up and back to the axis at the top. The
    /// profile is closed by the axis, so it must start and end at r = 0.
    Lathe {
        material: String,
        profile: Vec<[f64; 2]>,
        #[serde(default)]
        base: [f64; 3],
        #[serde(default)]
        axis: Axis,
    },
    /// An axis-aligned box of full `size`, centred at `center`.
    Box {
        material: String,
        size: [f64; 3],
        #[serde(default)]
        center: [f64; 3],
    },
    /// A closed cylinder of `radius` and `height` along `axis`, centred at `center`.
    Cylinder {
        material: String,
        radius: f64,
        height: f64,
        #[serde(default)]
        center: [f64; 3],
        #[serde(default)]
        axis: Axis,
    },
}

impl Part {
    pub fn material(&self) -> &str {
        match self {
            Part::Lathe { material, .. }
            | Part::Box { material, .. }
            | Part::Cylinder { material, .. } => material,
        }
    }

    /// Checks the dimensions; `field` is the part's name in errors (`parts[1]`).
    pub fn validate(&self, path: &Path, field: &str) -> Result<()> {
        let finite = |name: &str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(invalid(path, format!("{field}.{name}"), "must be finite"))
            }
        };
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    path,
                    format!("{field}.{name}"),
                    format!("must be > 0 m, got {v}"),
                ))
            }
        };
        match self {
            Part::Lathe { profile, base, .. } => {
                finite("base", base)?;
                if profile.len() < 3 {
                    return Err(invalid(
                        path,
                        format!("{field}.profile"),
                        format!("needs at least 3 points [r, h], got {}", profile.len()),
                    ));
                }
                for (i, p) in profile.iter().enumerate() {
                    finite(&format!("profile[{i}]"), p)?;
                    if p[0] < 0.0 {
                        return Err(invalid(
                            path,
                            format!("{field}.profile[{i}]"),
                            format!("radius must be >= 0 m, got {}", p[0]),
                        ));
                    }
                }
                let (first, last) = (profile[0], profile[profile.len() - 1]);
                if first[0] != 0.0 || last[0] != 0.0 {
                    return Err(invalid(
                        path,
                        format!("{field}.profile"),
                        format!(
                            "profile is not closed: it must start and end on the axis (r = 0), got r = {} first and r = {} last",
                            first[0], last[0]
                        ),
                    ));
                }
                if profile.iter().all(|p| p[0] == 0.0) {
                    return Err(invalid(
                        path,
                        format!("{field}.profile"),
                        "profile has no point off the axis",
                    ));
                }
                Ok(())
            }
            Part::Box { size, center, .. } => {
                finite("center", center)?;
                for (k, &s) in size.iter().enumerate() {
                    positive(&format!("size[{k}]"), s)?;
                }
                Ok(())
            }
            Part::Cylinder {
                radius,
                height,
                center,
                ..
            } => {
                finite("center", center)?;
                positive("radius", *radius)?;
                positive("height", *height)
            }
        }
    }

    /// Tessellates the part (validated first) with material index `material`.
    pub fn tessellate(&self, material: u16) -> Mesh {
        match self {
            Part::Lathe {
                profile,
                base,
                axis,
                ..
            } => lathe(profile, *base, *axis, material),
            Part::Box { size, center, .. } => cuboid(*size, *center, material),
            Part::Cylinder {
                radius,
                height,
                center,
                axis,
                ..
            } => {
                let (r, h) = (*radius, *height);
                let profile = [[0.0, 0.0], [r, 0.0], [r, h], [0.0, h]];
                let d = axis_rotation(*axis) * Vector3::new(0.0, 0.0, -h / 2.0);
                let base = [center[0] + d.x, center[1] + d.y, center[2] + d.z];
                lathe(&profile, base, *axis, material)
            }
        }
    }
}

fn normalize2(v: [f64; 2]) -> [f64; 2] {
    let l = (v[0] * v[0] + v[1] * v[1]).sqrt();
    if l > 0.0 {
        [v[0] / l, v[1] / l]
    } else {
        [0.0, 0.0]
    }
}

/// Surface of revolution of a closed profile (validated: first and last r = 0).
pub fn lathe(profile: &[[f64; 2]], base: [f64; 3], axis: Axis, material: u16) -> Mesh {
    let n = profile.len();
    // Orientation: a profile walked bottom-up with the solid on its left has positive area in
    // (r, h); flip the outward normals of a profile given the other way round.
    let area: f64 = (0..n - 1)
        .map(|i| profile[i][0] * profile[i + 1][1] - profile[i + 1][0] * profile[i][1])
        .sum();
    let sign = if area >= 0.0 { 1.0 } else { -1.0 };
    let seg_normal = |i: usize| {
        let (a, b) = (profile[i], profile[i + 1]);
        normalize2([sign * (b[1] - a[1]), -sign * (b[0] - a[0])])
    };
    let segs: Vec<usize> = (0..n - 1)
        .filter(|&i| profile[i] != profile[i + 1])
        .collect();
    let normals: Vec<[f64; 2]> = segs.iter().map(|&i| seg_normal(i)).collect();
    // Cumulative arc length along the profile: the v texture coordinate.
    let mut s = vec![0.0; n];
    for i in 1..n {
        let d = [
            profile[i][0] - profile[i - 1][0],
            profile[i][1] - profile[i - 1][1],
        ];
        s[i] = s[i - 1] + (d[0] * d[0] + d[1] * d[1]).sqrt();
    }
    let smooth = |a: [f64; 2], b: [f64; 2]| {
        (a[0] * b[0] + a[1] * b[1]).clamp(-1.0, 1.0).acos() < SMOOTH_ANGLE
    };
    let rot = axis_rotation(axis);
    let base = Vector3::from(base);
    let to_obj = |r: f64, h: f64, th: f64| -> [f64; 3] {
        (rot * Vector3::new(r * th.cos(), r * th.sin(), h) + base).into()
    };
    let nrm = |nr: f64, nh: f64, th: f64| -> [f32; 3] {
        let v = rot * Vector3::new(nr * th.cos(), nr * th.sin(), nh);
        [v.x as f32, v.y as f32, v.z as f32]
    };
    let mut mesh = Mesh::default();
    for (k, &i) in segs.iter().enumerate() {
        let nk = normals[k];
        // End normals: shared with the neighbouring segment where the profile turns gently.
        let n_a = if k > 0 && smooth(normals[k - 1], nk) {
            normalize2([normals[k - 1][0] + nk[0], normals[k - 1][1] + nk[1]])
        } else {
            nk
        };
        let n_b = if k + 1 < segs.len() && smooth(nk, normals[k + 1]) {
            normalize2([normals[k + 1][0] + nk[0], normals[k + 1][1] + nk[1]])
        } else {
            nk
        };
        let (a, b) = (profile[i], profile[i + 1]);
        for j in 0..AROUND {
            let t0 = TAU * j as f64 / AROUND as f64;
            let t1 = TAU * (j + 1) as f64 / AROUND as f64;
            let corner = |pt: [f64; 2], nn: [f64; 2], sv: f64, th: f64| {
                (
                    to_obj(pt[0], pt[1], th),
                    nrm(nn[0], nn[1], th),
                    [(pt[0] * th) as f32, sv as f32],
                )
            };
            let c = [
                corner(a, n_a, s[i], t0),
                corner(b, n_b, s[i + 1], t0),
                corner(b, n_b, s[i + 1], t1),
                corner(a, n_a, s[i], t1),
            ];
            let mut push = |x: usize, y: usize, z: usize| {
                mesh.triangles.push(Triangle {
                    p: [c[x].0, c[y].0, c[z].0],
                    n: [c[x].1, c[y].1, c[z].1],
                    uv: [c[x].2, c[y].2, c[z].2],
                    material,
                });
            };
            // Quads touching the axis degenerate to one triangle.
            if b[0] > 0.0 {
                push(0, 1, 2);
            }
            if a[0] > 0.0 {
                push(0, 2, 3);
            }
        }
    }
    mesh
}

/// An axis-aligned box with flat faces.
pub fn cuboid(size: [f64; 3], center: [f64; 3], material: u16) -> Mesh {
    let h = size.map(|s| s / 2.0);
    let c = Point3::from(center);
    let mut mesh = Mesh::default();
    // For each face: normal axis k and sign; the other two axes span the face.
    for k in 0..3 {
        for sgn in [-1.0, 1.0] {
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            let mut n = [0f32; 3];
            n[k] = sgn as f32;
            let corner = |a: f64, b: f64| {
                let mut p = [0.0; 3];
                p[k] = c[k] + sgn * h[k];
                p[i] = c[i] + a * h[i];
                p[j] = c[j] + b * h[j];
                let uv = [((a + 1.0) * h[i]) as f32, ((b + 1.0) * h[j]) as f32];
                (p, uv)
            };
            let q = [
                corner(-1.0, -1.0),
                corner(1.0, -1.0),
                corner(1.0, 1.0),
                corner(-1.0, 1.0),
            ];
            for tri in [[0, 1, 2], [0, 2, 3]] {
                mesh.triangles.push(Triangle {
                    p: tri.map(|x| q[x].0),
                    n: [n; 3],
                    uv: tri.map(|x| q[x].1),
                    material,
                });
            }
        }
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinder_has_the_given_extent() {
        let p = Part::Cylinder {
            material: "m".into(),
            radius: 0.05,
            height: 0.14,
            center: [0.0, 0.0, 0.07],
            axis: Axis::Z,
        };
        let b = p.tessellate(0).bounding_box();
        let e = b.extent();
        assert!(
            (e[0] - 0.1).abs() < 1e-9 && (e[1] - 0.1).abs() < 1e-3 && (e[2] - 0.14).abs() < 1e-12,
            "{e:?}"
        );
        assert!(b.min[2].abs() < 1e-12);
    }

    #[test]
    fn lathe_normals_point_outwards_either_winding() {
        let prof = vec![[0.0, 0.0], [0.03, 0.0], [0.03, 0.1], [0.0, 0.1]];
        for profile in [prof.clone(), prof.into_iter().rev().collect()] {
            let m = lathe(&profile, [0.0; 3], Axis::X, 0);
            for t in &m.triangles {
                let c = t.centroid();
                // Outward: along the radial direction about the x axis or along ±x on the caps.
                let n = t.n[0];
                let radial = [0.0, c[1], c[2]];
                let cap = if c[0] < 0.05 { -1.0 } else { 1.0 };
                let dot =
                    n[1] as f64 * radial[1] + n[2] as f64 * radial[2] + n[0] as f64 * cap * 0.01;
                assert!(dot > 0.0, "inward normal {n:?} at {c:?}");
            }
        }
    }

    #[test]
    fn box_is_closed_and_sized() {
        let m = cuboid([0.1, 0.2, 0.3], [1.0, 0.0, 0.0], 3);
        assert_eq!(m.len(), 12);
        let e = m.bounding_box().extent();
        assert!(
            (e[0] - 0.1).abs() < 1e-12 && (e[1] - 0.2).abs() < 1e-12 && (e[2] - 0.3).abs() < 1e-12
        );
        assert!(m.triangles.iter().all(|t| t.material == 3));
    }

    #[test]
    fn rejects_open_profiles_and_negative_sizes() {
        let p = Part::Lathe {
            material: "m".into(),
            profile: vec![[0.0, 0.0], [0.03, 0.0], [0.03, 0.1]],
            base: [0.0; 3],
            axis: Axis::Z,
        };
        let e = p
            .validate(Path::new("o.toml"), "parts[0]")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("o.toml") && e.contains("parts[0].profile") && e.contains("not closed"),
            "{e}"
        );
        let b = Part::Box {
            material: "m".into(),
            size: [0.1, -0.2, 0.1],
            center: [0.0; 3],
        };
        let e = b
            .validate(Path::new("o.toml"), "parts[1]")
            .unwrap_err()
            .to_string();
        assert!(e.contains("parts[1].size[1]") && e.contains("-0.2"), "{e}");
    }

    #[test]
    fn parts_reject_unknown_keys() {
        let ok: std::result::Result<Part, _> =
            toml::from_str("kind = \"box\"\nmaterial = \"m\"\nsize = [1.0, 1.0, 1.0]\n");
        assert!(ok.is_ok(), "{ok:?}");
        let bad: std::result::Result<Part, _> = toml::from_str(
            "kind = \"box\"\nmaterial = \"m\"\nsize = [1.0, 1.0, 1.0]\nradius = 2.0\n",
        );
        let e = bad.unwrap_err().to_string();
        assert!(e.contains("radius"), "{e}");
    }
}
