//! `regrasp train grasp-points`: the grasp-point classifier (paper IV-A) fitted by maximum
//! likelihood (linfa-logistic) on the generator's labelled pixels.
//!
//! Each scene is rendered with random lighting, exposure, colour balance, noise and blur, run
//! through stereo and isolation like a live frame, and its pixels of R on C^G are labelled by
//! the generator's grasp regions. Train and test scenes come from different seeds.
//!
//! Features: Saxena's full 459 are fitted first; the filters are then ranked by the summed
//! magnitude of their standardised weights (an embedded feature selection: a filter whose
//! energies carry no weight adds cost and no evidence), and the best `selected_filters` are
//! refitted with both energies over the patch and its 4 neighbours. Both models are scored on
//! the test scenes; the smaller one is written unless it loses more than `max_accuracy_loss`.

use crate::scenes::SceneMaker;
use anyhow::{Context, Result, bail};
use linfa::prelude::*;
use linfa_logistic::LogisticRegression;
use ndarray::{Array1, Array2};
use perception::canny::{CannyParams, CannyScratch, canny};
use perception::classifier::{
    ClassTerm, FoldedModel, GraspPointModel, MODEL_VERSION, ShapeTerm, Theta, TrainingInfo,
};
use perception::crop::{Channels, Crop, cut, object_rect};
use perception::features::{Energy, FILTER_NAMES, FeatureMaps, FeatureSpec, Neighbourhood};
use perception::pixels::PixelParams;
use perception::region::edge_windows;
use perception::shape::{ObjectShape, SHAPE_FEATURES, SHAPE_NAMES, features_or_neutral};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use serde::Serialize;
use std::path::PathBuf;
use synth::ObjectLibrary;
use synth::render::instance;
use synth::scene::World;

/// Default model file.
pub const DEFAULT_MODEL_PATH: &str = "config/models/grasp_points.json";

/// Options of [`train`].
#[derive(Debug, Clone)]
pub struct TrainGraspPointsOptions {
    /// Training scenes.
    pub train_scenes: u32,
    /// Test scenes.
    pub test_scenes: u32,
    /// Seed of the training scenes (the test scenes use `seed + 1_000_003`).
    pub seed: u64,
    /// Labelled pixels sampled per training scene (half graspable where possible).
    pub pixels_per_scene: usize,
    /// Filters kept by the selection.
    pub selected_filters: usize,
    /// Largest test-accuracy loss (absolute) for which the selected set is preferred.
    pub max_accuracy_loss: f64,
    /// L2 penalty of the logistic fit.
    pub l2: f64,
    /// Randomise the rendering (lighting, exposure, colour, noise, blur).
    pub augment: bool,
    /// Square roots of the energies ([`FeatureSpec::sqrt`]).
    pub sqrt: bool,
    /// The shape features of C^G (`perception::shape`) beside the image filters.
    pub shape: bool,
    /// Fit each class's own θ besides the shared one (`GraspPointModel::classes`).
    pub class_models: bool,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// Output file.
    pub output: PathBuf,
}

impl Default for TrainGraspPointsOptions {
    fn default() -> Self {
        TrainGraspPointsOptions {
            train_scenes: 320,
            test_scenes: 40,
            seed: 11,
            pixels_per_scene: 400,
            selected_filters: 6,
            max_accuracy_loss: 0.01,
            l2: 1e-3,
            augment: true,
            sqrt: true,
            shape: true,
            class_models: true,
            threads: 0,
            output: PathBuf::from(DEFAULT_MODEL_PATH),
        }
    }
}

/// Test figures of one feature set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Scores {
    /// Length of the feature vector.
    pub features: usize,
    /// Accuracy at P = 0.5.
    pub accuracy: f64,
    /// Precision of P > 0.9.
    pub precision_at_0_9: f64,
    /// Recall of P > 0.9.
    pub recall_at_0_9: f64,
    /// Mean of the true-positive and true-negative rates at P = 0.5 (0.5 = chance, whatever
    /// the class balance; training is balanced, the test pixels are not).
    pub balanced_accuracy: f64,
    /// Share of graspable pixels in the test set (the accuracy of always saying "no" is 1 − this).
    pub positive_share: f64,
}

/// What [`train`] produced.
#[derive(Debug, Clone)]
pub struct Report {
    /// The model written.
    pub model: GraspPointModel,
    /// Saxena's 459.
    pub full: Scores,
    /// The selected set.
    pub selected: Scores,
    /// The written model on its own training pixels (a fit that failed shows here).
    pub train_fit: Scores,
    /// The selected filters without the shape features (when the model has them).
    pub without_shape: Option<Scores>,
    /// The filters selected, best first, with their weight share in the full model.
    pub ranking: Vec<(String, f64)>,
    /// Scenes whose isolation failed (skipped), train and test.
    pub skipped: (usize, usize),
    /// Per class: its own θ and the shared one on its test pixels (empty without class models).
    pub classes: Vec<ClassReport>,
}

/// One class's test figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClassReport {
    /// The class.
    pub class: String,
    /// Its own θ.
    pub own: Scores,
    /// The shared θ on the same pixels.
    pub shared: Scores,
}

/// One scene's crop and its labelled pixels (crop coordinates).
struct Labelled {
    /// The scene object's class (its index in the object library).
    class: usize,
    crop: Crop,
    pixels: Vec<(u32, u32, bool)>,
    /// The shape features of each pixel (`perception::shape`), in `pixels`' order.
    shape: Vec<[f32; SHAPE_FEATURES]>,
}

/// Renders `count` scenes of `seed` and keeps, per scene, the crop and up to `per_scene`
/// labelled pixels of R on C^G (all of them when `per_scene` is 0).
/// Where scenes come from.
#[derive(Clone, Copy)]
struct Source<'a> {
    world: &'a World,
    lib: &'a ObjectLibrary,
    augment: bool,
}

fn collect(
    src: Source<'_>,
    seed: u64,
    count: u32,
    per_scene: usize,
    pool: &rayon::ThreadPool,
    pb: &indicatif::ProgressBar,
) -> Result<(Vec<Labelled>, usize)> {
    use rayon::prelude::*;
    let params = PixelParams::default();
    let chunks: Vec<Result<Vec<Option<Labelled>>>> = pool.install(|| {
        (0..count)
            .collect::<Vec<_>>()
            .par_chunks(8)
            .map(|idx| {
                let mut maker = SceneMaker::new(src.world, src.lib, src.augment)?;
                let mut canny_s = CannyScratch::default();
                let (mut edges, mut mark, mut region) = (vec![], vec![], vec![]);
                let mut out = Vec::with_capacity(idx.len());
                for &i in idx {
                    let view = maker.make(seed, i)?;
                    pb.inc(1);
                    let Ok(iso) = view.isolation else {
                        out.push(None);
                        continue;
                    };
                    let object = &iso.object;
                    let Some(rect) = object_rect(object, params.margin_px) else {
                        out.push(None);
                        continue;
                    };
                    let mut crop = Crop::default();
                    cut(
                        &view.pair.left,
                        view.pair.width,
                        Channels::Rgb,
                        rect,
                        &mut crop,
                    );
                    let (cw, ch) = (rect.width as usize, rect.height as usize);
                    edges.clear();
                    edges.resize(cw * ch, 0);
                    let cp = CannyParams {
                        low: params.canny_low,
                        high: params.canny_high,
                        l2_gradient: false,
                    };
                    if canny(&crop.gray, cw, ch, &cp, &mut canny_s, &mut edges).is_err() {
                        out.push(None);
                        continue;
                    }
                    edge_windows(&edges, cw, ch, &mut mark, &mut region);
                    let mut on_object = vec![false; cw * ch];
                    for &p in &object.pixels {
                        let (x, y) = (p % object.width, p / object.width);
                        if rect.contains(x, y) {
                            on_object[((y - rect.y) * rect.width + (x - rect.x)) as usize] = true;
                        }
                    }
                    let gt = &view.pair.gt;
                    let mut pos = vec![];
                    let mut neg = vec![];
                    for &r in &region {
                        if !on_object[r as usize] {
                            continue;
                        }
                        let (x, y) = (r % rect.width, r / rect.width);
                        let img = ((y + rect.y) as usize) * view.pair.width + (x + rect.x) as usize;
                        let good = gt.instance[img] == instance::OBJECT && gt.grasp[img] > 0;
                        if good {
                            pos.push((x, y, true))
                        } else {
                            neg.push((x, y, false))
                        }
                    }
                    let mut rng = StdRng::seed_from_u64(view.scene.seed);
                    let pixels: Vec<(u32, u32, bool)> = if per_scene == 0 {
                        pos.into_iter().chain(neg).collect()
                    } else {
                        pos.shuffle(&mut rng);
                        neg.shuffle(&mut rng);
                        let np = pos.len().min(per_scene / 2);
                        let nn = neg.len().min(per_scene - np);
                        pos.truncate(np);
                        neg.truncate(nn);
                        pos.into_iter().chain(neg).collect()
                    };
                    let frame = ObjectShape::of(object);
                    let shape = pixels
                        .iter()
                        .map(|&(x, y, _)| {
                            features_or_neutral(
                                frame.as_ref(),
                                &view.cloud,
                                view.pair.width,
                                view.pair.height,
                                (x + rect.x) as usize,
                                (y + rect.y) as usize,
                            )
                        })
                        .collect();
                    out.push(Some(Labelled {
                        class: view.scene.class_index,
                        crop,
                        pixels,
                        shape,
                    }));
                }
                Ok(out)
            })
            .collect()
    });
    let mut scenes = vec![];
    let mut skipped = 0;
    for c in chunks {
        for s in c? {
            match s {
                Some(s) => scenes.push(s),
                None => skipped += 1,
            }
        }
    }
    Ok((scenes, skipped))
}

/// The feature matrix and labels of `scenes` under `spec`, each row followed by the pixel's
/// shape features when `shape`.
fn design<'a>(
    scenes: impl IntoIterator<Item = &'a Labelled>,
    spec: &FeatureSpec,
    shape: bool,
) -> (Vec<f32>, Vec<bool>) {
    let mut maps = FeatureMaps::default();
    let mut x = vec![];
    let mut y = vec![];
    for s in scenes {
        let (w, h) = (s.crop.rect.width as usize, s.crop.rect.height as usize);
        maps.compute(spec, w, h, &s.crop.y, &s.crop.cb, &s.crop.cr);
        for (&(px, py, label), f) in s.pixels.iter().zip(&s.shape) {
            maps.gather(px as usize, py as usize, &mut x);
            if shape {
                x.extend_from_slice(f);
            }
            y.push(label);
        }
    }
    (x, y)
}

/// A fitted standardised logistic regression.
struct Fitted {
    mean: Vec<f32>,
    std: Vec<f32>,
    weights: Vec<f32>,
    intercept: f32,
}

/// Fits a standardised logistic regression; returns the model's numbers.
fn fit(x: &[f32], y: &[bool], n_features: usize, l2: f64) -> Result<Fitted> {
    let n = y.len();
    if n < 10 || y.iter().all(|&v| v) || y.iter().all(|&v| !v) {
        bail!("{n} labelled pixels with one class only: generate more scenes");
    }
    let mut mean = vec![0f64; n_features];
    let mut sq = vec![0f64; n_features];
    for row in x.chunks_exact(n_features) {
        for (k, &v) in row.iter().enumerate() {
            mean[k] += v as f64;
            sq[k] += v as f64 * v as f64;
        }
    }
    let mean: Vec<f64> = mean.iter().map(|m| m / n as f64).collect();
    let std: Vec<f64> = sq
        .iter()
        .zip(&mean)
        .map(|(s, m)| (s / n as f64 - m * m).max(0.0).sqrt().max(1e-9))
        .collect();
    let mut a = Array2::<f64>::zeros((n, n_features));
    for (i, row) in x.chunks_exact(n_features).enumerate() {
        for (k, &v) in row.iter().enumerate() {
            a[[i, k]] = (v as f64 - mean[k]) / std[k];
        }
    }
    let targets = Array1::from_iter(y.iter().copied());
    let data = Dataset::new(a.clone(), targets);
    let model = LogisticRegression::default()
        .alpha(l2)
        .max_iterations(300)
        .fit(&data)
        .context("fitting the logistic regression")?;
    let mut theta: Vec<f64> = model.params().to_vec();
    let mut b = model.intercept();
    // linfa orders the two classes itself: make P the probability of `true`.
    let margin = |t: &[f64], b: f64, i: usize| -> f64 {
        a.row(i).iter().zip(t).map(|(x, w)| x * w).sum::<f64>() + b
    };
    let (mut mp, mut mn, mut cp, mut cn) = (0.0, 0.0, 0, 0);
    for (i, &l) in y.iter().enumerate() {
        let m = margin(&theta, b, i);
        if l {
            mp += m;
            cp += 1
        } else {
            mn += m;
            cn += 1
        }
    }
    if mp / (cp as f64) < mn / (cn as f64) {
        theta.iter_mut().for_each(|t| *t = -*t);
        b = -b;
    }
    let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    Ok(Fitted {
        mean: f(&mean),
        std: f(&std),
        weights: f(&theta),
        intercept: b as f32,
    })
}

/// [`fit`] as a model's θ: the rows' last [`SHAPE_FEATURES`] values are the shape features when
/// `with_shape`.
fn fit_theta(x: &[f32], y: &[bool], n: usize, with_shape: bool, l2: f64) -> Result<Theta> {
    let extra = if with_shape { SHAPE_FEATURES } else { 0 };
    let Fitted {
        mut mean,
        mut std,
        mut weights,
        intercept,
    } = fit(x, y, n + extra, l2)?;
    let shape = with_shape.then(|| ShapeTerm {
        mean: mean.split_off(n),
        std: std.split_off(n),
        weights: weights.split_off(n),
    });
    Ok(Theta {
        mean,
        std,
        weights,
        intercept,
        shape,
    })
}

fn score(model: &GraspPointModel, scenes: &[Labelled]) -> Scores {
    score_folded(&model.features, &model.folded(), scenes)
}

/// [`score`] of a folded θ over `spec`'s features.
fn score_folded<'a>(
    spec: &FeatureSpec,
    folded: &FoldedModel,
    scenes: impl IntoIterator<Item = &'a Labelled>,
) -> Scores {
    let mut maps = FeatureMaps::default();
    let (mut right, mut total, mut tp, mut fp, mut pos) = (0usize, 0usize, 0usize, 0usize, 0usize);
    let (mut tp5, mut tn5) = (0usize, 0usize);
    for s in scenes {
        let (w, h) = (s.crop.rect.width as usize, s.crop.rect.height as usize);
        maps.compute(spec, w, h, &s.crop.y, &s.crop.cb, &s.crop.cr);
        for (&(x, y, label), f) in s.pixels.iter().zip(&s.shape) {
            let p = folded.probability(&maps, x as usize, y as usize, f);
            total += 1;
            pos += label as usize;
            right += ((p > 0.5) == label) as usize;
            tp5 += (label && p > 0.5) as usize;
            tn5 += (!label && p <= 0.5) as usize;
            if p > 0.9 {
                if label { tp += 1 } else { fp += 1 }
            }
        }
    }
    let div = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    Scores {
        features: spec.len(),
        accuracy: div(right, total),
        precision_at_0_9: div(tp, tp + fp),
        recall_at_0_9: div(tp, pos),
        balanced_accuracy: 0.5 * (div(tp5, pos) + div(tn5, total - pos)),
        positive_share: div(pos, total),
    }
}

/// Renders the scenes, fits both feature sets, scores them and writes the chosen model.
pub fn train(opts: &TrainGraspPointsOptions, world: &World, lib: &ObjectLibrary) -> Result<Report> {
    if opts.train_scenes == 0 || opts.test_scenes == 0 {
        bail!("--scenes and --test-scenes must be at least 1");
    }
    if !(1..=17).contains(&opts.selected_filters) {
        bail!(
            "--selected-filters must be 1 to 17, got {}",
            opts.selected_filters
        );
    }
    let pool = crate::support::thread_pool(opts.threads)?;
    let test_seed = opts.seed.wrapping_add(1_000_003);
    let pb = crate::support::progress_bar(
        (opts.train_scenes + opts.test_scenes) as u64,
        "rendering + stereo",
    );
    let src = Source {
        world,
        lib,
        augment: opts.augment,
    };
    let (train_set, skipped_train) = collect(
        src,
        opts.seed,
        opts.train_scenes,
        opts.pixels_per_scene,
        &pool,
        &pb,
    )?;
    let (test_set, skipped_test) = collect(src, test_seed, opts.test_scenes, 2000, &pool, &pb)?;
    pb.finish_and_clear();

    let info = |train_pixels: usize, test: &Scores, notes: Vec<String>| TrainingInfo {
        data_seed: opts.seed,
        train_scenes: train_set.len(),
        test_scenes: test_set.len(),
        train_pixels,
        test_pixels: test_set.iter().map(|s| s.pixels.len()).sum(),
        test_accuracy: test.accuracy,
        test_precision_at_0_9: test.precision_at_0_9,
        test_recall_at_0_9: test.recall_at_0_9,
        notes,
    };
    let build = |spec: FeatureSpec, with_shape: bool| -> Result<(GraspPointModel, usize)> {
        let (x, y) = design(&train_set, &spec, with_shape);
        let theta = fit_theta(&x, &y, spec.len(), with_shape, opts.l2)?;
        let placeholder = Scores {
            features: 0,
            accuracy: 0.0,
            precision_at_0_9: 0.0,
            recall_at_0_9: 0.0,
            balanced_accuracy: 0.0,
            positive_share: 0.0,
        };
        Ok((
            GraspPointModel {
                version: MODEL_VERSION,
                features: spec,
                theta,
                training: info(y.len(), &placeholder, vec![]),
                classes: vec![],
            },
            y.len(),
        ))
    };
    let (mut full, n_full) = build(
        FeatureSpec {
            sqrt: opts.sqrt,
            ..FeatureSpec::saxena()
        },
        opts.shape,
    )?;
    let full_scores = score(&full, &test_set);

    // Rank filters by their share of the full model's |θ|.
    let spec = &full.features;
    let per = spec.channels() / spec.filters.len();
    let mut share = vec![0f64; spec.filters.len()];
    for (k, w) in full.theta.weights.iter().enumerate() {
        share[(k % spec.channels()) / per] += w.abs() as f64;
    }
    let total: f64 = share.iter().sum::<f64>().max(1e-12);
    let mut ranking: Vec<(usize, f64)> = share.iter().map(|s| s / total).enumerate().collect();
    ranking.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut chosen: Vec<u8> = ranking[..opts.selected_filters]
        .iter()
        .map(|&(f, _)| spec.filters[f])
        .collect();
    chosen.sort_unstable();
    let selected_spec = FeatureSpec {
        filters: chosen,
        energies: vec![Energy::Absolute, Energy::Squared],
        scales: 3,
        neighbourhood: Neighbourhood::Cross,
        sqrt: opts.sqrt,
    };
    let (mut selected, n_sel) = build(selected_spec.clone(), opts.shape)?;
    let selected_scores = score(&selected, &test_set);
    // what the shape features add: the selected filters alone
    let without_shape = if opts.shape {
        Some(score(&build(selected_spec, false)?.0, &test_set))
    } else {
        None
    };
    let ranking: Vec<(String, f64)> = ranking
        .iter()
        .map(|&(f, s)| (FILTER_NAMES[spec.filters[f] as usize].to_string(), s))
        .collect();
    let names: Vec<&str> = ranking[..opts.selected_filters]
        .iter()
        .map(|(n, _)| n.as_str())
        .collect();
    let mut notes = vec![
        format!(
            "features: Saxena's 459 (test accuracy {:.4}, precision@0.9 {:.4}) against {} selected ({:.4}, {:.4})",
            full_scores.accuracy,
            full_scores.precision_at_0_9,
            selected_scores.features,
            selected_scores.accuracy,
            selected_scores.precision_at_0_9
        ),
        format!(
            "selection: filters ranked by their share of the full model's standardised |θ|; kept {}",
            names.join(", ")
        ),
        format!(
            "augmentation: {}",
            if opts.augment {
                "random light direction, ambient/diffuse, exposure gain 0.7-1.3, gamma 0.8-1.25, colour tint ±10%, noise σ 0.5-5, blur σ 0-1.2"
            } else {
                "none"
            }
        ),
        format!("scenes skipped (isolation failed): {skipped_train} train, {skipped_test} test"),
    ];
    if let Some(w) = &without_shape {
        notes.push(format!(
            "shape features ({}) beside the filters: selected filters alone test accuracy {:.4}, precision@0.9 {:.4}, recall@0.9 {:.4}; with them {:.4}, {:.4}, {:.4}",
            SHAPE_NAMES.join(", "),
            w.accuracy,
            w.precision_at_0_9,
            w.recall_at_0_9,
            selected_scores.accuracy,
            selected_scores.precision_at_0_9,
            selected_scores.recall_at_0_9
        ));
    }
    let prefer_selected = selected_scores.accuracy + opts.max_accuracy_loss >= full_scores.accuracy;
    full.training = info(n_full, &full_scores, notes.clone());
    selected.training = info(n_sel, &selected_scores, notes);
    let mut model = if prefer_selected { selected } else { full };
    let mut without = Vec::new();
    let classes = if opts.class_models {
        class_terms(
            &model,
            &train_set,
            &test_set,
            &lib.classes,
            opts.l2,
            &mut without,
        )?
    } else {
        Vec::new()
    };
    model.training.notes.append(&mut without);
    for (term, r) in &classes {
        model.training.notes.push(format!(
            "class `{}`: its own θ test accuracy {:.4}, precision@0.9 {:.4}, recall@0.9 {:.4}; the shared θ on its pixels {:.4}, {:.4}, {:.4}",
            term.class,
            r.own.accuracy,
            r.own.precision_at_0_9,
            r.own.recall_at_0_9,
            r.shared.accuracy,
            r.shared.precision_at_0_9,
            r.shared.recall_at_0_9
        ));
    }
    let (terms, class_reports): (Vec<ClassTerm>, Vec<ClassReport>) = classes.into_iter().unzip();
    model.classes = terms;
    let train_fit = score(&model, &train_set);
    if let Some(dir) = opts.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    model
        .save(&opts.output)
        .with_context(|| format!("writing {}", opts.output.display()))?;
    Ok(Report {
        model,
        full: full_scores,
        selected: selected_scores,
        train_fit,
        without_shape,
        ranking,
        skipped: (skipped_train, skipped_test),
        classes: class_reports,
    })
}

/// Each class's own θ over `model`'s features (and its shape features when it has them),
/// fitted on that class's training pixels, with its test figures beside the shared θ's on the
/// same pixels. A class without both labels among its pixels gets none (the shared θ serves);
/// a note saying so goes to `without`.
fn class_terms(
    model: &GraspPointModel,
    train: &[Labelled],
    test: &[Labelled],
    names: &[String],
    l2: f64,
    without: &mut Vec<String>,
) -> Result<Vec<(ClassTerm, ClassReport)>> {
    let shared = model.folded();
    let with_shape = model.theta.shape.is_some();
    let mut out = Vec::new();
    for (k, name) in names.iter().enumerate() {
        let of_class = |s: &&Labelled| s.class == k;
        let (x, y) = design(train.iter().filter(of_class), &model.features, with_shape);
        let Ok(theta) = fit_theta(&x, &y, model.features.len(), with_shape, l2) else {
            without.push(format!(
                "class `{name}`: no θ of its own ({} labelled pixels, not enough of both kinds); the shared θ serves",
                y.len()
            ));
            continue;
        };
        let own = score_folded(
            &model.features,
            &theta.folded(),
            test.iter().filter(of_class),
        );
        let shared_scores = score_folded(&model.features, &shared, test.iter().filter(of_class));
        let term = ClassTerm {
            class: name.clone(),
            theta,
            train_pixels: y.len(),
            test_pixels: test.iter().filter(of_class).map(|s| s.pixels.len()).sum(),
            test_accuracy: own.accuracy,
            test_precision_at_0_9: own.precision_at_0_9,
            test_recall_at_0_9: own.recall_at_0_9,
        };
        out.push((
            term,
            ClassReport {
                class: name.clone(),
                own,
                shared: shared_scores,
            },
        ));
    }
    Ok(out)
}
