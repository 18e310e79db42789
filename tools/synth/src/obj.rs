//! A Wavefront OBJ loader for the YCB meshes: positions and faces (polygons fan-triangulated,
//! negative indices allowed); `vt`, `vn`, materials and groups are ignored. Smooth normals are
//! area-weighted face normals averaged per vertex; texture coordinates are the face's
//! coordinates projected along its dominant normal axis (metres), since the YCB texture images
//! are not available and the renderer uses procedural textures.

use crate::error::{Result, SynthError, io_err};
use crate::mesh::{Mesh, Triangle};
use nalgebra::Vector3;
use std::path::Path;

pub fn load_obj(path: &Path, material: u16) -> Result<Mesh> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    parse_obj(&text, path, material)
}

/// Parses OBJ text; `path` names the file in errors.
pub fn parse_obj(text: &str, path: &Path, material: u16) -> Result<Mesh> {
    let err = |line: usize, message: String| SynthError::Obj {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut pos: Vec<[f64; 3]> = Vec::new();
    let mut faces: Vec<[usize; 3]> = Vec::new();
    for (no, line) in text.lines().enumerate() {
        let no = no + 1;
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let mut p = [0f64; 3];
                for (k, v) in p.iter_mut().enumerate() {
                    let s = it.next().ok_or_else(|| {
                        err(no, format!("vertex has {k} coordinates, expected 3"))
                    })?;
                    *v = s
                        .parse()
                        .map_err(|_| err(no, format!("vertex coordinate `{s}` is not a number")))?;
                    if !v.is_finite() {
                        return Err(err(no, format!("vertex coordinate `{s}` is not finite")));
                    }
                }
                pos.push(p);
            }
            Some("f") => {
                let idx: Vec<usize> = it
                    .map(|tok| {
                        let first = tok.split('/').next().unwrap_or("");
                        let i: i64 = first.parse().map_err(|_| {
                            err(no, format!("face index `{tok}` is not an integer"))
                        })?;
                        let n = pos.len() as i64;
                        let j = if i < 0 { n + i } else { i - 1 };
                        if i == 0 || j < 0 || j >= n {
                            return Err(err(
                                no,
                                format!("face index {i} out of range (1..={n} vertices so far)"),
                            ));
                        }
                        Ok(j as usize)
                    })
                    .collect::<Result<_>>()?;
                if idx.len() < 3 {
                    return Err(err(
                        no,
                        format!("face has {} vertices, expected at least 3", idx.len()),
                    ));
                }
                for k in 1..idx.len() - 1 {
                    faces.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    if faces.is_empty() {
        return Err(err(text.lines().count(), "no faces".into()));
    }
    // Area-weighted vertex normals (the cross product's length is twice the area).
    let mut vn = vec![Vector3::<f64>::zeros(); pos.len()];
    for f in &faces {
        let [a, b, c] = f.map(|i| Vector3::from(pos[i]));
        let n = (b - a).cross(&(c - a));
        for &i in f {
            vn[i] += n;
        }
    }
    let unit = |v: Vector3<f64>| {
        let l = v.norm();
        let v = if l > 0.0 { v / l } else { v };
        [v.x as f32, v.y as f32, v.z as f32]
    };
    let triangles = faces
        .iter()
        .map(|f| {
            let p = f.map(|i| pos[i]);
            let n = (Vector3::from(p[1]) - Vector3::from(p[0]))
                .cross(&(Vector3::from(p[2]) - Vector3::from(p[0])));
            let k = (0..3)
                .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
                .unwrap_or(2);
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            Triangle {
                p,
                n: f.map(|v| unit(vn[v])),
                uv: p.map(|q| [q[i] as f32, q[j] as f32]),
                material,
            }
        })
        .collect();
    Ok(Mesh { triangles })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_quads_and_negative_indices() {
        let m = parse_obj(
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1 4/4/1\nf -4 -3 -2\n",
            Path::new("q.obj"),
            2,
        )
        .unwrap();
        assert_eq!(m.len(), 3);
        assert!(
            m.triangles
                .iter()
                .all(|t| t.n.iter().all(|n| (n[2] - 1.0).abs() < 1e-6))
        );
    }

    #[test]
    fn errors_name_file_and_line() {
        let e = parse_obj("v 0 0 0\nv 1 0 0\nf 1 2 7\n", Path::new("bad.obj"), 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.obj:3") && e.contains("out of range"), "{e}");
        let e = parse_obj("v 0 zero 0\n", Path::new("bad.obj"), 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.obj:1") && e.contains("zero"), "{e}");
        assert!(parse_obj("v 0 0 0\n", Path::new("e.obj"), 0).is_err());
    }

    #[test]
    fn loads_the_ycb_can_when_shared_data_is_present() {
        let p = crate::shared_data_root().join(
            "objects/002_master_chef_can/pybullet-object-models/textured_simple_reoriented.obj",
        );
        if !p.exists() {
            eprintln!("skipped: ../shared missing ({})", p.display());
            return;
        }
        let m = load_obj(&p, 0).unwrap();
        assert_eq!(m.len(), 15728);
        let e = m.bounding_box().extent();
        assert!(
            (e[0] - 0.102).abs() < 0.002 && (e[2] - 0.140).abs() < 0.002,
            "{e:?}"
        );
    }
}
