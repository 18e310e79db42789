//! The shipped object files, scene sampling constraints and the renderer's ground truth.

mod common;

use nalgebra::{Point3, Vector3};
use synth::camera::pose_to_iso;
use synth::render::instance;
use synth::{Direction, ObjectLibrary, Renderer, SceneParams};

#[test]
fn shipped_objects_have_the_real_dimensions() {
    let lib = common::procedural();
    let names: Vec<&str> = lib.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(
        names,
        ["coffee_can", "drill", "spray_bottle", "water_bottle"]
    );
    assert_eq!(lib.classes, ["bottle", "can", "drill", "spray_bottle"]);
    let ext = |n: &str| {
        lib.objects
            .iter()
            .find(|o| o.name == n)
            .unwrap()
            .bbox
            .extent()
    };
    let close = |a: [f64; 3], b: [f64; 3], tol: f64| (0..3).all(|k| (a[k] - b[k]).abs() <= tol);
    // YCB master chef can 0.102 x 0.102 x 0.140; bleach cleanser 0.102 x 0.068 x 0.251.
    assert!(
        close(ext("coffee_can"), [0.102, 0.102, 0.140], 0.002),
        "{:?}",
        ext("coffee_can")
    );
    assert!(
        close(ext("spray_bottle"), [0.102, 0.068, 0.251], 0.002),
        "{:?}",
        ext("spray_bottle")
    );
    assert!(
        (ext("drill")[2] - 0.187).abs() < 0.004,
        "{:?}",
        ext("drill")
    );
    assert!(
        close(ext("water_bottle"), [0.0664, 0.0664, 0.205], 0.002),
        "{:?}",
        ext("water_bottle")
    );
    for o in &lib.objects {
        assert!(!o.grasps.is_empty(), "{} has grasp annotations", o.name);
        assert!(o.bbox.min[2].abs() < 1e-9, "{} stands on z = 0", o.name);
    }
}

#[test]
fn ycb_side_files_load_the_shared_meshes() {
    let root = synth::shared_data_root();
    if !root.join("objects").exists() {
        eprintln!("skipped: ../shared missing ({})", root.display());
        return;
    }
    let lib = ObjectLibrary::load(&[common::config().join("objects/ycb")], Some(&root)).unwrap();
    assert_eq!(lib.objects.len(), 4);
    let can = lib
        .objects
        .iter()
        .find(|o| o.name == "ycb_master_chef_can")
        .unwrap();
    let e = can.bbox.extent();
    assert!(
        (e[0] - 0.102).abs() < 0.002 && (e[2] - 0.140).abs() < 0.002,
        "{e:?}"
    );
    assert!(can.bbox.min[2].abs() < 1e-12 && can.bbox.center()[0].abs() < 1e-9);
    // And they render with labels.
    let world = common::world(0.5);
    let scene = world
        .sample_scene(&lib, &SceneParams::default(), 3, 0)
        .unwrap();
    let pair = world
        .render(
            &mut Renderer::new(),
            &lib,
            &scene,
            &common::noiseless(&world),
        )
        .unwrap();
    let object = pair
        .gt
        .instance
        .iter()
        .filter(|&&i| i == instance::OBJECT)
        .count();
    assert!(
        object > 200,
        "{} shows {object} object pixels",
        scene.object
    );
    assert!(
        pair.gt.grasp.iter().any(|&g| g > 0),
        "{} has grasp pixels",
        scene.object
    );
}

#[test]
fn a_missing_mesh_names_the_side_file_and_field() {
    let e = ObjectLibrary::load(
        &[common::config().join("objects/ycb/power_drill.toml")],
        Some(std::path::Path::new("/nonexistent")),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("power_drill.toml") && e.contains("mesh.path"),
        "{e}"
    );
}

#[test]
fn scenes_respect_reach_table_and_view() {
    let world = common::world(0.25);
    let lib = common::procedural();
    let reach = world.model_reach_m;
    assert!((0.8..0.9).contains(&reach), "WAM wrist reach {reach}");
    for dir in [Direction::RightToLeft, Direction::LeftToRight] {
        let params = SceneParams {
            direction: dir,
            ..SceneParams::default()
        };
        let (mine, other) = match dir {
            Direction::RightToLeft => (world.robot.right.mount.xyz, world.robot.left.mount.xyz),
            Direction::LeftToRight => (world.robot.left.mount.xyz, world.robot.right.mount.xyz),
        };
        let mut lying = 0;
        for i in 0..40 {
            let s = world.sample_scene(&lib, &params, 11, i).unwrap();
            let obj = &lib.objects[s.object_index];
            let bb = obj.mesh.bounding_box_in(&pose_to_iso(&s.object_to_torso));
            let c = Vector3::from(bb.center());
            assert!((Vector3::from(mine) - c).norm() <= reach + 1e-9);
            assert!((Vector3::from(other) - c).norm() >= reach);
            assert!(
                (bb.min[2] - world.table_top_z).abs() < 1e-9,
                "rests on the table"
            );
            let side = if dir == Direction::RightToLeft {
                -1.0
            } else {
                1.0
            };
            assert!(c.y * side > 0.0, "on the picking arm's side: {c:?}");
            lying += (s.placement == synth::objects::Placement::Lying) as u32;
            if s.object == "drill" {
                assert_eq!(s.placement, synth::objects::Placement::Upright);
            }
        }
        assert!(lying > 0, "some objects lie on their side");
    }
    // Objects are drawn uniformly.
    let mut counts = [0u32; 4];
    for i in 0..100 {
        counts[world
            .sample_scene(&lib, &SceneParams::default(), 7, i)
            .unwrap()
            .object_index] += 1;
    }
    assert!(counts.iter().all(|&c| c >= 12), "{counts:?}");
    // Deterministic per (seed, index), different across seeds.
    let p = SceneParams::default();
    assert_eq!(
        world.sample_scene(&lib, &p, 5, 3).unwrap(),
        world.sample_scene(&lib, &p, 5, 3).unwrap()
    );
    assert_ne!(
        world.sample_scene(&lib, &p, 5, 3).unwrap(),
        world.sample_scene(&lib, &p, 6, 3).unwrap()
    );
}

#[test]
fn ground_truth_is_consistent_with_the_images() {
    let world = common::world(0.5);
    let lib = common::only("coffee_can");
    let scene = world
        .sample_scene(&lib, &SceneParams::default(), 1, 0)
        .unwrap();
    let pair = world
        .render(
            &mut Renderer::new(),
            &lib,
            &scene,
            &common::noiseless(&world),
        )
        .unwrap();
    let (w, h) = (pair.width, pair.height);
    let g = &pair.gt;
    let cam = world.camera_for(scene.direction);
    let c = &cam.calibration;
    // Photometric consistency: where the point is visible in the right image, the right pixel
    // at x - d has the left pixel's colour (Lambertian shading, no noise).
    let (mut n, mut err) = (0usize, 0f64);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if g.instance[i] != instance::OBJECT || g.visible_right[i] == 0 {
                continue;
            }
            let xr = x as f32 - g.disparity[i];
            let (x0, f) = (xr.floor() as usize, xr - xr.floor());
            if x0 + 1 >= w {
                continue;
            }
            for ch in 0..3 {
                let a = pair.right[(y * w + x0) * 3 + ch] as f32;
                let b = pair.right[(y * w + x0 + 1) * 3 + ch] as f32;
                err += ((a + f * (b - a)) - pair.left[i * 3 + ch] as f32).abs() as f64;
            }
            n += 3;
        }
    }
    assert!(n > 1000, "object pixels {n}");
    let mae = err / n as f64;
    eprintln!("left/right photometric error on the object: {mae:.2} grey levels over {n} samples");
    assert!(
        mae < 4.0,
        "left/right photometric error on the object {mae:.2} grey levels"
    );
    // Disparity and depth agree; the object's points lie on its surface (within its box).
    let obj_to_cam = cam.camera_to_torso.inverse() * pose_to_iso(&scene.object_to_torso);
    let reported = pair.object_to_camera.unwrap();
    assert!((reported.translation.vector - obj_to_cam.translation.vector).norm() < 1e-9);
    assert_eq!(pair.camera_to_torso, cam.camera_to_torso);
    let bb = lib.objects[0].bbox;
    for i in (0..w * h).filter(|&i| g.instance[i] == instance::OBJECT) {
        let z = g.depth[i] as f64;
        assert!((g.disparity[i] as f64 - c.fx * c.baseline_m / z).abs() < 1e-3);
        let (x, y) = ((i % w) as f64, (i / w) as f64);
        let p = obj_to_cam.inverse()
            * Point3::new((x - c.cx_left) / c.fx * z, (y - c.cy) / c.fy * z, z);
        for k in 0..3 {
            assert!(
                p[k] >= bb.min[k] - 1e-3 && p[k] <= bb.max[k] + 1e-3,
                "{p:?} outside {bb:?}"
            );
        }
        let nrm = g.normal[i];
        assert!(((nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt() - 1.0).abs() < 1e-3);
    }
    // The table is seen too; the camera looks down, so every ray hits the table or the floor
    // (no cracks where the near-plane-clipped floor triangles meet).
    assert!(g.instance.iter().filter(|&&i| i == instance::TABLE).count() > w * h / 10);
    assert_eq!(
        g.instance.iter().filter(|&&i| i == instance::NONE).count(),
        0
    );
}

#[test]
fn grasp_labels_are_annotated_points_above_the_table() {
    let world = common::world(0.5);
    let lib = common::procedural();
    let mut renderer = Renderer::new();
    let mut labelled_scenes = 0;
    for i in 0..6 {
        let scene = world
            .sample_scene(&lib, &SceneParams::default(), 21, i)
            .unwrap();
        let pair = world
            .render(&mut renderer, &lib, &scene, &common::noiseless(&world))
            .unwrap();
        let cam = world.camera_for(scene.direction);
        let c = &cam.calibration;
        let obj = &lib.objects[scene.object_index];
        let to_obj = pose_to_iso(&scene.object_to_torso).inverse();
        let g = &pair.gt;
        let w = pair.width;
        let mut any = false;
        for k in 0..g.grasp.len() {
            let z = g.depth[k] as f64;
            if !z.is_finite() {
                assert_eq!(g.grasp[k], 0);
                continue;
            }
            let (x, y) = ((k % w) as f64, (k / w) as f64);
            let p = cam.camera_to_torso
                * Point3::new((x - c.cx_left) / c.fx * z, (y - c.cy) / c.fy * z, z);
            let label = g.grasp[k];
            if label > 0 {
                any = true;
                assert_eq!(g.instance[k], instance::OBJECT);
                assert!(
                    p.z >= world.table_top_z + 0.05 - 1e-3,
                    "label at torso z {}",
                    p.z
                );
                let po = to_obj * p;
                // The point is in (or within a pixel's footprint of) its region.
                let region = &obj.grasps[label as usize - 1].region;
                let near = (0..27).any(|j| {
                    let d = [
                        (j % 3) as f64 - 1.0,
                        ((j / 3) % 3) as f64 - 1.0,
                        (j / 9) as f64 - 1.0,
                    ];
                    region.contains([
                        po.x + 0.003 * d[0],
                        po.y + 0.003 * d[1],
                        po.z + 0.003 * d[2],
                    ])
                });
                assert!(near, "{} label {label} at {po:?}", obj.name);
            }
        }
        labelled_scenes += any as u32;
    }
    assert!(
        labelled_scenes >= 5,
        "grasp pixels in {labelled_scenes} of 6 scenes"
    );
}

#[test]
fn clutter_and_determinism() {
    let world = common::world(0.25);
    let lib = common::procedural();
    let params = SceneParams {
        clutter: 4,
        ..SceneParams::default()
    };
    let scene = world.sample_scene(&lib, &params, 2, 0).unwrap();
    assert!(!scene.clutter.is_empty());
    let mut r = Renderer::new();
    let mut o = synth::RenderOptions::for_camera(&world.camera);
    o.noise_seed = scene.seed;
    let a = world.render(&mut r, &lib, &scene, &o).unwrap();
    assert!(a.gt.instance.iter().any(|&i| i >= instance::CLUTTER));
    let b = world.render(&mut r, &lib, &scene, &o).unwrap();
    assert_eq!(a.left, b.left);
    assert_eq!(a.right, b.right);
    o.noise_seed += 1;
    let c = world.render(&mut r, &lib, &scene, &o).unwrap();
    assert_ne!(a.left, c.left, "sensor noise follows the seed");
    assert_eq!(a.gt, c.gt);
    // Blur smooths: neighbouring pixels differ less.
    let rough = |img: &[u8]| {
        img.windows(4)
            .map(|p| (p[0] as i32 - p[3] as i32).unsigned_abs() as u64)
            .sum::<u64>()
    };
    o.blur_sigma = 1.0;
    let d = world.render(&mut r, &lib, &scene, &o).unwrap();
    assert!(rough(&d.left) < rough(&a.left));
}
