//! Grasp synthesis on synthetic clouds: the one-against-one SVM, the frame estimate, the grasp
//! database, the model file and bad input.

use glam::{Quat, Vec3};
use perception::synthesis::classify::{OneVsOneSvm, SvmParams, winner};
use perception::synthesis::cloud::PreparedCloud;
use perception::synthesis::database::{GraspDatabase, GraspSample, QueryParams};
use perception::synthesis::descriptor::DESCRIPTOR_LEN;
use perception::synthesis::metric::rotation_angle;
use perception::synthesis::orientation::{SignRule, estimate_frame};
use perception::synthesis::{
    GraspSynthesis, MODEL_VERSION, ModelMetadata, SynthesisError, SynthesisParams,
};
use perception::{ObjectCloud, Plane};

const TABLE_Z: f32 = 0.55;
const VIEW: Vec3 = Vec3::new(0.2, 0.0, 1.3);

/// A deterministic pseudo-random generator (SplitMix64) for the tests.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
    fn normal(&mut self) -> f32 {
        let (u, v) = (self.next().max(1e-7), self.next());
        (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
    }
}

/// Points on the surface of `parts` (axis-aligned boxes in object coordinates, base at z = 0)
/// facing `VIEW`, the object at `(x, y)` on the table turned by `yaw`, with noise.
fn box_cloud(parts: &[([f32; 3], [f32; 3])], x: f32, y: f32, yaw: f32, seed: u64) -> ObjectCloud {
    let rot = Quat::from_rotation_z(yaw);
    let origin = Vec3::new(x, y, TABLE_Z);
    let mut rng = Rng(seed);
    let mut points = Vec::new();
    for &(min, max) in parts {
        let (min, max) = (Vec3::from(min), Vec3::from(max));
        let size = max - min;
        // Faces: (axis, side).
        for axis in 0..3 {
            for side in [0.0f32, 1.0] {
                let mut n = Vec3::ZERO;
                n[axis] = if side > 0.5 { 1.0 } else { -1.0 };
                if axis == 2 && side < 0.5 {
                    continue; // the bottom is on the table
                }
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let area = size[u] * size[v];
                let count = (area / 2.5e-5) as usize;
                for _ in 0..count {
                    let mut p = min;
                    p[axis] = min[axis] + side * size[axis];
                    p[u] = min[u] + rng.next() * size[u];
                    p[v] = min[v] + rng.next() * size[v];
                    let world = origin + rot * p;
                    if (rot * n).dot(VIEW - world) <= 0.0 {
                        continue;
                    }
                    points.push(world + (VIEW - world).normalize() * 0.002 * rng.normal());
                }
            }
        }
    }
    with_pixels(points)
}

/// The visible side of a cylinder of `radius` and `length`, lying (axis horizontal) or upright.
fn cylinder_cloud(radius: f32, length: f32, lying: bool, x: f32, y: f32, yaw: f32) -> ObjectCloud {
    let rot = Quat::from_rotation_z(yaw);
    let origin = Vec3::new(x, y, TABLE_Z);
    let mut rng = Rng(7);
    let mut points = Vec::new();
    let n = (std::f32::consts::TAU * radius * length / 2.5e-5) as usize;
    for _ in 0..n {
        let a = rng.next() * std::f32::consts::TAU;
        let t = rng.next() * length;
        let (p, normal) = if lying {
            (
                Vec3::new(
                    t - 0.5 * length,
                    radius * a.cos(),
                    radius + radius * a.sin(),
                ),
                Vec3::new(0.0, a.cos(), a.sin()),
            )
        } else {
            (
                Vec3::new(radius * a.cos(), radius * a.sin(), t),
                Vec3::new(a.cos(), a.sin(), 0.0),
            )
        };
        let world = origin + rot * p;
        if (rot * normal).dot(VIEW - world) <= 0.0 {
            continue;
        }
        points.push(world + (VIEW - world).normalize() * 0.002 * rng.normal());
    }
    with_pixels(points)
}

fn with_pixels(points: Vec<Vec3>) -> ObjectCloud {
    // A crude pinhole projection for the mask (moments only need a plausible layout).
    let pixels = points
        .iter()
        .map(|p| {
            let d = *p - VIEW;
            let (u, v) = (
                320.0 - 500.0 * d.y / d.x,
                240.0 + 300.0 * (-d.z / d.x - 1.2),
            );
            (v.clamp(0.0, 479.0) as u32) * 640 + u.clamp(0.0, 639.0) as u32
        })
        .collect();
    ObjectCloud {
        points,
        pixels,
        width: 640,
        height: 480,
        table: Plane {
            normal: Vec3::Z,
            offset: -TABLE_Z,
        },
    }
}

fn blobs(centres: &[[f64; 2]], per: usize, spread: f64, seed: u64) -> (Vec<Vec<f64>>, Vec<usize>) {
    let mut rng = Rng(seed);
    let mut x = Vec::new();
    let mut y = Vec::new();
    for (k, c) in centres.iter().enumerate() {
        for _ in 0..per {
            x.push(vec![
                c[0] + spread * rng.normal() as f64,
                c[1] + spread * rng.normal() as f64,
            ]);
            y.push(k);
        }
    }
    (x, y)
}

fn names(n: usize) -> Vec<String> {
    (0..n).map(|k| format!("class{k}")).collect()
}

#[test]
fn one_vs_one_svm_separates_separable_classes() {
    let centres = [[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0]];
    let (x, y) = blobs(&centres, 25, 0.4, 1);
    let svm = OneVsOneSvm::fit(&x, &y, names(4), SvmParams::default()).unwrap();
    assert_eq!(svm.pairs.len(), 6, "N(N-1)/2 machines");
    for (s, &label) in x.iter().zip(&y) {
        assert_eq!(
            svm.classify(s).unwrap().class,
            label,
            "training sample {s:?}"
        );
    }
    let (xt, yt) = blobs(&centres, 20, 0.4, 99);
    for (s, &label) in xt.iter().zip(&yt) {
        let c = svm.classify(s).unwrap();
        assert_eq!(c.class, label, "held-out sample {s:?}");
        assert_eq!(c.votes.iter().sum::<u32>(), 6);
        assert_eq!(c.votes[label], 3, "the winner beats every other class");
    }
}

#[test]
fn voting_ties_go_to_the_summed_decision_values_then_the_lower_index() {
    assert_eq!(winner(&[1, 1, 1], &[0.5, 2.0, -1.0]), 1);
    assert_eq!(winner(&[2, 1, 0], &[-5.0, 9.0, 0.0]), 0, "votes first");
    assert_eq!(winner(&[1, 1, 1], &[1.0, 1.0, 1.0]), 0);
    // A point equidistant from three classes on a triangle: every class gets one vote, the
    // decision values break the tie deterministically.
    let centres = [[0.0, 0.0], [4.0, 0.0], [2.0, 3.4641]];
    let (x, y) = blobs(&centres, 20, 0.3, 3);
    let svm = OneVsOneSvm::fit(&x, &y, names(3), SvmParams::default()).unwrap();
    let c = svm.classify(&[2.0, 1.1547]).unwrap();
    assert_eq!(c.class, winner(&c.votes, &c.scores));
    assert_eq!(svm.classify(&[2.0, 1.1547]).unwrap(), c, "deterministic");
}

#[test]
fn an_unknown_object_maps_to_the_closest_class() {
    let centres = [[0.0, 0.0], [5.0, 0.0], [0.0, 5.0]];
    let (x, y) = blobs(&centres, 25, 0.4, 5);
    let svm = OneVsOneSvm::fit(&x, &y, names(3), SvmParams::default()).unwrap();
    assert_eq!(svm.classify(&[9.0, 1.0]).unwrap().class, 1);
    assert_eq!(svm.classify(&[-1.0, 9.0]).unwrap().class, 2);
    assert_eq!(svm.classify(&[-3.0, -3.0]).unwrap().class, 0);
}

#[test]
fn classifier_rejects_bad_training_data_with_typed_errors() {
    let e = OneVsOneSvm::fit(
        &[vec![0.0], vec![f64::NAN]],
        &[0, 1],
        names(2),
        SvmParams::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("sample 1"), "{e}");
    let e = OneVsOneSvm::fit(
        &[vec![0.0], vec![1.0]],
        &[0, 0],
        names(2),
        SvmParams::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("class1"), "{e}");
}

fn axis_error_mod_pi(x: Vec3, yaw: f32) -> f32 {
    let want = Vec3::new(yaw.cos(), yaw.sin(), 0.0);
    x.dot(want).abs().clamp(0.0, 1.0).acos().to_degrees()
}

#[test]
fn frame_of_a_rotated_box_and_a_lying_cylinder() {
    for (k, yaw) in [0.3f32, 1.2, -0.8, 2.5].into_iter().enumerate() {
        let cloud = box_cloud(
            &[([-0.1, -0.04, 0.0], [0.1, 0.04, 0.1])],
            0.8,
            -0.3,
            yaw,
            k as u64,
        );
        let f = estimate_frame(&PreparedCloud::new(&cloud, 4096).unwrap(), VIEW);
        let e = axis_error_mod_pi(f.rotation.x_axis, yaw);
        assert!(e < 5.0, "box yaw {yaw}: x axis off by {e:.1} deg");
        assert!(
            (f.rotation.z_axis - Vec3::Z).length() < 1e-5,
            "z is the table normal"
        );
        assert!((f.rotation.determinant() - 1.0).abs() < 1e-4);

        let cloud = cylinder_cloud(0.035, 0.2, true, 0.8, -0.3, yaw);
        let f = estimate_frame(&PreparedCloud::new(&cloud, 4096).unwrap(), VIEW);
        let e = axis_error_mod_pi(f.rotation.x_axis, yaw);
        assert!(e < 5.0, "cylinder yaw {yaw}: axis off by {e:.1} deg");
    }
}

#[test]
fn frame_sign_follows_the_skewed_end() {
    // A long box with a bump at its +x end: the sign of x is recovered, not only the line
    // (x points along the longer tail, away from the bump).
    let parts = [
        ([-0.1, -0.03, 0.0], [0.1, 0.03, 0.05]),
        ([0.05, -0.03, 0.05], [0.1, 0.03, 0.12]),
    ];
    for yaw in [0.2f32, 1.4, -2.0, 3.0] {
        let cloud = box_cloud(&parts, 0.8, -0.2, yaw, 11);
        let f = estimate_frame(&PreparedCloud::new(&cloud, 4096).unwrap(), VIEW);
        assert_eq!(f.sign_rule, SignRule::Skewness, "yaw {yaw}");
        let want = -Vec3::new(yaw.cos(), yaw.sin(), 0.0);
        let e = f
            .rotation
            .x_axis
            .dot(want)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        assert!(e < 8.0, "yaw {yaw}: x off by {e:.1} deg ({f:?})");
    }
    // An upright cylinder: no skew, the viewpoint decides (y towards the camera).
    let cloud = cylinder_cloud(0.05, 0.14, false, 0.8, -0.3, 0.0);
    let f = estimate_frame(&PreparedCloud::new(&cloud, 4096).unwrap(), VIEW);
    assert_eq!(f.sign_rule, SignRule::Viewpoint);
    assert!(f.rotation.y_axis.dot(VIEW - f.origin) > 0.0);
}

fn sample(p: [f32; 3], qs: &[Quat]) -> GraspSample {
    GraspSample {
        point: p,
        rotations: qs.iter().map(|q| q.to_array()).collect(),
    }
}

#[test]
fn database_returns_the_rotation_of_a_training_point() {
    let q1 = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
    let q2 = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    let q3 = Quat::from_euler(glam::EulerRot::ZYX, 0.4, 0.2, -0.3);
    let db = GraspDatabase::new(vec![
        sample([0.0, 0.0, 0.0], &[q1]),
        sample([0.1, 0.0, 0.05], &[q2]),
        sample([-0.05, 0.03, 0.1], &[q3]),
    ])
    .unwrap();
    let params = QueryParams {
        neighbours: 1,
        ..QueryParams::default()
    };
    for (p, q) in [
        ([0.0, 0.0, 0.0], q1),
        ([0.1, 0.0, 0.05], q2),
        ([-0.05, 0.03, 0.1], q3),
    ] {
        let m = db.query(Vec3::from(p), None, &params).unwrap();
        assert!(
            rotation_angle(m.rotation, q) < 1e-4 && m.distance < 1e-6,
            "{p:?}"
        );
        assert!(!m.corrected);
    }
    // Two annotations at one point: the suggested approach chooses, then corrects.
    let db = GraspDatabase::new(vec![sample([0.0; 3], &[q1, q2])]).unwrap();
    let a2 = (q2 * Vec3::Z).normalize();
    let hint = (Quat::from_rotation_z(0.1) * a2).normalize();
    let m = db
        .query(Vec3::ZERO, Some(hint), &QueryParams::default())
        .unwrap();
    assert!(m.corrected);
    assert!(((m.rotation * Vec3::Z) - hint).length() < 1e-4);
    assert!(rotation_angle(m.rotation, q2) < 0.11);
    // Empty database: no answer, no panic.
    assert!(
        GraspDatabase::new(Vec::new())
            .unwrap()
            .query(Vec3::ZERO, None, &params)
            .is_none()
    );
    // Invalid samples are refused.
    assert!(GraspDatabase::new(vec![sample([f32::NAN, 0.0, 0.0], &[q1])]).is_err());
    assert!(GraspDatabase::new(vec![sample([0.0; 3], &[])]).is_err());
}

/// A small model over two synthetic shapes (a long box and an upright cylinder).
fn small_model() -> GraspSynthesis {
    use perception::synthesis::descriptor::describe;
    let mut x = Vec::new();
    let mut y = Vec::new();
    for k in 0..12 {
        let yaw = k as f32 * 0.5;
        let (px, py) = (0.7 + 0.02 * k as f32, -0.3 + 0.03 * k as f32);
        for (label, cloud) in [
            (
                0,
                box_cloud(&[([-0.1, -0.04, 0.0], [0.1, 0.04, 0.1])], px, py, yaw, k),
            ),
            (1, cylinder_cloud(0.04, 0.2, false, px, py, yaw)),
        ] {
            let pc = PreparedCloud::new(&cloud, 4096).unwrap();
            let f = estimate_frame(&pc, VIEW);
            x.push(describe(&pc, &f, VIEW).to_f64().to_vec());
            y.push(label);
        }
    }
    let classes = vec!["box".to_string(), "cylinder".to_string()];
    let svm = OneVsOneSvm::fit(&x, &y, classes, SvmParams::default()).unwrap();
    let q = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
    let dbs = (0..2)
        .map(|_| GraspDatabase::new(vec![sample([0.0, -0.04, 0.0], &[q])]).unwrap())
        .collect();
    GraspSynthesis::new(
        svm,
        dbs,
        VIEW,
        SynthesisParams::default(),
        ModelMetadata::default(),
    )
    .unwrap()
}

#[test]
fn synthesis_runs_end_to_end_deterministically_and_round_trips_through_its_file() {
    let model = small_model();
    assert_eq!(model.classifier.features, DESCRIPTOR_LEN);
    let cloud = cylinder_cloud(0.04, 0.2, false, 0.75, -0.25, 0.3);
    let c = cloud.points.iter().copied().sum::<Vec3>() / cloud.points.len() as f32;
    let a = model.synthesize(&cloud, c, c + Vec3::Z * 0.05).unwrap();
    assert_eq!(a.class_name, "cylinder");
    assert_eq!(model.synthesize(&cloud, c, c + Vec3::Z * 0.05).unwrap(), a);
    assert!((a.right.rotation.length() - 1.0).abs() < 1e-4);
    assert!(a.object_box.half_extents.z > 0.08 && a.object_box.half_extents.z < 0.12);
    let box_cloud = box_cloud(&[([-0.1, -0.04, 0.0], [0.1, 0.04, 0.1])], 0.8, -0.1, 1.0, 3);
    assert_eq!(
        model.synthesize(&box_cloud, c, c).unwrap().class_name,
        "box"
    );

    let dir = std::env::temp_dir().join(format!("regrasp-synthesis-{}", std::process::id()));
    let path = dir.join("grasps.json");
    model.save(&path).unwrap();
    let back = GraspSynthesis::load(&path).unwrap();
    assert_eq!(back.synthesize(&cloud, c, c + Vec3::Z * 0.05).unwrap(), a);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_gives_typed_errors_not_panics() {
    let model = small_model();
    let good = cylinder_cloud(0.04, 0.2, false, 0.75, -0.25, 0.3);
    let p = good.points[0];

    let empty = ObjectCloud::default();
    let e = model.synthesize(&empty, p, p).unwrap_err();
    assert!(matches!(e, SynthesisError::EmptyCloud), "{e}");
    assert!(e.to_string().contains("empty"));

    let mut nan = good.clone();
    nan.points[17] = Vec3::new(f32::NAN, 0.0, 0.0);
    let e = model.synthesize(&nan, p, p).unwrap_err();
    assert!(
        matches!(e, SynthesisError::NonFinitePoint { index: 17, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("point 17"), "{e}");

    let mut few = good.clone();
    few.points.truncate(5);
    few.pixels.truncate(5);
    assert!(matches!(
        model.synthesize(&few, p, p).unwrap_err(),
        SynthesisError::TooFewPoints { found: 5, .. }
    ));

    let mut pixels = good.clone();
    pixels.pixels.pop();
    assert!(matches!(
        model.synthesize(&pixels, p, p).unwrap_err(),
        SynthesisError::PixelCount { .. }
    ));

    let mut table = good.clone();
    table.table.normal = Vec3::ZERO;
    assert!(matches!(
        model.synthesize(&table, p, p).unwrap_err(),
        SynthesisError::BadTable { .. }
    ));

    let e = model
        .synthesize(&good, p, Vec3::new(0.0, f32::INFINITY, 0.0))
        .unwrap_err();
    assert!(e.to_string().contains("left grasp point"), "{e}");
}

#[test]
fn model_file_errors_name_the_file_and_the_problem() {
    let dir = std::env::temp_dir().join(format!("regrasp-synthesis-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    let missing = dir.join("nope.json");
    let e = GraspSynthesis::load(&missing).unwrap_err();
    assert!(matches!(e, SynthesisError::ModelMissing { .. }), "{e}");
    assert!(e.to_string().contains("nope.json") && e.to_string().contains("not found"));

    let corrupt = dir.join("corrupt.json");
    std::fs::write(
        &corrupt,
        b"{\"format\": \"regrasp-grasp-synthesis\", \"vers",
    )
    .unwrap();
    let e = GraspSynthesis::load(&corrupt).unwrap_err();
    assert!(matches!(e, SynthesisError::ModelCorrupt { .. }), "{e}");
    assert!(
        e.to_string().contains("corrupt.json") && e.to_string().contains("line"),
        "{e}"
    );

    let model = small_model();
    let json = String::from_utf8(model.to_json()).unwrap();
    let old = dir.join("old.json");
    std::fs::write(
        &old,
        json.replace(&format!("\"version\":{MODEL_VERSION}"), "\"version\":99"),
    )
    .unwrap();
    let e = GraspSynthesis::load(&old).unwrap_err();
    assert!(
        matches!(e, SynthesisError::ModelVersion { found: 99, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("old.json") && e.to_string().contains("version 99"));

    let other = dir.join("other.json");
    std::fs::write(&other, b"{\"format\": \"seeds\", \"version\": 1}").unwrap();
    let e = GraspSynthesis::load(&other).unwrap_err();
    assert!(matches!(e, SynthesisError::ModelFormat { .. }), "{e}");

    // Valid JSON, wrong shape: a database too few.
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["databases"].as_array_mut().unwrap().pop();
    let short = dir.join("short.json");
    std::fs::write(&short, serde_json::to_vec(&v).unwrap()).unwrap();
    let e = GraspSynthesis::load(&short).unwrap_err();
    assert!(matches!(e, SynthesisError::ModelInvalid { .. }), "{e}");
    assert!(
        e.to_string().contains("1 grasp databases for 2 classes"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
