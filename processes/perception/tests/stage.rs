//! The perception stage on generated scenes (rendered, matched by the stereo stage) with the
//! shipped models, and on bad input.

use perception::PerceptionSettings;
use perception::stage::PerceptionStage;
use runtime::OwnedMsg;
use runtime::harness::Harness;
use serde::Deserialize;
use shared_types::{
    Component, FrameId, GraspHypothesisMeta, Header, ImageEncoding, PerceptionStatus, Point3f,
    PointCloud, PointCloudMeta, StereoFrame, StereoFrameMeta,
};
use std::path::{Path, PathBuf};
use stereo::stage::{CloudFrame, StereoSettings, StereoStage};
use synth::render::{RenderOptions, Renderer, instance};
use synth::scene::{Direction, SceneParams, World};
use synth::{ObjectLibrary, StereoCamera};

const COMPONENTS: [Component; 5] = [
    Component::Denoising,
    Component::PixelSelection,
    Component::Classification,
    Component::Orientation,
    Component::NearestNeighbour,
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The settings of the perception entry of the shipped config/pipeline.toml.
fn shipped_settings() -> PerceptionSettings {
    let cfg = runtime::PipelineConfig::load(&root().join("config/pipeline.toml")).unwrap();
    let p = cfg
        .processes
        .iter()
        .find(|p| p.name == "perception")
        .unwrap();
    PerceptionSettings::deserialize(toml::Value::Table(p.settings.clone()))
        .unwrap()
        .resolve_paths(&root().join("config"))
}

fn stage() -> Harness<PerceptionStage> {
    Harness::new(PerceptionStage::new(shipped_settings()).unwrap()).stamping(&COMPONENTS)
}

type Input = (OwnedMsg<StereoFrame>, OwnedMsg<PointCloud>);

/// Scene `index` rendered, matched and packed as the stereo stage publishes it.
fn generated(seed: u64, index: u32, direction: Direction) -> (Input, Vec<u8>) {
    let world = World::new(
        robot::RobotConfig::default_herb(),
        StereoCamera::default_bumblebee(),
        Path::new("<built-in camera>"),
    )
    .unwrap();
    let lib = ObjectLibrary::load(&[root().join("config/objects")], None).unwrap();
    let params = SceneParams {
        direction,
        ..SceneParams::default()
    };
    let scene = world.sample_scene(&lib, &params, seed, index).unwrap();
    let camera = world.camera_for(direction);
    let pair = world
        .render(
            &mut Renderer::new(),
            &lib,
            &scene,
            &RenderOptions::for_camera(&camera),
        )
        .unwrap();
    let meta = StereoFrameMeta {
        header: Header::new(index as u64 + 1, 1000),
        width: pair.width as u32,
        height: pair.height as u32,
        encoding: ImageEncoding::Rgb8.into(),
        source_index: 0,
        calibration: camera.calibration,
        camera_to_torso: synth::camera::iso_to_pose(&pair.camera_to_torso),
    };
    let mut data = pair.left.clone();
    data.extend_from_slice(&pair.right);
    let mut stereo = StereoStage::new(StereoSettings {
        num_disparities: 96,
        frame: CloudFrame::Torso,
        threads: 1,
        ..StereoSettings::default()
    })
    .unwrap();
    let mut pts = vec![[f32::NAN; 3]; pair.width * pair.height];
    let valid = stereo.run(&meta, &data, &mut pts).unwrap();
    let cloud = PointCloudMeta {
        header: meta.header,
        width: meta.width,
        height: meta.height,
        frame: FrameId::Torso.into(),
        valid_points: valid as u32,
        camera_to_torso: meta.camera_to_torso,
    };
    let points = pts
        .into_iter()
        .map(|[x, y, z]| Point3f { x, y, z })
        .collect();
    (
        (OwnedMsg::new(meta, data), OwnedMsg::new(cloud, points)),
        pair.gt.instance,
    )
}

#[test]
fn generated_scenes_give_grasps_on_the_object_in_both_directions() {
    let mut h = stage();
    let mut with_pair = 0;
    for (index, direction) in [
        (0, Direction::RightToLeft),
        (1, Direction::LeftToRight),
        (2, Direction::RightToLeft),
        (3, Direction::LeftToRight),
    ] {
        let (input, instance_gt) = generated(77, index, direction);
        let out = h.step(&input).unwrap();
        assert_eq!(out.len(), 1);
        let m: &GraspHypothesisMeta = &out[0].meta;
        assert_eq!(m.header.seq, index as u64 + 1);
        let status = m.status().unwrap();
        // Isolation and pixel selection always succeed on a generated scene; the classifier
        // may find too few good points.
        assert!(
            matches!(
                status,
                PerceptionStatus::Ok | PerceptionStatus::NoGoodPoints
            ),
            "scene {index}: {status:?}"
        );
        assert!(m.object_points > 500, "scene {index}: {}", m.object_points);
        let [image, crop, region, good] = m.search_space;
        assert_eq!(image, 640 * 480);
        assert!(
            image > crop && crop > region && region >= good,
            "{:?}",
            m.search_space
        );
        assert!(m.header.stamp(Component::Denoising).is_set());
        assert!(m.header.stamp(Component::PixelSelection).is_set());
        if status != PerceptionStatus::Ok {
            assert!(out[0].data.is_empty());
            continue;
        }
        with_pair += 1;
        assert_eq!(m.direction().unwrap(), direction, "scene {index}");
        assert!((m.object_class as usize) < 4);
        let pair = &out[0].data[0];
        for hand in [&pair.right, &pair.left] {
            assert!(hand.probability > 0.9);
            // On the object, give or take the pixel of edge fattening stereo leaves after the
            // mask's erosion.
            let [x, y] = hand.pixel;
            let near_object = (y.saturating_sub(2)..=y + 2).any(|yy| {
                (x.saturating_sub(2)..=x + 2).any(|xx| {
                    instance_gt[(yy.min(479) * 640 + xx.min(639)) as usize] == instance::OBJECT
                })
            });
            assert!(
                near_object,
                "scene {index}: pixel ({x}, {y}) is not on the object"
            );
            // An orthonormal rotation.
            let r = hand.pose.rotation;
            for i in 0..3 {
                for j in 0..3 {
                    let d: f64 = (0..3).map(|k| r[3 * i + k] * r[3 * j + k]).sum();
                    assert!((d - (i == j) as u8 as f64).abs() < 1e-4);
                }
            }
        }
        // The alternatives: points good at the fallback level, far enough apart for two hands.
        let pixels = &shipped_settings().pixels;
        for alt in &out[0].data[1..] {
            for hand in [&alt.right, &alt.left] {
                assert!(hand.probability > f64::from(pixels.alternative_min_probability));
            }
            let (a, b) = (alt.right.pose.translation, alt.left.pose.translation);
            let d = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
            assert!(
                d >= f64::from(pixels.alternative_min_separation_m) - 1e-6,
                "scene {index}: an alternative's points are {d} m apart"
            );
        }
        for c in COMPONENTS {
            assert!(m.header.stamp(c).is_set(), "{c:?}");
        }
    }
    assert!(with_pair >= 2, "{with_pair} of 4 scenes with a pair");
}

/// C^G is the object: most of its pixels are object pixels (give or take stereo's fattening of
/// its outline) and it holds most of the object's pixels. Seed 5's scenes see more floor than
/// table, so the dominant plane is the floor there.
#[test]
fn isolation_finds_the_object_not_the_floor_or_the_table() {
    use perception::isolate::{IsolationParams, IsolationScratch, isolate};
    let mut scratch = IsolationScratch::default();
    for index in 0..4 {
        let direction = Direction::RightToLeft;
        let ((frame, cloud), instance_gt) = generated(5, index, direction);
        let points: Vec<glam::Vec3> = cloud
            .data
            .iter()
            .map(|p| glam::Vec3::new(p.x, p.y, p.z))
            .collect();
        let t = frame.meta.camera_to_torso.translation;
        let viewpoint = glam::Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32);
        let iso = isolate(
            &points,
            640,
            480,
            viewpoint,
            &IsolationParams::default(),
            &mut scratch,
        )
        .unwrap_or_else(|e| panic!("scene {index}: {e}"));
        let near_object = |i: u32| {
            let (x, y) = ((i % 640) as i64, (i / 640) as i64);
            (-2..=2).any(|dy| {
                (-2..=2).any(|dx| {
                    let (xx, yy) = ((x + dx).clamp(0, 639), (y + dy).clamp(0, 479));
                    instance_gt[(yy * 640 + xx) as usize] == instance::OBJECT
                })
            })
        };
        let on = iso
            .object
            .pixels
            .iter()
            .filter(|&&i| near_object(i))
            .count();
        let precision = on as f64 / iso.object.pixels.len() as f64;
        let object_with_depth = (0..640 * 480)
            .filter(|&i| instance_gt[i] == instance::OBJECT && points[i].is_finite())
            .count();
        let inside = iso
            .object
            .pixels
            .iter()
            .filter(|&&i| instance_gt[i as usize] == instance::OBJECT)
            .count();
        let recall = inside as f64 / object_with_depth.max(1) as f64;
        assert!(
            precision > 0.9 && recall > 0.5,
            "scene {index}: precision {precision:.3}, recall {recall:.3} ({} points)",
            iso.object.points.len()
        );
    }
}

#[test]
fn bad_frames_get_a_status_not_a_guess() {
    let mut h = stage();
    let frame = |w: u32, hgt: u32| {
        let meta = StereoFrameMeta {
            header: Header::new(5, 1),
            width: w,
            height: hgt,
            encoding: ImageEncoding::Rgb8.into(),
            ..Default::default()
        };
        OwnedMsg::new(meta, vec![100u8; (w * hgt * 6) as usize])
    };
    let cloud = |w: u32, hgt: u32, frame: u32, p: Point3f| {
        let meta = PointCloudMeta {
            header: Header::new(5, 1),
            width: w,
            height: hgt,
            frame,
            // A camera above the table.
            camera_to_torso: shared_types::Pose {
                translation: [0.0, 0.0, 1.5],
                ..shared_types::Pose::IDENTITY
            },
            ..Default::default()
        };
        OwnedMsg::new(meta, vec![p; (w * hgt) as usize])
    };
    let torso = FrameId::Torso.into();
    let status = |h: &mut Harness<PerceptionStage>, input: &Input| {
        let out = h.step(input).unwrap();
        assert_eq!(out.len(), 1);
        assert!(out[0].data.is_empty());
        out[0].meta.status().unwrap()
    };
    let p = Point3f {
        x: 0.5,
        y: 0.0,
        z: 0.7,
    };
    // Sizes differ.
    assert_eq!(
        status(&mut h, &(frame(64, 48), cloud(32, 48, torso, p))),
        PerceptionStatus::BadInput
    );
    // An all-NaN cloud.
    assert_eq!(
        status(
            &mut h,
            &(frame(64, 48), cloud(64, 48, torso, Point3f::INVALID))
        ),
        PerceptionStatus::NoPoints
    );
    // An unknown frame id.
    assert_eq!(
        status(&mut h, &(frame(64, 48), cloud(64, 48, 99, p))),
        PerceptionStatus::BadInput
    );
    // A bare table: no object.
    let table: Vec<Point3f> = (0..64 * 48)
        .map(|i| Point3f {
            x: 0.4 + (i / 64) as f32 * 0.01,
            y: -0.3 + (i % 64) as f32 * 0.01,
            z: 0.7,
        })
        .collect();
    let (f, mut c) = (frame(64, 48), cloud(64, 48, torso, p));
    c.data = table;
    assert_eq!(status(&mut h, &(f, c)), PerceptionStatus::NoObject);
}

#[test]
fn a_missing_or_corrupt_model_is_named_at_start_up() {
    let dir = std::env::temp_dir().join(format!("regrasp-perception-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let missing = PerceptionSettings {
        grasp_point_model: dir.join("nope.json"),
        ..shipped_settings()
    };
    let e = PerceptionStage::new(missing).err().unwrap().to_string();
    assert!(e.contains("nope.json"), "{e}");
    let corrupt = dir.join("grasps.json");
    std::fs::write(&corrupt, b"{\"format\": 1").unwrap();
    let bad = PerceptionSettings {
        grasp_model: corrupt,
        ..shipped_settings()
    };
    let e = PerceptionStage::new(bad).err().unwrap().to_string();
    assert!(e.contains("grasps.json"), "{e}");
    // A grasp-point model with θ for a class the grasp model was not trained on.
    let shipped = shipped_settings();
    let mut gp = perception::classifier::GraspPointModel::load(&shipped.grasp_point_model).unwrap();
    let mut term = gp
        .classes
        .first()
        .cloned()
        .expect("the shipped model has class terms");
    term.class = "teapot".into();
    gp.classes.push(term);
    let foreign = dir.join("foreign.json");
    gp.save(&foreign).unwrap();
    let mismatched = PerceptionSettings {
        grasp_point_model: foreign,
        ..shipped_settings()
    };
    let e = PerceptionStage::new(mismatched).err().unwrap().to_string();
    assert!(e.contains("foreign.json") && e.contains("`teapot`"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
