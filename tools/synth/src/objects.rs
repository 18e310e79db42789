//! Object files (`config/objects/*.toml`, `config/objects/ycb/*.toml`): an object is either a
//! union of procedural parts ([`Part`]) or a mesh file (OBJ, path relative to a data root), with
//! materials, the placements it allows on a table, and grasp annotations: the regions a person
//! would grasp, each with the hand orientations that suit it.
//!
//! Object coordinates: metres, z up when the object stands upright, origin at the centre of the
//! base (mesh objects with `recenter = true` are moved there: bounding-box centre in x and y,
//! lowest point at z = 0).
//!
//! Hand orientations follow the robot's hand frame (config/robot.toml): z along the approach
//! (out of the palm, into the object), x along the line of fingers 1 and 2. `approach` is a
//! fixed direction in object coordinates or `"radial"` (towards the region's axis, at right
//! angles to it). `roll` (rad) turns the hand about the approach, from the reference where the
//! hand's x axis is the region's axis (the object's z for box regions) projected at right angles
//! to the approach.

use crate::error::{Result, SynthError, invalid, io_err};
use crate::mesh::{Aabb, Mesh};
use crate::shape::Part;
use crate::texture::{Material, MaterialSpec};
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// How an object may rest on the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Placement {
    /// Standing on its base (object z up).
    Upright,
    /// On its side (object z horizontal).
    Lying,
}

impl Placement {
    /// The lowercase name (as in object files).
    pub fn name(self) -> &'static str {
        match self {
            Placement::Upright => "upright",
            Placement::Lying => "lying",
        }
    }
}

/// A mesh file reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshRef {
    /// OBJ path relative to the data root (e.g. `../shared/data`).
    pub path: String,
    pub material: String,
    #[serde(default = "one")]
    pub scale: f64,
    #[serde(default = "yes")]
    pub recenter: bool,
}

fn one() -> f64 {
    1.0
}
fn yes() -> bool {
    true
}
fn upright() -> Vec<Placement> {
    vec![Placement::Upright]
}

/// A grasp region in object coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Region {
    /// Axis-aligned box.
    Box { min: [f64; 3], max: [f64; 3] },
    /// Points within `radius` of the segment `a`–`b` (between its end planes).
    Cylinder {
        a: [f64; 3],
        b: [f64; 3],
        radius: f64,
    },
}

impl Region {
    pub fn contains(&self, p: [f64; 3]) -> bool {
        match self {
            Region::Box { min, max } => (0..3).all(|k| p[k] >= min[k] && p[k] <= max[k]),
            Region::Cylinder { a, b, radius } => {
                let (a, b, p) = (Vector3::from(*a), Vector3::from(*b), Vector3::from(p));
                let ab = b - a;
                let t = (p - a).dot(&ab) / ab.norm_squared();
                (0.0..=1.0).contains(&t) && (p - (a + t * ab)).norm() <= *radius
            }
        }
    }

    /// The region's axis: the cylinder's, or the box's vertical centre line.
    pub fn axis(&self) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Region::Box { min, max } => {
                let c = Vector3::from(std::array::from_fn(|k| 0.5 * (min[k] + max[k])));
                (c, Vector3::z())
            }
            Region::Cylinder { a, b, .. } => {
                let (a, b) = (Vector3::from(*a), Vector3::from(*b));
                (a, (b - a).normalize())
            }
        }
    }

    fn validate(&self, path: &Path, field: &str) -> Result<()> {
        let all_finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match self {
            Region::Box { min, max } => {
                if !all_finite(min) || !all_finite(max) || (0..3).any(|k| min[k] >= max[k]) {
                    return Err(invalid(
                        path,
                        field,
                        format!("box needs finite min < max, got min {min:?} max {max:?}"),
                    ));
                }
            }
            Region::Cylinder { a, b, radius } => {
                if !all_finite(a) || !all_finite(b) || a == b {
                    return Err(invalid(
                        path,
                        field,
                        "cylinder needs finite, distinct end points a and b",
                    ));
                }
                if !(radius.is_finite() && *radius > 0.0) {
                    return Err(invalid(
                        path,
                        format!("{field}.radius"),
                        format!("must be > 0 m, got {radius}"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Named approach directions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ApproachKind {
    Radial,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Approach {
    Named(ApproachKind),
    Vector([f64; 3]),
}

/// One suitable hand orientation for a region.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandOrientation {
    pub approach: Approach,
    #[serde(default)]
    pub roll: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspRegion {
    pub name: String,
    pub region: Region,
    pub orientations: Vec<HandOrientation>,
}

impl GraspRegion {
    /// Hand rotation (object ← hand) of orientation `o` for a grasp at `p` (object coordinates).
    pub fn hand_rotation(&self, o: &HandOrientation, p: [f64; 3]) -> Rotation3<f64> {
        let (c, axis) = self.region.axis();
        let p = Vector3::from(p);
        let z = match &o.approach {
            Approach::Vector(v) => Vector3::from(*v).normalize(),
            Approach::Named(ApproachKind::Radial) => {
                let d = c - p;
                let radial = d - axis * d.dot(&axis);
                if radial.norm() > 1e-9 {
                    radial.normalize()
                } else {
                    // On the axis: any direction at right angles will do.
                    axis.cross(&Vector3::x())
                        .try_normalize(1e-9)
                        .unwrap_or_else(Vector3::y)
                }
            }
        };
        let reference = [axis, Vector3::x(), Vector3::y()]
            .into_iter()
            .find_map(|r| (r - z * r.dot(&z)).try_normalize(1e-6))
            .unwrap_or_else(Vector3::x);
        let x = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(z), o.roll) * reference;
        let y = z.cross(&x);
        Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]))
    }
}

/// The object file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectFile {
    pub name: String,
    /// Class label for the object classifier (`bottle`, `spray_bottle`, `can`, `drill`).
    pub class: String,
    #[serde(default)]
    pub description: String,
    #[serde(default = "upright")]
    pub placements: Vec<Placement>,
    pub materials: Vec<MaterialSpec>,
    #[serde(default)]
    pub parts: Vec<Part>,
    #[serde(default)]
    pub mesh: Option<MeshRef>,
    #[serde(default)]
    pub grasps: Vec<GraspRegion>,
}

/// A loaded, validated object ready to render.
#[derive(Debug, Clone)]
pub struct ObjectModel {
    pub name: String,
    pub class: String,
    pub source: PathBuf,
    pub placements: Vec<Placement>,
    pub materials: Vec<Material>,
    pub mesh: Mesh,
    pub grasps: Vec<GraspRegion>,
    pub bbox: Aabb,
    /// The mesh's distinct vertices (for bounding boxes under rotation when sampling scenes).
    pub vertices: Vec<[f64; 3]>,
}

impl ObjectModel {
    /// Index + 1 of the first grasp region containing `p` (object coordinates), 0 for none.
    pub fn grasp_label(&self, p: [f64; 3]) -> u8 {
        self.grasps
            .iter()
            .position(|g| g.region.contains(p))
            .map_or(0, |i| (i + 1).min(255) as u8)
    }

    /// Loads an object file; mesh paths resolve against `data_root`.
    pub fn load(path: &Path, data_root: Option<&Path>) -> Result<ObjectModel> {
        let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
        Self::from_toml_str(&text, path, data_root)
    }

    pub fn from_toml_str(text: &str, path: &Path, data_root: Option<&Path>) -> Result<ObjectModel> {
        let file: ObjectFile = toml::from_str(text).map_err(|e| SynthError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_file(file, path, data_root)
    }

    pub fn from_file(f: ObjectFile, path: &Path, data_root: Option<&Path>) -> Result<ObjectModel> {
        if f.name.trim().is_empty() {
            return Err(invalid(path, "name", "must not be empty"));
        }
        if f.class.trim().is_empty() {
            return Err(invalid(path, "class", "must not be empty"));
        }
        if f.placements.is_empty() {
            return Err(invalid(
                path,
                "placements",
                "needs at least one of \"upright\", \"lying\"",
            ));
        }
        if f.materials.is_empty() {
            return Err(invalid(path, "materials", "needs at least one material"));
        }
        for (i, m) in f.materials.iter().enumerate() {
            m.validate(path, &format!("materials[{i}]"))?;
            if f.materials[..i].iter().any(|o| o.name == m.name) {
                return Err(invalid(
                    path,
                    format!("materials[{i}].name"),
                    format!("duplicate material `{}`", m.name),
                ));
            }
        }
        let material_index = |name: &str, field: String| {
            f.materials
                .iter()
                .position(|m| m.name == name)
                .map(|i| i as u16)
                .ok_or_else(|| invalid(path, field, format!("unknown material `{name}`")))
        };
        let mut mesh = match (&f.mesh, f.parts.is_empty()) {
            (Some(_), false) => {
                return Err(invalid(
                    path,
                    "mesh",
                    "give either `parts` or `mesh`, not both",
                ));
            }
            (None, true) => {
                return Err(invalid(
                    path,
                    "parts",
                    "an object needs `parts` or a `mesh`",
                ));
            }
            (None, false) => {
                let mut mesh = Mesh::default();
                for (i, part) in f.parts.iter().enumerate() {
                    let field = format!("parts[{i}]");
                    part.validate(path, &field)?;
                    let m = material_index(part.material(), format!("{field}.material"))?;
                    mesh.append(part.tessellate(m));
                }
                mesh
            }
            (Some(r), true) => {
                let m = material_index(&r.material, "mesh.material".into())?;
                if !(r.scale.is_finite() && r.scale > 0.0) {
                    return Err(invalid(
                        path,
                        "mesh.scale",
                        format!("must be > 0, got {}", r.scale),
                    ));
                }
                let root = data_root.ok_or_else(|| {
                    invalid(
                        path,
                        "mesh.path",
                        "a mesh object needs a data root (--data-root)",
                    )
                })?;
                let file = root.join(&r.path);
                if !file.exists() {
                    return Err(invalid(
                        path,
                        "mesh.path",
                        format!(
                            "{} does not exist (data root {})",
                            file.display(),
                            root.display()
                        ),
                    ));
                }
                let mut mesh = crate::obj::load_obj(&file, m)?;
                mesh.scale(r.scale);
                if r.recenter {
                    let b = mesh.bounding_box();
                    let c = b.center();
                    mesh.translate([-c[0], -c[1], -b.min[2]]);
                }
                mesh
            }
        };
        mesh.triangles.shrink_to_fit();
        let bbox = mesh.bounding_box();
        for (i, g) in f.grasps.iter().enumerate() {
            let field = format!("grasps[{i}]");
            if g.orientations.is_empty() {
                return Err(invalid(
                    path,
                    format!("{field}.orientations"),
                    "needs at least one hand orientation",
                ));
            }
            for (j, o) in g.orientations.iter().enumerate() {
                if let Approach::Vector(v) = o.approach
                    && (!v.iter().all(|x| x.is_finite()) || Vector3::from(v).norm() < 1e-9)
                {
                    return Err(invalid(
                        path,
                        format!("{field}.orientations[{j}].approach"),
                        format!("must be a non-zero direction, got {v:?}"),
                    ));
                }
                if !o.roll.is_finite() {
                    return Err(invalid(
                        path,
                        format!("{field}.orientations[{j}].roll"),
                        "must be finite (rad)",
                    ));
                }
            }
            g.region.validate(path, &format!("{field}.region"))?;
            if !mesh.surface_samples().any(|p| g.region.contains(p)) {
                return Err(invalid(
                    path,
                    format!("{field}.region"),
                    format!(
                        "annotation `{}` is outside the object: no point of its surface lies in the region (object bounding box min {:?} max {:?})",
                        g.name, bbox.min, bbox.max
                    ),
                ));
            }
        }
        let mut vertices: Vec<[f64; 3]> = mesh.triangles.iter().flat_map(|t| t.p).collect();
        vertices.sort_by(|a, b| {
            a.iter()
                .zip(b)
                .map(|(x, y)| x.total_cmp(y))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        vertices.dedup();
        Ok(ObjectModel {
            vertices,
            name: f.name,
            class: f.class,
            source: path.to_path_buf(),
            placements: f.placements,
            materials: f.materials.iter().map(Material::new).collect(),
            mesh,
            grasps: f.grasps,
            bbox,
        })
    }
}

/// The objects of a run and their class list.
#[derive(Debug, Clone)]
pub struct ObjectLibrary {
    pub objects: Vec<ObjectModel>,
    /// Sorted distinct class names; an object's class index is its position here.
    pub classes: Vec<String>,
}

impl ObjectLibrary {
    /// Loads object files: each path is a `.toml` file or a folder whose `*.toml` files are
    /// loaded (not recursively; sorted by name).
    pub fn load(paths: &[PathBuf], data_root: Option<&Path>) -> Result<ObjectLibrary> {
        let mut files = Vec::new();
        for p in paths {
            if p.is_dir() {
                let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                    .map_err(|e| io_err(p, e))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|f| f.is_file() && f.extension().is_some_and(|x| x == "toml"))
                    .collect();
                v.sort();
                files.extend(v);
            } else {
                files.push(p.clone());
            }
        }
        if files.is_empty() {
            return Err(SynthError::Usage(format!(
                "no object files found in {paths:?}"
            )));
        }
        let objects = files
            .iter()
            .map(|f| ObjectModel::load(f, data_root))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self::from_objects(objects))
    }

    pub fn from_objects(objects: Vec<ObjectModel>) -> ObjectLibrary {
        let mut classes: Vec<String> = objects.iter().map(|o| o.class.clone()).collect();
        classes.sort();
        classes.dedup();
        ObjectLibrary { objects, classes }
    }

    pub fn class_index(&self, class: &str) -> usize {
        self.classes.iter().position(|c| c == class).unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAN: &str = r#"
name = "can"
class = "can"
placements = ["upright", "lying"]
[[materials]]
name = "tin"
color = [0.8, 0.2, 0.1]
[[parts]]
kind = "cylinder"
material = "tin"
radius = 0.05
height = 0.14
center = [0.0, 0.0, 0.07]
[[grasps]]
name = "body"
region = { kind = "cylinder", a = [0.0, 0.0, 0.02], b = [0.0, 0.0, 0.12], radius = 0.07 }
orientations = [{ approach = "radial", roll = 0.0 }, { approach = [0.0, 0.0, -1.0] }]
"#;

    fn load(text: &str) -> Result<ObjectModel> {
        ObjectModel::from_toml_str(text, Path::new("objects/test.toml"), None)
    }

    #[test]
    fn loads_and_labels() {
        let o = load(CAN).unwrap();
        assert_eq!(o.grasp_label([0.05, 0.0, 0.07]), 1);
        assert_eq!(o.grasp_label([0.05, 0.0, 0.135]), 0);
        assert!((o.bbox.extent()[2] - 0.14).abs() < 1e-9);
    }

    #[test]
    fn radial_approach_points_at_the_axis() {
        let o = load(CAN).unwrap();
        let g = &o.grasps[0];
        let r = g.hand_rotation(&g.orientations[0], [0.05, 0.0, 0.07]);
        let z = r * Vector3::z();
        let x = r * Vector3::x();
        assert!((z - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-9, "{z:?}");
        assert!((x - Vector3::z()).norm() < 1e-9, "{x:?}");
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-9);
        let top = g.hand_rotation(&g.orientations[1], [0.0, 0.0, 0.14]);
        assert!((top * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
    }

    #[test]
    fn unknown_key_is_an_error_naming_file_and_key() {
        let e = load(&CAN.replace("class = \"can\"", "class = \"can\"\ncolour = 3"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("objects/test.toml") && e.contains("colour"),
            "{e}"
        );
        let e = load(&CAN.replace("radius = 0.05", "radius = 0.05\nradus = 1.0"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("radus"), "{e}");
    }

    #[test]
    fn negative_size_is_an_error_naming_the_field() {
        let e = load(&CAN.replace("radius = 0.05", "radius = -0.05"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("objects/test.toml") && e.contains("parts[0].radius"),
            "{e}"
        );
    }

    #[test]
    fn open_profile_is_an_error() {
        let text = CAN.replace(
            "kind = \"cylinder\"\nmaterial = \"tin\"\nradius = 0.05\nheight = 0.14\ncenter = [0.0, 0.0, 0.07]",
            "kind = \"lathe\"\nmaterial = \"tin\"\nprofile = [[0.0, 0.0], [0.05, 0.0], [0.05, 0.14]]",
        );
        let e = load(&text).unwrap_err().to_string();
        assert!(
            e.contains("parts[0].profile") && e.contains("not closed"),
            "{e}"
        );
    }

    #[test]
    fn annotation_outside_the_object_is_an_error() {
        let text = CAN.replace(
            "a = [0.0, 0.0, 0.02], b = [0.0, 0.0, 0.12]",
            "a = [0.5, 0.0, 0.02], b = [0.5, 0.0, 0.12]",
        );
        let e = load(&text).unwrap_err().to_string();
        assert!(
            e.contains("grasps[0].region") && e.contains("outside the object"),
            "{e}"
        );
        // A region wholly inside the solid touches no surface either.
        let text = CAN.replace("radius = 0.07", "radius = 0.01");
        assert!(
            load(&text)
                .unwrap_err()
                .to_string()
                .contains("outside the object")
        );
    }

    #[test]
    fn unknown_material_and_missing_geometry() {
        let e = load(&CAN.replace("material = \"tin\"", "material = \"steel\""))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("parts[0].material") && e.contains("steel"),
            "{e}"
        );
        let text =
            "name = \"x\"\nclass = \"c\"\n[[materials]]\nname = \"m\"\ncolor = [0.5, 0.5, 0.5]\n";
        assert!(load(text).unwrap_err().to_string().contains("parts"));
    }
}
