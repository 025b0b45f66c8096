//! Evaluation suites: a YAML file (`configs/eval/*.yml`) deserialised into [`Suite`], and the
//! seeded sampler that turns one group entry into one concrete scene (objects, head pose, target).
//!
//! Every key is documented on its field; unknown keys are rejected so that a typo fails loudly.
//! Positions are world metres (x from the robot toward the human, y to the robot's left, z up),
//! as in the sim's scene scripts.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use gaze2act_sim::{
    EgoCameraConfig, G1Mode, GazeModelConfig, ObjectConfig, ObjectKind, Pattern, RobotCameraConfig,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;

/// One evaluation suite: shared sim settings, the sampling ranges and the case groups.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Suite {
    /// Name of the suite, written into every case (`suite` field of `cases.jsonl`).
    pub name: String,
    /// Seed of every random choice (layouts, colours, head pose, sim noise). Case `i` of group `g`
    /// draws from its own ChaCha stream `(seed, g, i)`, so a case does not change when other
    /// groups are added or `--limit` is used.
    pub seed: u64,
    /// Cameras, G1 and timing of the simulated episodes.
    #[serde(default)]
    pub sim: SimSettings,
    /// Where objects may stand and how far apart.
    #[serde(default)]
    pub table: TableRegion,
    /// The human's head pose and its per-case random offsets.
    #[serde(default)]
    pub head: HeadVariation,
    /// When a sampled case is kept (otherwise it is resampled).
    #[serde(default)]
    pub acceptance: Acceptance,
    /// Unrelated objects added to every case of groups with `clutter: true`.
    #[serde(default)]
    pub clutter: Clutter,
    /// The case groups; each group is one reported category.
    pub groups: Vec<Group>,
}

/// Simulation settings shared by all cases of a suite.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSettings {
    /// Unitree's `g1_29dof.xml`; a relative path is resolved like the sim's scene scripts
    /// (against the repository root found from the suite file's folder).
    pub g1_model: PathBuf,
    /// `auto` (use the G1 when found, else a fixed camera mount), `required` or `off`.
    pub g1: G1Mode,
    /// The ego (Aria-like) camera: `{width, height, fovy_deg}`; default 512×512, 110°.
    /// A group may override it (`groups[].ego_camera`).
    pub ego_camera: EgoCameraConfig,
    /// The robot head camera: `{width, height, fovy_deg, offset, pitch_deg}`; default
    /// 640×480, 58°, the G1's D435 mount.
    pub robot_camera: RobotCameraConfig,
    /// Sim step rate, Hz.
    pub frame_rate_hz: f64,
    /// When the keyword is heard, seconds after the start (the gaze is on the target from t = 0,
    /// so the head has had this long to turn toward it).
    pub trigger_s: f64,
    /// Extra frames after the trigger frame to wait for a usable fixation sample (gaze present,
    /// not in a saccade, on the target in the ego view) before the case is resampled.
    pub max_extra_frames: u32,
    /// Eye-movement noise model (the sim's `gaze:` block: jitter, drift, saccades).
    pub gaze: GazeModelConfig,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            g1_model: PathBuf::from("../shared/models/unitree_g1/g1_29dof.xml"),
            g1: G1Mode::Auto,
            ego_camera: EgoCameraConfig::default(),
            robot_camera: RobotCameraConfig::default(),
            frame_rate_hz: 10.0,
            trigger_s: 0.3,
            max_extra_frames: 5,
            gaze: GazeModelConfig::default(),
        }
    }
}

/// The rectangle of the table top that object centres (with their footprint) must stay inside,
/// and the clearance between footprints.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableRegion {
    /// World x range, metres (the table spans [0.30, 0.92]; the G1's arms reach over its near
    /// edge, so suites usually start a little further out).
    pub x: [f64; 2],
    /// World y range, metres (the table spans [-0.55, 0.55]).
    pub y: [f64; 2],
    /// Smallest gap between two objects' footprint circles, metres.
    pub min_gap_m: f64,
}

impl Default for TableRegion {
    fn default() -> Self {
        Self {
            x: [0.30, 0.92],
            y: [-0.55, 0.55],
            min_gap_m: 0.03,
        }
    }
}

/// The head (ego camera) rest pose and its per-case random offsets (uniform in ±jitter per axis).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadVariation {
    /// Rest position of the ego camera, world metres (scene-default: [1.07, 0.05, 1.52]).
    pub position: [f64; 3],
    /// Half-range of the uniform offset added to `position`, per axis, metres.
    pub position_jitter_m: [f64; 3],
    /// Point the head faces at rest, world metres.
    pub look_at: [f64; 3],
    /// Half-range of the uniform offset added to `look_at`, per axis, metres.
    pub look_at_jitter_m: [f64; 3],
    /// Positional sway amplitude, metres (the sim's `head.sway_m`).
    pub sway_m: f64,
    /// Rotational sway amplitude, degrees.
    pub sway_deg: f64,
    /// Fraction of the gaze shift the head follows (0..1).
    pub follow_gain: f64,
    /// Time constant of the head turn, seconds.
    pub follow_tau_s: f64,
    /// Where the operator stands around the table, degrees about the vertical axis through
    /// `operator_pivot`, counter-clockwise seen from above: 180 is `position` / `look_at` as
    /// given (across the table, facing the robot), 90 the table's side on the robot's right
    /// (−y), 0 the robot's side of the table, next to the robot and looking over its shoulder,
    /// 270 the robot's left. Case `i` of a group uses angle `i % n` (round-robin) and look-alike
    /// `(i / n) % lookalikes` as its target, so every angle sees every target; with more than one
    /// angle the category gets the suffix `_op{angle}` (e.g. `identical_twins_op90`) and case
    /// ids count per angle. Another angle turns the rest `position` and `look_at` about the
    /// pivot, then moves the position out along the ray from the pivot until it is as far
    /// outside the table top (x 0.25–0.95, y ±0.6, crates/sim/assets/scene.xml) as the 180°
    /// pose is, then sideways (along y, away from the robot) until it is `robot_clearance_m`
    /// from the G1's pelvis; the per-case jitter is turned with it (its first axis stays the
    /// operator's depth, its second the operator's lateral). Integers in [0, 360).
    pub operator_angles_deg: Vec<i32>,
    /// The vertical axis the operator pose turns about, world x and y metres (the table centre).
    pub operator_pivot: [f64; 2],
    /// Smallest horizontal distance of a turned head position (rest pose and jittered) from the
    /// G1's pelvis axis, metres (keeps the 0° operator beside the robot, not inside it or right
    /// behind its head); closer ones are moved sideways along y.
    pub robot_clearance_m: f64,
}

impl Default for HeadVariation {
    fn default() -> Self {
        let rest = gaze2act_sim::HeadConfig::default();
        Self {
            position: rest.position,
            position_jitter_m: [0.06, 0.12, 0.05],
            look_at: rest.look_at,
            look_at_jitter_m: [0.05, 0.08, 0.0],
            sway_m: rest.sway_m,
            sway_deg: rest.sway_deg,
            follow_gain: rest.follow_gain,
            follow_tau_s: rest.follow_tau_s,
            operator_angles_deg: vec![180],
            operator_pivot: [0.61, 0.0],
            robot_clearance_m: 0.45,
        }
    }
}

/// The table top's extent in the world, metres (crates/sim/assets/scene.xml: x 0.25–0.95,
/// y ±0.6).
const TABLE_TOP_X: [f64; 2] = [0.25, 0.95];
const TABLE_TOP_Y: [f64; 2] = [-0.6, 0.6];

/// How far a point is outside the table top horizontally (the largest excess over an edge;
/// negative inside).
fn table_gap(p: [f64; 2]) -> f64 {
    (TABLE_TOP_X[0] - p[0])
        .max(p[0] - TABLE_TOP_X[1])
        .max(TABLE_TOP_Y[0] - p[1])
        .max(p[1] - TABLE_TOP_Y[1])
}

/// `v` turned by `deg` counter-clockwise seen from above (x toward y).
fn turn(v: [f64; 2], deg: f64) -> [f64; 2] {
    let (s, c) = deg.to_radians().sin_cos();
    let round = |x: f64| if x.abs() < 1e-12 { 0.0 } else { x };
    let (s, c) = (round(s), round(c));
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

impl HeadVariation {
    /// The rest head position and look-at point of an operator at `angle_deg` (see
    /// `operator_angles_deg`); 180 returns `position` and `look_at` unchanged.
    pub fn operator_rest_pose(&self, angle_deg: i32) -> ([f64; 3], [f64; 3]) {
        let delta = f64::from(angle_deg - 180);
        if delta == 0.0 {
            return (self.position, self.look_at);
        }
        let pivot = self.operator_pivot;
        let about_pivot = |p: [f64; 3]| {
            let v = turn([p[0] - pivot[0], p[1] - pivot[1]], delta);
            [pivot[0] + v[0], pivot[1] + v[1], p[2]]
        };
        let mut position = about_pivot(self.position);
        let look_at = about_pivot(self.look_at);
        // Keep the 180° pose's distance from the table edge (bisection along the pivot ray;
        // the gap grows monotonically along it, the pivot being on the table).
        let standoff = table_gap([self.position[0], self.position[1]]);
        let at = |t: f64| {
            [
                pivot[0] + t * (position[0] - pivot[0]),
                pivot[1] + t * (position[1] - pivot[1]),
            ]
        };
        if table_gap(at(1.0)) < standoff {
            let (mut lo, mut hi) = (1.0, 2.0);
            while table_gap(at(hi)) < standoff && hi < 64.0 {
                hi *= 2.0;
            }
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if table_gap(at(mid)) < standoff {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let p = at(hi);
            position = [p[0], p[1], position[2]];
        }
        (self.clear_of_robot(position), look_at)
    }

    /// `position` moved sideways (along y, away from the G1's pelvis axis) until it is
    /// `robot_clearance_m` from that axis horizontally: beside the robot, not inside it.
    pub fn clear_of_robot(&self, mut position: [f64; 3]) -> [f64; 3] {
        let pelvis = gaze2act_sim::RobotConfig::default().pelvis_pos;
        let (dx, dy) = (position[0] - pelvis[0], position[1] - pelvis[1]);
        let r = self.robot_clearance_m;
        if dx.hypot(dy) < r {
            let side = if dy > 0.0 { 1.0 } else { -1.0 };
            position[1] = pelvis[1] + side * (r * r - dx * dx).max(0.0).sqrt();
        }
        position
    }

    /// The category suffix of an operator angle (`_op{angle}` when several are configured).
    pub fn category_suffix(&self, angle_deg: i32) -> String {
        if self.operator_angles_deg.len() > 1 {
            format!("_op{angle_deg}")
        } else {
            String::new()
        }
    }
}

/// When a sampled case is kept.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Acceptance {
    /// Fewest robot-view pixels of the target object (occluded by the G1's arm, outside the
    /// view or too small otherwise: resample).
    pub min_target_px: usize,
    /// Fewest robot-view pixels of the target part (part groups only).
    pub min_part_px: usize,
    /// Fewest ego-view pixels of the target object.
    pub min_ego_target_px: usize,
    /// Require the gaze sample to fall on the target (the part for part groups) in the ego
    /// view's ground truth; fixation noise can miss small parts.
    pub gaze_on_target: bool,
    /// Samples tried per case before generation fails.
    pub max_attempts: u32,
}

impl Default for Acceptance {
    fn default() -> Self {
        Self {
            min_target_px: 150,
            min_part_px: 30,
            min_ego_target_px: 20,
            gaze_on_target: true,
            max_attempts: 25,
        }
    }
}

/// Unrelated objects scattered around the look-alikes.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Clutter {
    /// Inclusive range of how many clutter objects a case gets.
    pub count: [usize; 2],
    /// What they are drawn from (without replacement); entries whose kind is one of the group's
    /// look-alike kinds are skipped, so clutter is never a look-alike.
    pub pool: Vec<ObjectSpec>,
}

/// One group of cases: a set of look-alikes, one of which the gaze is on; one reported category.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Group {
    /// Category name in the cases file and the score report (letters, digits, `_`, `-`).
    pub category: String,
    /// Number of cases.
    pub cases: usize,
    /// The look-alike objects (one or more). Case `i` puts the gaze on look-alike
    /// `i % lookalikes.len()`, so targets are balanced. Each is named `name` or `<kind>_<a|b|c…>`.
    pub lookalikes: Vec<ObjectSpec>,
    /// Part of the target the gaze goes to (`handle`, `neck`, `head`, …); the case then gets a
    /// part ground truth (`gt_part_mask`). Default: the object (its main part's centre).
    #[serde(default)]
    pub part: Option<String>,
    /// One uniform colour offset in ±this, drawn per case and added to every look-alike's `rgba`
    /// alike (varies appearance across cases while keeping the look-alikes' difference).
    #[serde(default)]
    pub shared_rgba_jitter: f32,
    /// Whether the suite's clutter is added.
    #[serde(default = "yes")]
    pub clutter: bool,
    /// Override of the suite's ego camera for this group (e.g. a 1024×1024 variant).
    #[serde(default)]
    pub ego_camera: Option<EgoCameraConfig>,
    /// The G1's arm on the target's side reaches onto the target (the expert's reach posture
    /// of `gaze2act train`, this fraction of the way, drawn uniformly), and a case is kept only
    /// when the hand touches or covers the target in the robot view: segmentation where the
    /// hand meets the object.
    #[serde(default)]
    pub hand_on_target: Option<[f64; 2]>,
}

fn yes() -> bool {
    true
}

/// How one object is drawn.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Object name; default `<kind>_<letter>` for look-alikes, `clutter_<k>` for clutter.
    #[serde(default)]
    pub name: Option<String>,
    /// The sim's object kind: cup, glass, bottle, bun, croissant, fruit, paper_ball, hammer,
    /// bowl, bin.
    pub kind: ObjectKind,
    /// Main colour RGBA in 0..1 (alpha < 1: translucent). Default: the kind's colour.
    #[serde(default)]
    pub rgba: Option<[f32; 4]>,
    /// Secondary colour (rim, cap, hammer head, pattern dots…). Default: the kind's.
    #[serde(default)]
    pub rgba2: Option<[f32; 4]>,
    /// Independent uniform offset in ±this per RGB channel of `rgba` (and `rgba2`), per object.
    #[serde(default)]
    pub rgba_jitter: f32,
    /// Surface pattern: plain, checker, dots.
    #[serde(default)]
    pub pattern: Pattern,
    /// Yaw range `[lo, hi]`, degrees, drawn uniformly (equal bounds: fixed yaw).
    #[serde(default = "full_turn")]
    pub yaw_deg: [f64; 2],
}

fn full_turn() -> [f64; 2] {
    [0.0, 360.0]
}

/// Radius of the circle around an object's origin that covers its footprint on the table,
/// metres (from the MJCF templates in crates/sim/assets/objects).
pub fn footprint_radius(kind: ObjectKind) -> f64 {
    match kind {
        ObjectKind::Cup => 0.075,
        ObjectKind::Glass => 0.037,
        ObjectKind::Bottle => 0.033,
        ObjectKind::Bun => 0.051,
        ObjectKind::Croissant => 0.09,
        ObjectKind::Fruit => 0.037,
        ObjectKind::PaperBall => 0.036,
        ObjectKind::Hammer => 0.146,
        ObjectKind::Bowl => 0.086,
        ObjectKind::Bin => 0.108,
    }
}

/// One concrete, sampled case.
#[derive(Debug, Clone)]
pub struct SampledCase {
    /// All objects (look-alikes first).
    pub objects: Vec<ObjectConfig>,
    /// Name of the object the gaze is on.
    pub target: String,
    /// The target part, for part groups.
    pub part: Option<String>,
    /// Names of the other look-alikes.
    pub distractors: Vec<String>,
    /// Head rest position and look-at point.
    pub head_position: [f64; 3],
    pub head_look_at: [f64; 3],
    /// Seed of the sim's own noise.
    pub sim_seed: u64,
    /// Where the operator stands around the table, degrees (`head.operator_angles_deg`).
    pub operator_angle_deg: i32,
    /// The G1's held arm joints (`hand_on_target` groups), else its default posture.
    pub robot_joints: Option<std::collections::BTreeMap<String, f64>>,
}

impl Suite {
    /// Reads and checks a suite file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading suite {}", path.display()))?;
        let suite: Suite = serde_yaml::from_str(&text)
            .with_context(|| format!("parsing suite {}", path.display()))?;
        suite
            .validate()
            .with_context(|| format!("invalid suite {}", path.display()))?;
        Ok(suite)
    }

    fn validate(&self) -> Result<()> {
        let name_ok = |s: &str| {
            !s.is_empty()
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        };
        ensure!(
            name_ok(&self.name),
            "name `{}`: use [A-Za-z0-9_-]",
            self.name
        );
        let t = &self.table;
        ensure!(
            t.x[0] < t.x[1] && t.y[0] < t.y[1] && t.min_gap_m >= 0.0,
            "table: need x[0] < x[1], y[0] < y[1], min_gap_m >= 0"
        );
        ensure!(
            self.clutter.count[0] <= self.clutter.count[1],
            "clutter.count: need [min, max] with min <= max"
        );
        ensure!(
            self.sim.trigger_s >= 0.0 && self.sim.frame_rate_hz > 0.0,
            "sim: need trigger_s >= 0 and frame_rate_hz > 0"
        );
        ensure!(
            self.acceptance.max_attempts >= 1,
            "acceptance.max_attempts must be >= 1"
        );
        let angles = &self.head.operator_angles_deg;
        ensure!(
            !angles.is_empty() && angles.iter().all(|a| (0..360).contains(a)),
            "head.operator_angles_deg: need one or more integers in [0, 360), got {angles:?}"
        );
        ensure!(
            angles
                .iter()
                .collect::<std::collections::BTreeSet<_>>()
                .len()
                == angles.len(),
            "head.operator_angles_deg: duplicate angle in {angles:?}"
        );
        ensure!(
            self.head.robot_clearance_m >= 0.0,
            "head.robot_clearance_m must be >= 0"
        );
        let mut seen = std::collections::BTreeSet::new();
        for (g, group) in self.groups.iter().enumerate() {
            ensure!(
                name_ok(&group.category),
                "groups[{g}].category `{}`: use [A-Za-z0-9_-]",
                group.category
            );
            ensure!(
                seen.insert(group.category.as_str()),
                "groups[{g}]: duplicate category `{}`",
                group.category
            );
            ensure!(!group.lookalikes.is_empty(), "groups[{g}]: no lookalikes");
            if let Some(part) = &group.part {
                for spec in &group.lookalikes {
                    ensure!(
                        spec.kind.parts().contains(&part.as_str()),
                        "groups[{g}].part `{part}`: a {} has the parts {:?}",
                        spec.kind.as_str(),
                        spec.kind.parts()
                    );
                }
            }
        }
        Ok(())
    }

    /// The ego camera of a group.
    pub fn ego_camera(&self, group: &Group) -> EgoCameraConfig {
        group
            .ego_camera
            .clone()
            .unwrap_or_else(|| self.sim.ego_camera.clone())
    }

    /// The operator angle of case `index` of a group (round-robin over `operator_angles_deg`).
    pub fn operator_angle(&self, index: usize) -> i32 {
        let angles = &self.head.operator_angles_deg;
        angles
            .get(index % angles.len().max(1))
            .copied()
            .unwrap_or(180)
    }

    /// The reported category and case id of case `index` of `group`: the group's category (with
    /// `_op{angle}` when several operator angles are configured) and `<category>-<k>`, `k`
    /// counting the group's cases at that angle.
    pub fn case_name(&self, group: &Group, index: usize) -> (String, String) {
        let category = format!(
            "{}{}",
            group.category,
            self.head.category_suffix(self.operator_angle(index))
        );
        let k = index / self.head.operator_angles_deg.len().max(1);
        let id = format!("{category}-{k:03}");
        (category, id)
    }

    /// Total number of cases.
    pub fn case_count(&self) -> usize {
        self.groups.iter().map(|g| g.cases).sum()
    }

    /// The RNG of case `index` of group `group`: independent of every other case.
    pub fn case_rng(&self, group: usize, index: usize) -> ChaCha8Rng {
        use rand::SeedableRng;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(((group as u64) << 32) | index as u64);
        rng
    }

    /// Samples one case of `group` (index `index` picks the target). `None` when no layout
    /// without overlaps was found.
    pub fn sample(&self, group: &Group, index: usize, rng: &mut ChaCha8Rng) -> Option<SampledCase> {
        let lookalike_kinds: Vec<ObjectKind> = group.lookalikes.iter().map(|s| s.kind).collect();
        let shared: [f32; 3] = std::array::from_fn(|_| symmetric(rng, group.shared_rgba_jitter));
        let mut objects = Vec::new();
        let mut letters = 'a'..='z';
        for spec in &group.lookalikes {
            let default_name = format!("{}_{}", spec.kind.as_str(), letters.next().unwrap_or('z'));
            let name = spec.name.clone().unwrap_or(default_name);
            objects.push(draw_object(spec, name, shared, rng));
        }
        if group.clutter {
            let pool: Vec<&ObjectSpec> = self
                .clutter
                .pool
                .iter()
                .filter(|s| !lookalike_kinds.contains(&s.kind))
                .collect();
            let [lo, hi] = self.clutter.count;
            let count = rng.random_range(lo..=hi).min(pool.len());
            let chosen = rand::seq::index::sample(rng, pool.len(), count);
            for (k, i) in chosen.iter().enumerate() {
                let spec = pool[i];
                let name = spec.name.clone().unwrap_or(format!("clutter_{k}"));
                objects.push(draw_object(spec, name, [0.0; 3], rng));
            }
        }
        let radii: Vec<f64> = objects.iter().map(|o| footprint_radius(o.kind)).collect();
        let positions = sample_layout(rng, &radii, &self.table)?;
        layout_is_valid(&positions, &radii, &self.table).ok()?;
        for (object, pos) in objects.iter_mut().zip(positions) {
            object.pos = pos;
        }
        let angles = self.head.operator_angles_deg.len().max(1);
        let target_index = (index / angles) % group.lookalikes.len();
        let target = objects[target_index].name.clone();
        let distractors = objects[..group.lookalikes.len()]
            .iter()
            .filter(|o| o.name != target)
            .map(|o| o.name.clone())
            .collect();
        let h = &self.head;
        let operator_angle_deg = self.operator_angle(index);
        let (rest_position, rest_look_at) = h.operator_rest_pose(operator_angle_deg);
        let delta = f64::from(operator_angle_deg - 180);
        // The jitter is drawn in the 180° frame and turned with the operator.
        let jitter = |rng: &mut ChaCha8Rng, half: [f64; 3]| -> [f64; 3] {
            let d: [f64; 3] = std::array::from_fn(|k| symmetric(rng, half[k] as f32) as f64);
            if delta == 0.0 {
                d
            } else {
                let v = turn([d[0], d[1]], delta);
                [v[0], v[1], d[2]]
            }
        };
        let dp = jitter(rng, h.position_jitter_m);
        let dl = jitter(rng, h.look_at_jitter_m);
        let mut head_position = std::array::from_fn(|k| rest_position[k] + dp[k]);
        if delta != 0.0 {
            // The jitter must not put a turned operator inside the robot either.
            head_position = h.clear_of_robot(head_position);
        }
        let head_look_at = std::array::from_fn(|k| rest_look_at[k] + dl[k]);
        let robot_joints = group.hand_on_target.map(|[lo, hi]| {
            let robot = gaze2act_sim::RobotConfig::default();
            let held = crate::train::sim_reach::jittered_state(&robot, 0.0, rng);
            let goal =
                crate::train::sim_reach::reach_goal(&held, &robot, objects[target_index].pos);
            let tau = if hi > lo {
                rng.random_range(lo..hi)
            } else {
                lo
            } as f32;
            let reach: [f32; crate::train::sim_reach::JOINTS] =
                std::array::from_fn(|j| held[j] + tau * (goal[j] - held[j]));
            crate::train::sim_reach::arm_joint_map(&reach)
        });
        Some(SampledCase {
            objects,
            target,
            part: group.part.clone(),
            distractors,
            head_position,
            head_look_at,
            sim_seed: rng.random(),
            operator_angle_deg,
            robot_joints,
        })
    }
}

/// A uniform draw in [-half, half] (0 when `half` is 0, without consuming the RNG).
fn symmetric(rng: &mut ChaCha8Rng, half: f32) -> f32 {
    if half > 0.0 {
        rng.random_range(-half..=half)
    } else {
        0.0
    }
}

fn draw_object(
    spec: &ObjectSpec,
    name: String,
    shared: [f32; 3],
    rng: &mut ChaCha8Rng,
) -> ObjectConfig {
    let (default_rgba, default_rgba2) = spec.kind.default_colours();
    let mut shade = |base: [f32; 4], offset: [f32; 3]| -> [f32; 4] {
        let mut c = base;
        for k in 0..3 {
            c[k] = (c[k] + offset[k] + symmetric(rng, spec.rgba_jitter)).clamp(0.0, 1.0);
        }
        c
    };
    let rgba = shade(spec.rgba.unwrap_or(default_rgba), shared);
    let rgba2 = shade(spec.rgba2.unwrap_or(default_rgba2), [0.0; 3]);
    let [lo, hi] = spec.yaw_deg;
    let yaw_deg = if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    };
    ObjectConfig {
        name,
        kind: spec.kind,
        pos: [0.0, 0.0],
        z: None,
        yaw_deg,
        rgba: Some(rgba),
        rgba2: Some(rgba2),
        pattern: spec.pattern,
    }
}

/// Tries per object before the whole layout is restarted, and restarts before giving up.
const TRIES_PER_OBJECT: usize = 200;
const LAYOUT_RESTARTS: usize = 50;

/// Places circles of `radii` uniformly at random inside `region` (each circle wholly inside it)
/// so that no two come closer than `region.min_gap_m`. Deterministic for a given RNG state;
/// `None` when no such layout was found.
pub fn sample_layout(
    rng: &mut ChaCha8Rng,
    radii: &[f64],
    region: &TableRegion,
) -> Option<Vec<[f64; 2]>> {
    'restart: for _ in 0..LAYOUT_RESTARTS {
        let mut placed: Vec<[f64; 2]> = Vec::with_capacity(radii.len());
        for (i, &r) in radii.iter().enumerate() {
            let (x0, x1) = (region.x[0] + r, region.x[1] - r);
            let (y0, y1) = (region.y[0] + r, region.y[1] - r);
            if x0 > x1 || y0 > y1 {
                return None;
            }
            let mut found = None;
            for _ in 0..TRIES_PER_OBJECT {
                let p = [rng.random_range(x0..=x1), rng.random_range(y0..=y1)];
                let clear = placed
                    .iter()
                    .zip(radii)
                    .all(|(q, &rq)| (p[0] - q[0]).hypot(p[1] - q[1]) >= r + rq + region.min_gap_m);
                if clear {
                    found = Some(p);
                    break;
                }
            }
            match found {
                Some(p) => placed.push(p),
                None => {
                    tracing::debug!(object = i, "layout restart");
                    continue 'restart;
                }
            }
        }
        return Some(placed);
    }
    None
}

/// Checks a layout (a guard on the sampler, and for tests): every circle inside the region, pairwise clear.
pub fn layout_is_valid(positions: &[[f64; 2]], radii: &[f64], region: &TableRegion) -> Result<()> {
    for (i, (p, &r)) in positions.iter().zip(radii).enumerate() {
        if p[0] - r < region.x[0] - 1e-9
            || p[0] + r > region.x[1] + 1e-9
            || p[1] - r < region.y[0] - 1e-9
            || p[1] + r > region.y[1] + 1e-9
        {
            bail!("object {i} at {p:?} (r {r}) leaves the region");
        }
        for (j, (q, &rq)) in positions.iter().zip(radii).enumerate().skip(i + 1) {
            let d = (p[0] - q[0]).hypot(p[1] - q[1]);
            if d < r + rq + region.min_gap_m - 1e-9 {
                bail!("objects {i} and {j} overlap: distance {d:.3} m");
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn region() -> TableRegion {
        TableRegion {
            x: [0.36, 0.90],
            y: [-0.45, 0.45],
            min_gap_m: 0.03,
        }
    }

    #[test]
    fn layouts_never_overlap_and_stay_on_the_table() {
        let radii = [0.075, 0.075, 0.146, 0.037, 0.09, 0.086];
        for seed in 0..200 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let layout = sample_layout(&mut rng, &radii, &region()).expect("a layout fits");
            assert_eq!(layout.len(), radii.len());
            layout_is_valid(&layout, &radii, &region()).expect("valid layout");
        }
    }

    #[test]
    fn layouts_are_deterministic_per_seed() {
        let radii = [0.075, 0.037, 0.05];
        let draw = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            sample_layout(&mut rng, &radii, &region())
        };
        assert_eq!(draw(11), draw(11));
        assert_ne!(draw(11), draw(12));
    }

    #[test]
    fn impossible_layouts_are_refused() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let tiny = TableRegion {
            x: [0.0, 0.2],
            y: [0.0, 0.2],
            min_gap_m: 0.0,
        };
        assert!(sample_layout(&mut rng, &[0.09, 0.09, 0.09], &tiny).is_none());
        assert!(sample_layout(&mut rng, &[0.2], &tiny).is_none());
    }

    #[test]
    fn validity_check_catches_overlap() {
        let radii = [0.05, 0.05];
        assert!(layout_is_valid(&[[0.5, 0.0], [0.58, 0.0]], &radii, &region()).is_err());
        assert!(layout_is_valid(&[[0.5, 0.0], [0.65, 0.0]], &radii, &region()).is_ok());
    }

    const SUITE: &str = r#"
name: t
seed: 5
table: { x: [0.36, 0.9], y: [-0.45, 0.45] }
clutter:
  count: [1, 2]
  pool:
    - { kind: cup }
    - { kind: bun }
    - { kind: bin }
groups:
  - category: cups
    cases: 4
    lookalikes:
      - { kind: cup, pattern: checker }
      - { kind: cup, pattern: dots }
"#;

    #[test]
    fn sampled_cases_are_deterministic_balanced_and_clutter_is_no_lookalike() {
        let suite: Suite = serde_yaml::from_str(SUITE).expect("parses");
        suite.validate().expect("valid");
        let group = &suite.groups[0];
        let mut targets = Vec::new();
        for i in 0..4 {
            let a = suite
                .sample(group, i, &mut suite.case_rng(0, i))
                .expect("case");
            let b = suite
                .sample(group, i, &mut suite.case_rng(0, i))
                .expect("case");
            assert_eq!(a.objects, b.objects);
            assert_eq!(a.sim_seed, b.sim_seed);
            assert!((3..=4).contains(&a.objects.len()));
            assert!(a.objects[2..].iter().all(|o| o.kind != ObjectKind::Cup));
            let radii: Vec<f64> = a.objects.iter().map(|o| footprint_radius(o.kind)).collect();
            let pos: Vec<[f64; 2]> = a.objects.iter().map(|o| o.pos).collect();
            layout_is_valid(&pos, &radii, &suite.table).expect("valid");
            assert_eq!(a.distractors.len(), 1);
            targets.push(a.target);
        }
        assert_eq!(targets, ["cup_a", "cup_b", "cup_a", "cup_b"]);
        let other = suite
            .sample(group, 0, &mut suite.case_rng(0, 1))
            .expect("case");
        assert_ne!(
            other.objects[0].pos,
            suite
                .sample(group, 0, &mut suite.case_rng(0, 0))
                .expect("case")
                .objects[0]
                .pos
        );
    }

    #[test]
    fn operator_angles_turn_the_head_around_the_table() {
        let head = HeadVariation::default();
        assert_eq!(
            head.operator_rest_pose(180),
            (head.position, head.look_at),
            "180° is the configured pose"
        );
        let standoff = table_gap([head.position[0], head.position[1]]);
        // 90°: at the table's side on the robot's right, as far from the edge as at 180°
        let (p, l) = head.operator_rest_pose(90);
        assert!(p[1] < TABLE_TOP_Y[0], "{p:?}");
        assert!((table_gap([p[0], p[1]]) - standoff).abs() < 1e-6, "{p:?}");
        assert!(
            (l[1] - 0.0).abs() < 0.05 && (l[0] - 0.61).abs() < 0.05,
            "{l:?}"
        );
        // 0°: the robot's side of the table, beside the robot, head above the G1's (≈1.32 m)
        let (p, l) = head.operator_rest_pose(0);
        assert!(p[0] < TABLE_TOP_X[0], "{p:?}");
        assert!(p[0].hypot(p[1]) >= head.robot_clearance_m - 1e-9, "{p:?}");
        assert!(p[2] > 1.4 && p[2] == head.position[2]);
        assert!((l[0] - 0.60).abs() < 1e-9 && l[1].abs() < 1e-9, "{l:?}");
        // 270: the mirror image of 90
        let (q, _) = head.operator_rest_pose(270);
        assert!(q[1] > TABLE_TOP_Y[1]);
    }

    #[test]
    fn operator_angles_go_round_robin_with_balanced_targets_and_suffixed_categories() {
        let one: Suite = serde_yaml::from_str(SUITE).expect("parses");
        let group = &one.groups[0];
        assert_eq!(
            one.case_name(group, 3),
            ("cups".to_owned(), "cups-003".to_owned())
        );
        let three: Suite = serde_yaml::from_str(&SUITE.replace(
            "seed: 5",
            "seed: 5\nhead: { operator_angles_deg: [0, 90, 180] }",
        ))
        .expect("parses");
        three.validate().expect("valid");
        let group = &three.groups[0];
        let mut seen = Vec::new();
        for i in 0..6 {
            let case = three
                .sample(group, i, &mut three.case_rng(0, i))
                .expect("case");
            let (category, id) = three.case_name(group, i);
            seen.push((case.operator_angle_deg, case.target, category, id));
        }
        let expect = [
            (0, "cup_a", "cups_op0", "cups_op0-000"),
            (90, "cup_a", "cups_op90", "cups_op90-000"),
            (180, "cup_a", "cups_op180", "cups_op180-000"),
            (0, "cup_b", "cups_op0", "cups_op0-001"),
            (90, "cup_b", "cups_op90", "cups_op90-001"),
            (180, "cup_b", "cups_op180", "cups_op180-001"),
        ];
        for (got, want) in seen.iter().zip(expect) {
            assert_eq!(
                (got.0, got.1.as_str(), got.2.as_str(), got.3.as_str()),
                want
            );
        }
        // the 0° heads are on the robot's side of the table, never inside the robot
        for i in (0..60).step_by(3) {
            let near = three
                .sample(group, i, &mut three.case_rng(0, i))
                .expect("case");
            let p = near.head_position;
            assert!(p[0] < 0.3, "{p:?}");
            assert!(
                p[0].hypot(p[1]) >= three.head.robot_clearance_m - 1e-9,
                "{p:?}"
            );
        }
        let bad = SUITE.replace("seed: 5", "seed: 5\nhead: { operator_angles_deg: [0, 0] }");
        let bad: Suite = serde_yaml::from_str(&bad).expect("parses");
        assert!(bad.validate().is_err());
    }

    #[test]
    fn unknown_keys_and_bad_parts_are_rejected() {
        let typo = SUITE.replace("seed: 5", "seed: 5\nsede: 6");
        assert!(serde_yaml::from_str::<Suite>(&typo).is_err());
        let bad_part = SUITE.replace("cases: 4", "cases: 4\n    part: head");
        let suite: Suite = serde_yaml::from_str(&bad_part).expect("parses");
        assert!(suite.validate().is_err());
    }
}
