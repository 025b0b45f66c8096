//! Scene matching: the gazed object found as one of the whole objects on the table, with the
//! rest of the scene as context.
//!
//! Both views are segmented into whole objects ([`crate::segment::Segmenter::objects`]). Each
//! ego object is compared with each robot object by appearance (masked mean feature and colour
//! histogram). Each robot object the gazed one could be is then a hypothesis, scored by its own
//! appearance plus the best matching of the other ego objects that keeps the scene's layout:
//! views of objects on one surface from above keep the orientation of every triangle the
//! objects form (a plane-to-plane homography does), so a twin on the wrong side of an anchor
//! costs its match. That is what tells identical twins apart.

use gaze2act_messages::PixelPoint;
use image::RgbImage;

use super::body::own_body;
use super::coarse::{Reference, grow};
use super::config::ContextModel;
use super::ground_plane::{Footprint, GroundFrames, GroundSimilarity};
use super::transfer::{Affine, ContextFit, Homography, MapLimits, PlaneMap, Transfer};
use super::{Grounder, RobotView, same_object};
use crate::Mask;
use crate::features::{colour_histogram, cosine, extract_region, histogram_similarity};

/// An object segmented in the ego view.
pub(crate) struct EgoObject {
    /// Sized like the ego image.
    mask: Mask,
    centroid: PixelPoint,
    feature: Vec<f32>,
    colour: Vec<f32>,
}

impl EgoObject {
    /// Several objects taken as one: masks united, descriptors averaged by area.
    fn joined(parts: &[&EgoObject]) -> EgoObject {
        let first = parts[0];
        let mask = Mask::from_fn(first.mask.width(), first.mask.height(), |x, y| {
            parts.iter().any(|p| p.mask.get(x, y))
        });
        let total = parts.iter().map(|p| p.mask.area()).sum::<usize>().max(1) as f32;
        let mean = |of: fn(&EgoObject) -> &[f32]| -> Vec<f32> {
            let mut sum = vec![0f32; of(first).len()];
            for p in parts {
                let w = p.mask.area() as f32 / total;
                sum.iter_mut().zip(of(p)).for_each(|(s, v)| *s += w * v);
            }
            sum
        };
        EgoObject {
            centroid: mask.centroid().unwrap_or(first.centroid),
            feature: mean(|p| &p.feature),
            colour: mean(|p| &p.colour),
            mask,
        }
    }
}

/// The scene on the table plane (`ground_plane`): objects placed where they stand.
struct OnPlane<'a> {
    frames: &'a GroundFrames,
    /// `pool` without the objects that do not stand on the plane.
    pool: Vec<(usize, Vec<usize>)>,
    /// Footprint pixels, indexed like the scene's objects (centroids where there is none).
    ego: Vec<PixelPoint>,
    robot: Vec<PixelPoint>,
    /// Footprint radii (camera heights; 0 where there is no footprint).
    ego_radius: Vec<f32>,
    robot_radius: Vec<f32>,
    robot_standing: Vec<bool>,
}

/// The scene-matching decision.
#[derive(Debug, Clone)]
pub(crate) struct SceneMatch {
    /// Chosen robot candidate (an object).
    pub chosen: usize,
    /// Its appearance similarity to the gazed ego object.
    pub score: f32,
    /// Hypothesis score minus the best other hypothesis's (1 when there is none).
    pub margin: f32,
    /// How many other objects agreed with the chosen hypothesis.
    pub context: usize,
    /// Appearance alone would have chosen another object.
    pub layout_decided: bool,
    /// Other robot objects looked as much like the gazed one (within `twin_margin`): the
    /// scene context was what decided.
    pub look_alikes: bool,
    /// The gazed ego object, as the reference for fine matching.
    pub reference: Reference,
    /// The gazed ego object's colour histogram ([`SceneMatch::likeness`]).
    pub colour: Vec<f32>,
}

impl SceneMatch {
    /// How much a robot mask with this feature and colour looks like the gazed ego object: the
    /// similarity `score` is of the chosen object.
    pub(crate) fn likeness(&self, colour_weight: f32, feature: &[f32], colour: &[f32]) -> f32 {
        colour_weight * histogram_similarity(&self.colour, colour)
            + (1.0 - colour_weight) * cosine(&self.reference.feature, feature)
    }
}

/// Why scene matching could not be used (the grounder falls back to point-prompt matching).
pub(crate) type NoScene = String;

/// Appearance similarity of an ego and a robot object, in [0, 1]-ish.
fn similarity(colour_weight: f32, e: &EgoObject, feature: &[f32], colour: &[f32]) -> f32 {
    colour_weight * histogram_similarity(&e.colour, colour)
        + (1.0 - colour_weight) * cosine(&e.feature, feature)
}

/// Twice the signed area of the triangle (a, b, c).
fn orientation(a: PixelPoint, b: PixelPoint, c: PixelPoint) -> f32 {
    (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u)
}

pub(crate) fn match_scene(
    g: &Grounder,
    mut objects: Vec<EgoObject>,
    gaze: PixelPoint,
    view: &RobotView,
    ground: Option<&GroundFrames>,
    pin: &dyn Fn() -> Option<PixelPoint>,
) -> Result<SceneMatch, NoScene> {
    let config = &g.config().scene;
    let robot: Vec<usize> = (0..view.candidates.len())
        .filter(|&i| view.candidates[i].object)
        .collect();
    if robot.is_empty() {
        return Err("no whole objects in the robot view".into());
    }
    let started = std::time::Instant::now();
    let gazed = match objects.iter().position(|o| o.mask.contains_point(gaze)) {
        Some(i) => i,
        None => {
            // The gaze may rest just off an outline, or on a part too thin to be segmented
            // (a hammer's neck, absorbed into the table between handle and head): the objects
            // that close to it are taken together as the gazed one.
            let near: Vec<usize> = (0..objects.len())
                .filter(|&i| near_gaze(&objects[i].mask, gaze, config.gaze_slack_px))
                .collect();
            match near.as_slice() {
                [] => return Err("no whole ego object at the gaze".into()),
                [one] => *one,
                several => {
                    let parts: Vec<&EgoObject> = several.iter().map(|&i| &objects[i]).collect();
                    let joined = EgoObject::joined(&parts);
                    objects.push(joined);
                    objects.len() - 1
                }
            }
        }
    };
    // The gaze patch was found at the ego's own scale: it pins the target only where the
    // object appears at about that scale (stereo-like views); across a large change of view a
    // uniform patch correlates anywhere.
    let ego_area = objects[gazed].mask.area().max(1) as f32;
    let same_scale = |i: usize| {
        let ratio = (view.candidates[i].area as f32 / ego_area).sqrt();
        (1.0 / PIN_MAX_SCALE..=PIN_MAX_SCALE).contains(&ratio)
    };
    // Only worth a scan of the robot image when some object is at the ego's scale.
    let pin = if robot.iter().any(|&i| same_scale(i)) {
        pin()
    } else {
        None
    };
    let pinned: Vec<bool> = robot
        .iter()
        .map(|&i| pin.is_some_and(|p| view.candidates[i].mask.contains_point(p)) && same_scale(i))
        .collect();
    if let Some(p) = pin
        && !robot
            .iter()
            .any(|&i| view.candidates[i].mask.contains_point(p))
    {
        // The views look alike at the gaze, but not as whole objects: the patch knows better.
        return Err("the pinned gaze patch lies outside every whole object".into());
    }
    let mut allowed: Vec<bool> = if pinned.iter().any(|&p| p) {
        pinned
    } else {
        vec![true; robot.len()]
    };
    // The robot's own arms are never the target (`own_body_similarity`); they stay context:
    // its hands at the table, seen from both sides, are true pairs.
    if config.own_body_similarity > 0.0 {
        let body = own_body(
            view,
            &robot,
            config.colour_weight,
            config.own_body_similarity,
        );
        tracing::trace!(
            "scene: own body {:?}",
            robot
                .iter()
                .zip(&body)
                .filter(|(_, b)| **b)
                .map(|(&i, _)| view.candidates[i].centroid)
                .collect::<Vec<_>>()
        );
        allowed.iter_mut().zip(&body).for_each(|(a, b)| *a &= !b);
    }
    let sims: Vec<Vec<f32>> = objects
        .iter()
        .map(|e| {
            robot
                .iter()
                .map(|&r| {
                    let c = &view.candidates[r];
                    c.colour.as_ref().map_or(f32::NEG_INFINITY, |colour| {
                        similarity(config.colour_weight, e, view.feature(r), colour)
                    })
                })
                .collect()
        })
        .collect();
    // Pairwise "different objects" among the robot objects, computed once: the search asks
    // it at every step.
    let n_robot = robot.len();
    let mut distinct_table = vec![true; n_robot * n_robot];
    for a in 0..n_robot {
        distinct_table[a * n_robot + a] = false;
        for b in a + 1..n_robot {
            let d = !same_object(
                &view.candidates[robot[a]].mask,
                &view.candidates[robot[b]].mask,
                g.config().same_object_iou,
            );
            distinct_table[a * n_robot + b] = d;
            distinct_table[b * n_robot + a] = d;
        }
    }
    let distinct = |a: usize, b: usize| distinct_table[a * n_robot + b];
    // Hypotheses: the robot objects that look most like the gazed one.
    let mut order: Vec<usize> = (0..robot.len()).collect();
    order.sort_by(|&a, &b| sims[gazed][b].total_cmp(&sims[gazed][a]));
    let top = order
        .iter()
        .filter(|&&j| allowed[j])
        .map(|&j| sims[gazed][j])
        .fold(f32::NEG_INFINITY, f32::max);
    // One hypothesis per object: the best-looking of its granularities.
    let mut hypotheses: Vec<usize> = Vec::new();
    for &j in &order {
        if hypotheses.len() == config.max_hypotheses {
            break;
        }
        if allowed[j]
            && sims[gazed][j].is_finite()
            && top - sims[gazed][j] <= config.hypothesis_margin
            && hypotheses.iter().all(|&h| distinct(h, j))
        {
            hypotheses.push(j);
        }
    }
    if hypotheses.is_empty() {
        return Err("no robot object is comparable with the gazed one".into());
    }
    // Per other ego object, the robot objects `keep` admits as its match, best first (at most
    // `matches_per_object`); objects without any are left out.
    let context_matches = |keep: &dyn Fn(usize, usize) -> bool| -> Vec<(usize, Vec<usize>)> {
        (0..objects.len())
            .filter(|&i| i != gazed && !same_object(&objects[i].mask, &objects[gazed].mask, 0.3))
            .map(|i| {
                let mut js: Vec<usize> = (0..robot.len()).filter(|&j| keep(i, j)).collect();
                js.sort_by(|&a, &b| sims[i][b].total_cmp(&sims[i][a]));
                js.truncate(config.matches_per_object);
                (i, js)
            })
            .filter(|(_, js)| !js.is_empty())
            .collect()
    };
    // The other ego objects, most distinctive first, with their plausible matches: only
    // near-best matches in both directions, since a context object that could match anything
    // (a spurious piece of wall) would fit every hypothesis.
    let best_of_ego: Vec<f32> = sims
        .iter()
        .map(|row| row.iter().copied().fold(f32::NEG_INFINITY, f32::max))
        .collect();
    let best_of_robot: Vec<f32> = (0..robot.len())
        .map(|j| {
            (0..objects.len())
                .filter(|&e| e != gazed)
                .map(|e| sims[e][j])
                .fold(f32::NEG_INFINITY, f32::max)
        })
        .collect();
    let mut others = context_matches(&|i, j| {
        sims[i][j] >= config.min_context_similarity
            && sims[i][j] >= best_of_ego[i] - config.context_margin
            && sims[i][j] >= best_of_robot[j] - config.context_margin
    });
    others.sort_by(|a, b| sims[b.0][b.1[0]].total_cmp(&sims[a.0][a.1[0]]));
    others.truncate(config.max_context_objects);
    tracing::trace!(
        "ego objects {:?}, context {:?}",
        objects
            .iter()
            .map(|o| (o.centroid.u as i32, o.centroid.v as i32, o.mask.area()))
            .collect::<Vec<_>>(),
        others
            .iter()
            .map(|(i, js)| (*i, js.len()))
            .collect::<Vec<_>>()
    );
    // Near-collinear triangles flip orientation with small errors; only clear ones count.
    let side = |m: &Mask| m.area().max(1) as f32;
    let ego_tol = config.min_triangle * side(&objects[gazed].mask);
    let mut bounds = vec![0f32; others.len() + 1];
    for k in (0..others.len()).rev() {
        let (i, js) = &others[k];
        let gain = js
            .iter()
            .map(|&j| sims[*i][j] - config.min_context_similarity)
            .fold(0.0, f32::max);
        bounds[k] = bounds[k + 1] + gain;
    }
    let diagonal = ((view.width as f32).powi(2) + (view.height as f32).powi(2)).sqrt();
    let ego_points: Vec<PixelPoint> = objects.iter().map(|o| o.centroid).collect();
    let robot_points: Vec<PixelPoint> =
        robot.iter().map(|&r| view.candidates[r].centroid).collect();
    // The map has to find its own inliers, so every plausible match is offered (not only the
    // mutual near-best ones the orientation search needs).
    let pool = context_matches(&|i, j| sims[i][j] >= config.min_context_similarity);
    let ego_area: Vec<f32> = objects.iter().map(|o| o.mask.area() as f32).collect();
    let robot_area: Vec<f32> = robot
        .iter()
        .map(|&r| view.candidates[r].area as f32)
        .collect();
    let transfer = Transfer {
        sims: &sims,
        pool: &pool,
        ego: &ego_points,
        robot: &robot_points,
        distinct: &distinct,
        min_sim: config.min_context_similarity,
        inlier_gain: config.transfer_inlier_gain,
        tol_px: config.transfer_tol_frac * diagonal,
        limits: MapLimits {
            scale: (config.transfer_scale[0], config.transfer_scale[1]),
            max_anisotropy: config.transfer_max_anisotropy,
        },
        ego_area: &ego_area,
        robot_area: &robot_area,
        max_area_ratio: config.transfer_area_ratio,
        widths: None,
        max_width_ratio: config.ground_width_ratio,
    };
    // Homography context where the scene has the objects to fix one (a minimal sample is the
    // hypothesis and three more); with fewer, every hypothesis is judged by affine maps.
    let fit_each = |fit: &dyn Fn(usize) -> ContextFit| -> Vec<ContextFit> {
        hypotheses.iter().map(|&t| fit(t)).collect()
    };
    let affine = || fit_each(&|t| transfer.fit::<Affine>(gazed, t, &()));
    // With both cameras' geometry, the table plane seen from above: objects are placed where
    // they stand (`GroundFrame::foot`) and only those standing on it take part.
    let on_plane = ground.filter(|_| config.ground_plane).and_then(|frames| {
        let ego_feet: Vec<Option<Footprint>> =
            objects.iter().map(|o| frames.ego_foot(&o.mask)).collect();
        let robot_feet: Vec<Option<Footprint>> = robot
            .iter()
            .map(|&r| frames.robot_foot(&view.candidates[r].mask))
            .collect();
        ego_feet[gazed]?;
        let pool: Vec<(usize, Vec<usize>)> = pool
            .iter()
            .filter(|(i, _)| ego_feet[*i].is_some())
            .map(|(i, js)| {
                let js = js.iter().copied().filter(|&j| robot_feet[j].is_some());
                (*i, js.collect())
            })
            .collect();
        let placed = |feet: &[Option<Footprint>], at: &[PixelPoint]| -> Vec<PixelPoint> {
            feet.iter()
                .zip(at)
                .map(|(f, c)| f.map_or(*c, |f| f.at))
                .collect()
        };
        let radii = |feet: &[Option<Footprint>]| -> Vec<f32> {
            feet.iter().map(|f| f.map_or(0.0, |f| f.radius)).collect()
        };
        tracing::trace!("scene: ego feet {ego_feet:?}; robot feet {robot_feet:?}");
        Some(OnPlane {
            frames,
            pool,
            ego: placed(&ego_feet, &ego_points),
            robot: placed(&robot_feet, &robot_points),
            ego_radius: radii(&ego_feet),
            robot_radius: radii(&robot_feet),
            robot_standing: robot_feet.iter().map(Option::is_some).collect(),
        })
    });
    let mapped: Option<Vec<ContextFit>> = match config.context {
        _ if !g.config().layout.enabled => None,
        _ if on_plane.is_some() => {
            let plane = on_plane.as_ref().expect("checked");
            let on_plane = Transfer {
                pool: &plane.pool,
                ego: &plane.ego,
                robot: &plane.robot,
                widths: Some((&plane.ego_radius, &plane.robot_radius)),
                ..transfer
            };
            Some(fit_each(&|t| match plane.robot_standing[t] {
                true => on_plane.fit::<GroundSimilarity>(gazed, t, plane.frames),
                false => ContextFit::default(),
            }))
        }
        ContextModel::Orientation => None,
        ContextModel::Transfer => Some(affine()),
        ContextModel::Homography => {
            let fits = fit_each(&|t| transfer.fit::<Homography>(gazed, t, &()));
            let fixed = fits.iter().any(|f| f.pairs.len() + 1 >= Homography::SAMPLE);
            Some(if fixed { fits } else { affine() })
        }
    };
    let appearance_weight = match on_plane {
        Some(_) if mapped.is_some() => config.ground_appearance_weight,
        _ => config.appearance_weight,
    };
    let mut scored: Vec<(usize, f32, usize)> = Vec::new();
    for (h, &t) in hypotheses.iter().enumerate() {
        // (score, agreeing context objects, their pairs); with the layout off, appearance
        // alone decides (and look-alikes stay ambiguous).
        let (context, agreeing, pairs) = if !g.config().layout.enabled {
            (0.0, 0, Vec::new())
        } else if let Some(fits) = &mapped {
            let fit = &fits[h];
            (fit.score, fit.pairs.len(), fit.pairs.clone())
        } else {
            let mut search = Search {
                sims: &sims,
                others: &others,
                ego: &ego_points,
                robot: &robot_points,
                distinct: &distinct,
                ego_tol,
                robot_tol: config.min_triangle * side(&view.candidates[robot[t]].mask),
                min_sim: config.min_context_similarity,
                penalty: config.orientation_penalty,
                matched: vec![(gazed, t)],
                best: (f32::NEG_INFINITY, 0),
                best_pairs: Vec::new(),
                visits: 0,
                bound: &bounds,
                metric_tol: config.metric_tol_frac * diagonal,
                metric_weight: config.metric_weight,
            };
            search.run(0, 0.0);
            (search.best.0, search.best.1, search.best_pairs)
        };
        tracing::trace!(
            "hypothesis {:?}: context {:?}",
            view.candidates[robot[t]].centroid,
            pairs
                .iter()
                .map(|&(i, j)| (
                    objects[i].centroid.u as i32,
                    objects[i].centroid.v as i32,
                    view.candidates[robot[j]].centroid.u as i32,
                    view.candidates[robot[j]].centroid.v as i32,
                    sims[i][j]
                ))
                .collect::<Vec<_>>()
        );
        scored.push((t, appearance_weight * sims[gazed][t] + context, agreeing));
    }
    scored.sort_by(|a, b| b.1.total_cmp(&a.1));
    let (chosen, best_score, context) = scored[0];
    let margin = scored
        .iter()
        .skip(1)
        .find(|s| distinct(s.0, chosen))
        .map_or(1.0, |s| best_score - s.1);
    tracing::debug!(
        "scene: matching {:.1?}; {} ego objects ({} in context), {} robot objects, hypotheses {:?}",
        started.elapsed(),
        objects.len(),
        others.len(),
        robot.len(),
        scored
            .iter()
            .map(|s| (robot[s.0], sims[gazed][s.0], s.1, s.2))
            .collect::<Vec<_>>()
    );
    tracing::trace!(
        "scene: gazed ego object at {:?}; robot objects (centroid, similarity): {:?}",
        objects[gazed].centroid,
        order
            .iter()
            .map(|&j| (view.candidates[robot[j]].centroid, sims[gazed][j]))
            .collect::<Vec<_>>()
    );
    let e = &objects[gazed];
    let region = grow(
        e.mask.bbox().expect("objects are non-empty"),
        0.5,
        e.mask.width(),
        e.mask.height(),
    );
    Ok(SceneMatch {
        chosen: robot[chosen],
        score: sims[gazed][chosen],
        margin,
        context,
        layout_decided: chosen != order[0],
        look_alikes: hypotheses.iter().any(|&j| {
            j != chosen && distinct(j, chosen) && top - sims[gazed][j] <= g.config().twin_margin
        }),
        reference: Reference {
            mask: e.mask.clone(),
            region,
            feature: e.feature.clone(),
        },
        colour: e.colour.clone(),
    })
}

/// Whether `mask` holds `gaze` or comes within `slack` pixels of it.
fn near_gaze(mask: &Mask, gaze: PixelPoint, slack: f32) -> bool {
    mask.nearest_inside(gaze)
        .is_some_and(|(x, y)| (x as f32 + 0.5 - gaze.u).hypot(y as f32 + 0.5 - gaze.v) <= slack)
}

/// The point prompt's answer stands for the gazed ego object only up to this fraction of the
/// ego window (a larger one is the table) ([`describe_ego_objects`]).
const MAX_GAZED_FRACTION: f32 = 0.25;

/// A pinned object may look at most this much larger or smaller (linear) than the ego object.
const PIN_MAX_SCALE: f32 = 1.5;

/// Depth-first search over matchings of the context objects for one hypothesis.
struct Search<'a> {
    sims: &'a [Vec<f32>],
    others: &'a [(usize, Vec<usize>)],
    ego: &'a [PixelPoint],
    robot: &'a [PixelPoint],
    distinct: &'a dyn Fn(usize, usize) -> bool,
    ego_tol: f32,
    robot_tol: f32,
    min_sim: f32,
    penalty: f32,
    /// (ego object, robot object) pairs so far; the first is the hypothesis.
    matched: Vec<(usize, usize)>,
    /// Best (score, matched context objects).
    best: (f32, usize),
    best_pairs: Vec<(usize, usize)>,
    visits: usize,
    /// `bound[k]`: the most context objects `k..` can add.
    bound: &'a [f32],
    metric_tol: f32,
    metric_weight: f32,
}

/// Most leaves one hypothesis's search visits.
const MAX_VISITS: usize = 20_000;

impl Search<'_> {
    fn run(&mut self, k: usize, score: f32) {
        // What the remaining objects could add at best: stop when that cannot beat the best.
        if score + self.bound[k] <= self.best.0 {
            return;
        }
        if k == self.others.len() || self.visits >= MAX_VISITS {
            self.visits += 1;
            if score > self.best.0 {
                let score = score - self.metric_cost();
                if score > self.best.0 {
                    self.best = (score, self.matched.len() - 1);
                    self.best_pairs = self.matched.clone();
                }
            }
            return;
        }
        // Leave this one unmatched …
        self.run(k + 1, score);
        // … or match it to a free robot object, paying for every triangle it flips.
        let (i, js) = &self.others[k];
        for &j in js {
            if !self.matched.iter().all(|&(_, m)| (self.distinct)(j, m)) {
                continue;
            }
            let flips = self.flips(*i, j);
            let gain = self.sims[*i][j] - self.min_sim - self.penalty * flips as f32;
            self.matched.push((*i, j));
            self.run(k + 1, score + gain);
            self.matched.pop();
        }
    }

    /// How badly one affine map explains all matched pairs (hypothesis included): the sum of
    /// squared residuals in units of `metric_tol`, each capped at 1, times `metric_weight`.
    /// Orientation alone cannot tell two look-alikes on the same side of every anchor apart;
    /// distances can. Needs four pairs (three fix an affine map exactly).
    fn metric_cost(&self) -> f32 {
        if self.matched.len() < 4 || self.metric_weight <= 0.0 {
            return 0.0;
        }
        let pairs: Vec<(PixelPoint, PixelPoint)> = self
            .matched
            .iter()
            .map(|&(e, r)| (self.ego[e], self.robot[r]))
            .collect();
        let Some(fit) = Affine::fit(&pairs, &()) else {
            return 0.0;
        };
        let tol2 = self.metric_tol * self.metric_tol;
        let cost: f32 = pairs
            .iter()
            .map(|(e, r)| {
                let m = fit.apply(*e);
                (((m.u - r.u).powi(2) + (m.v - r.v).powi(2)) / tol2).min(1.0)
            })
            .sum();
        self.metric_weight * cost
    }

    /// Triangles of the new pair with two matched pairs whose orientation differs between views.
    fn flips(&self, i: usize, j: usize) -> usize {
        let mut n = 0;
        for a in 0..self.matched.len() {
            for b in a + 1..self.matched.len() {
                let (ea, ra) = self.matched[a];
                let (eb, rb) = self.matched[b];
                let oe = orientation(self.ego[ea], self.ego[eb], self.ego[i]);
                let or = orientation(self.robot[ra], self.robot[rb], self.robot[j]);
                if oe.abs() > self.ego_tol && or.abs() > self.robot_tol && (oe > 0.0) != (or > 0.0)
                {
                    n += 1;
                }
            }
        }
        n
    }
}

/// Whole objects in an ego window around the gaze, with their descriptors.
pub(crate) fn ego_objects(
    g: &Grounder,
    ego: &RgbImage,
    gaze: PixelPoint,
) -> Result<Vec<EgoObject>, NoScene> {
    let started = std::time::Instant::now();
    let objects = describe_ego_objects(g, ego, gaze);
    tracing::debug!("scene: ego objects {:.1?}", started.elapsed());
    objects
}

fn describe_ego_objects(
    g: &Grounder,
    ego: &RgbImage,
    gaze: PixelPoint,
) -> Result<Vec<EgoObject>, NoScene> {
    let config = &g.config().scene;
    let (w, h) = ego.dimensions();
    let side = ((w.max(h) as f32 * config.ego_window_frac) as u32).max(64);
    let (cw, ch) = (side.min(w), side.min(h));
    let x0 = (gaze.u.max(0.0) as u32).saturating_sub(cw / 2).min(w - cw);
    let y0 = (gaze.v.max(0.0) as u32).saturating_sub(ch / 2).min(h - ch);
    let crop = image::imageops::crop_imm(ego, x0, y0, cw, ch).to_image();
    let started = std::time::Instant::now();
    let masks = g
        .segmenter()
        .objects(&crop)
        .map_err(|e| format!("ego segmentation: {e}"))?;
    // One mask per object: granularities of the same object (found at several thresholds)
    // would otherwise count twice as context. The finer one stays (a coarse one may have swallowed a neighbour).
    let mut masks: Vec<Mask> = masks.iter().map(|m| m.placed(w, h, x0, y0)).collect();
    // A small object at the gaze (a paper ball, a fruit) may be in no whole-object mask: the
    // automatic mode merged it with its surroundings or a neighbour. The point prompt at the
    // gaze, what the wearer singled out, gives it then (its finest object-sized answer), and
    // replaces whole objects at the gaze that are `click_merge_ratio` times larger than it.
    let at_gaze = masks
        .iter()
        .filter(|m| near_gaze(m, gaze, config.gaze_slack_px))
        .map(Mask::area)
        .min();
    if at_gaze.is_none() || config.click_merge_ratio > 0.0 {
        let limit = MAX_GAZED_FRACTION * (cw * ch) as f32;
        let at = PixelPoint {
            u: gaze.u - x0 as f32,
            v: gaze.v - y0 as f32,
        };
        let clicked = g
            .segmenter()
            .at_point(&crop, at)
            .map_err(|e| format!("ego point prompt: {e}"))?;
        if let Some(m) = clicked.iter().find(|m| (m.area() as f32) <= limit) {
            let merged = |a: usize| a as f32 > config.click_merge_ratio * m.area() as f32;
            if at_gaze.is_none_or(merged) {
                masks.retain(|a| !(near_gaze(a, gaze, config.gaze_slack_px) && merged(a.area())));
                masks.push(m.placed(w, h, x0, y0));
            }
        }
    }
    masks.sort_by_key(Mask::area);
    let mut distinct: Vec<Mask> = Vec::new();
    for m in masks {
        if distinct
            .iter()
            .all(|d| !same_object(d, &m, g.config().same_object_iou))
        {
            distinct.push(m);
        }
    }
    // The objects nearest the gaze are the context that matters (and each costs a feature
    // extraction): the gazed one and `max_ego_objects − 1` others.
    let mut masks = distinct;
    let distance = |m: &Mask| {
        m.centroid().map_or(f32::INFINITY, |c| {
            (c.u - gaze.u).powi(2) + (c.v - gaze.v).powi(2)
        })
    };
    masks.sort_by(|a, b| {
        b.contains_point(gaze)
            .cmp(&a.contains_point(gaze))
            .then(distance(a).total_cmp(&distance(b)))
    });
    masks.truncate(config.max_ego_objects);
    // Each object's features on its own neighbourhood, zoomed so it spans
    // `ego_cells_across` cells: far objects are small in a wide first-person view.
    let t_segment = started.elapsed();
    let patch = g.features().patch_px() as f32;
    let mut objects = Vec::with_capacity(masks.len());
    for mask in masks {
        let Some(b) = mask.bbox() else { continue };
        let region = grow(b, 0.5, w, h);
        let zoom = (config.ego_cells_across * patch / b.width().max(b.height()).max(1) as f32)
            .clamp(0.25, 8.0);
        let map = extract_region(g.features(), ego, region, zoom)
            .map_err(|e| format!("ego features: {e}"))?;
        let (Some(centroid), Some(feature), Some(colour)) = (
            mask.centroid(),
            map.masked_mean(&mask, g.config().min_cell_coverage),
            colour_histogram(ego, &mask, config.colour_side_px),
        ) else {
            continue;
        };
        objects.push(EgoObject {
            mask,
            centroid,
            feature,
            colour,
        });
    }
    tracing::trace!(
        "ego objects: segmentation {t_segment:.1?}, described {:.1?}",
        started.elapsed() - t_segment
    );
    Ok(objects)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn object(mask: Mask, feature: Vec<f32>) -> EgoObject {
        EgoObject {
            centroid: mask.centroid().unwrap(),
            colour: feature.clone(),
            feature,
            mask,
        }
    }

    #[test]
    fn parts_either_side_of_a_thin_gap_join_into_one_object() {
        // A handle (30 px) and a head (10 px) with a one-pixel gap where the neck was lost.
        let handle = Mask::from_fn(40, 10, |x, y| x < 15 && y < 2);
        let head = Mask::from_fn(40, 10, |x, y| x == 16 && y < 10);
        let (a, b) = (
            object(handle.clone(), vec![1.0, 0.0]),
            object(head.clone(), vec![0.0, 1.0]),
        );
        let joined = EgoObject::joined(&[&a, &b]);
        assert_eq!(joined.mask.area(), handle.area() + head.area());
        assert!(joined.mask.get(0, 0) && joined.mask.get(16, 9) && !joined.mask.get(15, 0));
        // Descriptors weigh each part by its area: 30 : 10.
        assert!(
            (joined.feature[0] - 0.75).abs() < 1e-6,
            "{:?}",
            joined.feature
        );
        assert!(
            (joined.colour[1] - 0.25).abs() < 1e-6,
            "{:?}",
            joined.colour
        );
        let c = joined.mask.centroid().unwrap();
        assert!((joined.centroid.u - c.u).abs() < 1e-6);
    }

    /// Segments by colour: whole objects are everything not grey (a red fruit touching a
    /// yellow plate comes out as one), a click answers the pixels of the clicked colour.
    struct ByColour;

    impl ByColour {
        fn coloured(p: &image::Rgb<u8>) -> bool {
            p.0.iter().max() != p.0.iter().min()
        }
    }

    impl crate::segment::Segmenter for ByColour {
        fn name(&self) -> &str {
            "by-colour"
        }

        fn candidates(&self, image: &RgbImage) -> Result<Vec<Mask>, crate::PerceptionError> {
            let (w, h) = image.dimensions();
            Ok(vec![Mask::from_fn(w, h, |x, y| {
                Self::coloured(image.get_pixel(x, y))
            })])
        }

        fn at_point(
            &self,
            image: &RgbImage,
            point: PixelPoint,
        ) -> Result<Vec<Mask>, crate::PerceptionError> {
            let (w, h) = image.dimensions();
            let at = *image.get_pixel(point.u as u32, point.v as u32);
            Ok(vec![Mask::from_fn(w, h, |x, y| {
                *image.get_pixel(x, y) == at
            })])
        }
    }

    #[test]
    fn the_click_stands_for_a_small_object_merged_with_its_neighbour() {
        // A red fruit (r = 6) touching a yellow plate (r = 20) on a grey table.
        let ego = RgbImage::from_fn(200, 200, |x, y| {
            let d = |cx: f32, cy: f32| (x as f32 - cx).hypot(y as f32 - cy);
            if d(100.0, 100.0) <= 6.0 {
                image::Rgb([200, 30, 30])
            } else if d(126.0, 100.0) <= 20.0 {
                image::Rgb([220, 200, 40])
            } else {
                image::Rgb([120, 120, 120])
            }
        });
        let gaze = PixelPoint { u: 100.0, v: 100.0 };
        let gazed_area = |ratio: f32| {
            let mut config = crate::grounding::GroundingConfig::default();
            config.scene.click_merge_ratio = ratio;
            let g = Grounder::with_segmenter(config, Box::new(ByColour)).unwrap();
            let objects = ego_objects(&g, &ego, gaze).unwrap();
            let at_gaze: Vec<usize> = objects
                .iter()
                .filter(|o| o.mask.contains_point(gaze))
                .map(|o| o.mask.area())
                .collect();
            assert_eq!(at_gaze.len(), 1, "{at_gaze:?}");
            at_gaze[0]
        };
        let fruit = gazed_area(2.0);
        assert!((100..130).contains(&fruit), "the fruit alone: {fruit} px");
        let merged = gazed_area(0.0);
        assert!(merged > 1000, "off, the merged mask stands: {merged} px");
    }

    /// The automatic mode cuts every object at `x = 100` (a finger across it), keeping its
    /// left part; a click answers like [`ByColour`].
    struct CutAt100;

    impl crate::segment::Segmenter for CutAt100 {
        fn name(&self) -> &str {
            "cut-at-100"
        }

        fn candidates(&self, image: &RgbImage) -> Result<Vec<Mask>, crate::PerceptionError> {
            let (w, h) = image.dimensions();
            Ok(vec![Mask::from_fn(w, h, |x, y| {
                x < 100 && ByColour::coloured(image.get_pixel(x, y))
            })])
        }

        fn at_point(
            &self,
            image: &RgbImage,
            point: PixelPoint,
        ) -> Result<Vec<Mask>, crate::PerceptionError> {
            ByColour.at_point(image, point)
        }
    }

    /// A backend whose every answer is an error (a model that could not run).
    struct Failing;

    impl crate::segment::Segmenter for Failing {
        fn name(&self) -> &str {
            "failing"
        }

        fn candidates(&self, _: &RgbImage) -> Result<Vec<Mask>, crate::PerceptionError> {
            Err(crate::PerceptionError::Backend {
                backend: "failing".into(),
                reason: "no model".into(),
            })
        }

        fn at_point(
            &self,
            _: &RgbImage,
            _: PixelPoint,
        ) -> Result<Vec<Mask>, crate::PerceptionError> {
            Err(crate::PerceptionError::Backend {
                backend: "failing".into(),
                reason: "no model".into(),
            })
        }
    }

    #[test]
    fn a_refining_click_completes_a_cut_candidate_and_never_cuts_one() {
        let disc =
            |x: u32, y: u32, cx: f32, cy: f32, r: f32| (x as f32 - cx).hypot(y as f32 - cy) <= r;
        let red = image::Rgb([200, 30, 30]);
        let grey = image::Rgb([120, 120, 120]);
        let scene = |w: u32, cx: f32| {
            RgbImage::from_fn(w, 200, move |x, y| match disc(x, y, cx, 100.0, 16.0) {
                true => red,
                false => grey,
            })
        };
        let (ego, robot) = (scene(200, 100.0), scene(240, 104.0));
        let fruit = Mask::from_fn(240, 200, |x, y| disc(x, y, 104.0, 100.0, 16.0));
        let gaze = PixelPoint { u: 100.0, v: 100.0 };
        let grounder = |min_cover: f32| {
            let config = crate::grounding::GroundingConfig {
                refine_min_cover: min_cover,
                ..Default::default()
            };
            Grounder::with_segmenter(config, Box::new(ByColour))
                .unwrap()
                .with_robot_segmenter(Box::new(CutAt100))
        };
        let cut = grounder(0.8).ground(&ego, gaze, &robot).unwrap();
        let cut_iou = cut.mask.iou(&fruit);
        assert!(
            cut_iou < 0.6,
            "the cut candidate is chosen: IoU {cut_iou:.2}"
        );
        let refined = grounder(0.8)
            .with_refine_segmenter(Box::new(ByColour))
            .ground(&ego, gaze, &robot)
            .unwrap();
        assert!(
            refined.mask.iou(&fruit) > 0.95,
            "refined: IoU {:.2} with the fruit, point {:?}",
            refined.mask.iou(&fruit),
            refined.point
        );
        assert!(refined.point_in_mask);
        // A refiner that fails leaves the chosen mask as it was.
        let kept = grounder(0.8)
            .with_refine_segmenter(Box::new(Failing))
            .ground(&ego, gaze, &robot)
            .unwrap();
        assert_eq!(kept.mask.area(), cut.mask.area());
        // A fruit touching a yellow plate, which the automatic mode merges with it: the click's
        // answer (the fruit alone) holds a fifth of the merged mask, too little to be taken
        // at the default cover, and taken when the cover asked is 0.
        let yellow = image::Rgb([220, 200, 40]);
        let robot = RgbImage::from_fn(240, 200, |x, y| {
            if disc(x, y, 104.0, 100.0, 16.0) {
                red
            } else if disc(x, y, 150.0, 100.0, 30.0) {
                yellow
            } else {
                grey
            }
        });
        let merged = |min_cover: f32| {
            grounder(min_cover)
                .with_robot_segmenter(Box::new(ByColour))
                .with_refine_segmenter(Box::new(ByColour))
                .ground(&ego, gaze, &robot)
                .unwrap()
                .mask
                .iou(&fruit)
        };
        assert!(
            merged(0.8) < 0.5,
            "the merged mask stays: IoU {:.2}",
            merged(0.8)
        );
        assert!(
            merged(0.0) > 0.95,
            "cover 0 takes the fruit: IoU {:.2}",
            merged(0.0)
        );
    }
}
