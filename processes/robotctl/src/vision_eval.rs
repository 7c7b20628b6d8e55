//! `robotctl vision-eval`: the trinocular door detector measured against the simulator's truth
//! (issue #7, DESIGN.md section 8), in this process, with the same libraries door-vision and
//! robot-sim use (`sim` renders, `vision` detects).
//!
//! For each of `--poses N` random robot poses of each world with the target door in view at
//! 1.5-8 m (drawn per pose from the seed: the same seed gives the same poses and images), it
//! renders the three images and runs the detector, then compares:
//! - **detected**: the reported open door lies within `MATCH_RADIUS_M` of the target door's
//!   centre; **false door**: a door was reported anywhere else (at another door of the world,
//!   which the record's `false_door_at_other_door` and the tables count, or where there is
//!   none);
//! - **depth / lateral error**: the position error along / across the viewing ray from the rig
//!   to the true door centre;
//! - **NEES** of the reported pose `(x, y, phi)` under its `P0` (3 dof: 3 on average when `P0` is
//!   consistent).
//!
//! The detection rate is over the views where the door is fully visible (its four corners in
//! all three images, unoccluded); the others are counted too. Two threads, each with its own
//! renderer and detector; results in pose order.

use anyhow::{Context as _, Result, bail};
use geometry::camera::Rig;
use geometry::{Matrix3, Pose2, Vector2, Vector3, wrap_angle};
use rand::Rng;
use serde::Serialize;
use sim::World;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// A reported door this close to the target door's centre is the target door. Any door-width
/// pair that shares one edge with the target lies within 0.2 m of its centre; a report farther
/// off puts a jamb across the path of a 0.6 m robot through a 0.8-0.9 m door, so it is not the
/// door it can pass (0.5 m until this was found to count such reports as detections).
pub const MATCH_RADIUS_M: f64 = 0.2;
/// The distances at which views are drawn, from the rig's centre to the door's (the report's
/// distance bands use the same distance).
pub const DISTANCE_M: (f64, f64) = (1.5, 8.0);
/// Distance bands of the report.
const BANDS: [(f64, f64); 3] = [(1.5, 3.0), (3.0, 5.0), (5.0, 8.0)];
/// The accuracy targets hold for views within this distance, m.
const NEAR_M: f64 = 5.0;
/// The detector's targets (issue #7), counted per world when several are evaluated: detection
/// in this fraction of the fully visible views at least, median depth and lateral errors within
/// 5 m at most these, false doors in this fraction of the views at most, and the mean NEES of
/// `P0` within this band (3 dof: 3 when consistent).
const TARGET_DETECTION: f64 = 0.9;
const TARGET_DEPTH_M: f64 = 0.05;
const TARGET_LATERAL_M: f64 = 0.02;
const TARGET_FALSE_DOORS: f64 = 0.02;
const TARGET_MEAN_NEES: (f64, f64) = (2.0, 4.0);

#[derive(Debug, clap::Args)]
pub struct VisionEvalArgs {
    /// World file (deploy/worlds/*.toml), or a folder meaning every `*.toml` in it (sorted by
    /// name); repeat for several. Several worlds print one row each, the pooled figures and
    /// how many worlds meet the targets.
    #[arg(long, value_name = "FILE|DIR", required = true)]
    pub world: Vec<PathBuf>,
    /// Views to render and evaluate, per world.
    #[arg(long, default_value_t = 200)]
    pub poses: usize,
    /// Seed of the poses, the exposure and the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The camera rig (deploy/config/cameras.toml); the shipped rig without it.
    #[arg(long, value_name = "FILE")]
    pub cameras: Option<PathBuf>,
    /// door-vision's config file (deploy/config/door-vision.toml): the detector runs with its
    /// `[vision]` table, as the process would; the detector's defaults without it.
    #[arg(long, value_name = "FILE")]
    pub vision_config: Option<PathBuf>,
    /// Write one JSON record per view, one per line.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Also write each view's images as PGM triplets `NNNNNN_0.pgm` .. `_2.pgm` into DIR (what
    /// `camera-capture --source pgm:DIR` replays); with several worlds, into `DIR/WORLD-NAME/`.
    #[arg(long, value_name = "DIR")]
    pub save: Option<PathBuf>,
}

/// One evaluated view (the `--json` record).
#[derive(Debug, Clone, Serialize)]
pub struct ViewRecord {
    /// The world's name (its file's `name`).
    pub world: String,
    pub pose: usize,
    pub robot_in_world: [f64; 3],
    /// From the rig to the true door centre.
    pub distance_m: f64,
    pub fully_visible: bool,
    pub detected: bool,
    pub false_door: bool,
    /// The false door is another door of the world (within `MATCH_RADIUS_M` of its centre,
    /// open or closed): a real door, not the exit.
    pub false_door_at_other_door: bool,
    /// Signed errors of the reported door (NaN when not detected).
    pub depth_error_m: f64,
    pub lateral_error_m: f64,
    pub angle_error_rad: f64,
    pub nees: f64,
    /// The target door in the robot frame, `(x, y, phi)`.
    pub truth_in_robot: [f64; 3],
    /// Every door pattern the detector found, the reported one first when there is one.
    pub doors: Vec<DoorRecord>,
    /// Why the detector rejected candidates (first few, the informative reasons before the
    /// width test's), for diagnosis.
    pub rejected: Vec<String>,
}

/// A door pattern found in a view.
#[derive(Debug, Clone, Serialize)]
pub struct DoorRecord {
    /// `(x, y, phi)` in the robot frame.
    pub pose: [f64; 3],
    pub width_m: f64,
    pub open: bool,
    /// Which frame edges gave the pose: `opening`, `casing` or `ambiguous`.
    pub edges: String,
    /// The jambs' floor positions, right then left, robot frame.
    pub jambs: [[f64; 2]; 2],
}

/// The figures of a set of views.
#[derive(Debug, Clone, Default, Serialize)]
pub struct BandSummary {
    pub views: usize,
    pub fully_visible: usize,
    /// Detected among the fully visible views.
    pub detected_visible: usize,
    /// Detected among all views.
    pub detected: usize,
    pub false_doors: usize,
    /// Of them, at another door of the world.
    pub false_at_other_doors: usize,
    pub median_depth_error_m: f64,
    pub p90_depth_error_m: f64,
    pub median_lateral_error_m: f64,
    pub p90_lateral_error_m: f64,
    pub mean_nees: f64,
    pub median_nees: f64,
}

/// [`summarize`] of the views within [`NEAR_M`].
fn summarize_near(records: &[ViewRecord]) -> BandSummary {
    summarize(records.iter().filter(|r| r.distance_m < NEAR_M))
}

fn quantile(values: &mut [f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * q).round() as usize]
}

pub fn summarize<'a>(records: impl IntoIterator<Item = &'a ViewRecord>) -> BandSummary {
    let records: Vec<&ViewRecord> = records.into_iter().collect();
    let detected: Vec<&&ViewRecord> = records.iter().filter(|r| r.detected).collect();
    let mut depth: Vec<f64> = detected.iter().map(|r| r.depth_error_m.abs()).collect();
    let mut lateral: Vec<f64> = detected.iter().map(|r| r.lateral_error_m.abs()).collect();
    let mut nees: Vec<f64> = detected.iter().map(|r| r.nees).collect();
    BandSummary {
        views: records.len(),
        fully_visible: records.iter().filter(|r| r.fully_visible).count(),
        detected_visible: records
            .iter()
            .filter(|r| r.fully_visible && r.detected)
            .count(),
        detected: detected.len(),
        false_doors: records.iter().filter(|r| r.false_door).count(),
        false_at_other_doors: records
            .iter()
            .filter(|r| r.false_door_at_other_door)
            .count(),
        median_depth_error_m: quantile(&mut depth, 0.5),
        p90_depth_error_m: quantile(&mut depth, 0.9),
        median_lateral_error_m: quantile(&mut lateral, 0.5),
        p90_lateral_error_m: quantile(&mut lateral, 0.9),
        mean_nees: if detected.is_empty() {
            f64::NAN
        } else {
            detected.iter().map(|r| r.nees).sum::<f64>() / detected.len() as f64
        },
        median_nees: quantile(&mut nees, 0.5),
    }
}

/// The detector's config: the `[vision]` table of door-vision's config file at `path`, checked
/// as door-vision checks it, or the defaults.
pub fn load_vision_config(path: Option<&Path>) -> Result<vision::VisionConfig> {
    let cfg = runtime::config::load_validated(path, stages::door_vision::Config::validate)?;
    Ok(cfg.vision)
}

/// Whether nothing in the laser-independent 2D geometry lies between `a` and `b` (world frame),
/// obstacles of any height counted: a cheap pre-check that the door can be in view at all.
fn clear_2d(world: &World, a: Vector2<f64>, b: Vector2<f64>) -> bool {
    let d = b - a;
    let obstacles = world.obstacles();
    let crosses = |p: Vector2<f64>, q: Vector2<f64>| {
        let e = q - p;
        let denom = d.x * e.y - d.y * e.x;
        if denom.abs() < 1e-12 {
            return false;
        }
        let w = p - a;
        let t = (w.x * e.y - w.y * e.x) / denom;
        let k = (w.x * d.y - w.y * d.x) / denom;
        (1e-6..1.0 - 1e-3).contains(&t) && (0.0..=1.0).contains(&k)
    };
    if obstacles.segments.iter().any(|s| crosses(s.a, s.b)) {
        return false;
    }
    !obstacles.circles.iter().any(|c| {
        let t = ((c.center - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
        (a + d * t - c.center).norm() < c.radius
    })
}

/// Draws a robot pose with the target door in view: on the room side of the door, the rig
/// 1.5-8 m from it, within 60 degrees of its normal, heading at the door within 15 degrees, clear of
/// obstacles, with a clear line of sight from the rig to the door centre.
pub fn draw_view<R: Rng + ?Sized>(world: &World, rig: &Rig, rng: &mut R) -> Option<Pose2> {
    let door = world.target().pose;
    let radius = world.robot().radius;
    let rig_centre = rig.cameras.iter().map(|c| c.position).sum::<Vector3<f64>>() / 3.0;
    for _ in 0..10_000 {
        let d = rng.random_range(DISTANCE_M.0..DISTANCE_M.1);
        let a = rng.random_range(-60f64..60.0).to_radians();
        // The door's normal points out of the room: the robot stands behind it.
        let dir = door.theta + a;
        let at = Vector2::new(door.x - d * dir.cos(), door.y - d * dir.sin());
        let heading =
            (door.y - at.y).atan2(door.x - at.x) + rng.random_range(-15f64..15.0).to_radians();
        let robot = Pose2::new(at.x, at.y, heading);
        if world.obstacles().disc_hit(at, radius + 0.05).is_some() {
            continue;
        }
        let cam = robot.transform_point(Vector2::new(rig_centre.x, rig_centre.y));
        // `d` is measured from the robot's centre; the rig sits ahead of it. Without this check
        // views at 1.4-1.5 m were drawn, outside every distance band of the report.
        let range = (door.position() - cam).norm();
        if !(DISTANCE_M.0..DISTANCE_M.1).contains(&range) {
            continue;
        }
        if !clear_2d(world, cam, door.position()) {
            continue;
        }
        let door_in_robot = robot.relative(&door);
        let centre = Vector3::new(door_in_robot.x, door_in_robot.y, 1.0);
        if rig
            .cameras
            .iter()
            .all(|c| c.project(&centre).is_some_and(|uv| c.in_image(&uv)))
        {
            return Some(robot);
        }
    }
    None
}

/// The errors of `reported` against `truth` (both door poses in the robot frame): depth and
/// lateral along and across the ray from `eye` (robot frame) to the true centre, the angle.
pub fn errors(truth: &Pose2, reported: &Pose2, eye: Vector2<f64>) -> (f64, f64, f64) {
    let ray = (truth.position() - eye).normalize();
    let e = reported.position() - truth.position();
    let depth = e.dot(&ray);
    let lateral = ray.x * e.y - ray.y * e.x;
    (depth, lateral, wrap_angle(reported.theta - truth.theta))
}

/// `e^T P^-1 e` of the pose error (`NaN` for a singular `P`).
pub fn nees(truth: &Pose2, reported: &Pose2, covariance: &Matrix3<f64>) -> f64 {
    let e = Vector3::new(
        reported.x - truth.x,
        reported.y - truth.y,
        wrap_angle(reported.theta - truth.theta),
    );
    covariance
        .try_inverse()
        .map_or(f64::NAN, |inv| (e.transpose() * inv * e)[0])
}

/// Everything one worker needs.
struct Worker {
    renderer: sim::Renderer,
    detector: vision::DoorDetector,
    images: Vec<u8>,
}

fn evaluate_view(
    w: &mut Worker,
    world: &World,
    rig: &Rig,
    seed: u64,
    index: usize,
    save: Option<&Path>,
) -> Result<ViewRecord> {
    let mut rng = sim::Sim::auxiliary_rng(seed, 1000 + index as u64);
    let Some(robot) = draw_view(world, rig, &mut rng) else {
        bail!(
            "no pose with the target door in view found in {}",
            world.name()
        );
    };
    let n = w.images.len() / 3;
    {
        let (a, rest) = w.images.split_at_mut(n);
        let (b, c) = rest.split_at_mut(n);
        w.renderer
            .render(robot, &mut rng, [a, b, c])
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let (a, rest) = w.images.split_at(n);
    let (b, c) = rest.split_at(n);
    if let Some(dir) = save {
        save_triplet(dir, index, [a, b, c], rig)?;
    }
    let target = world.target_door_index();
    let truth = robot.relative(&world.target().pose);
    let eye = {
        let p = rig.cameras.iter().map(|c| c.position).sum::<Vector3<f64>>() / 3.0;
        Vector2::new(p.x, p.y)
    };
    let detection = w
        .detector
        .detect([a, b, c])
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut record = ViewRecord {
        world: world.name().to_string(),
        pose: index,
        robot_in_world: [robot.x, robot.y, robot.theta],
        distance_m: (truth.position() - eye).norm(),
        fully_visible: sim::door_fully_visible(world, robot, rig, target),
        detected: false,
        false_door: false,
        false_door_at_other_door: false,
        depth_error_m: f64::NAN,
        lateral_error_m: f64::NAN,
        angle_error_rad: f64::NAN,
        nees: f64::NAN,
        truth_in_robot: [truth.x, truth.y, truth.theta],
        doors: detection
            .doors
            .iter()
            .map(|d| DoorRecord {
                pose: [d.pose.x, d.pose.y, d.pose.theta],
                width_m: d.width_m,
                open: d.state == vision::DoorState::Open,
                edges: format!("{:?}", d.edges).to_lowercase(),
                jambs: d.jambs.map(|j| [j.position.x, j.position.y]),
            })
            .collect(),
        rejected: {
            let width = |r: &&vision::Rejected| matches!(r.reason, vision::Rejection::Width { .. });
            let (wide, other): (Vec<&vision::Rejected>, Vec<&vision::Rejected>) =
                detection.rejected.iter().partition(width);
            other
                .iter()
                .chain(&wide)
                .take(8)
                .map(|r| r.to_string())
                .collect()
        },
    };
    if let Some(door) = &detection.door {
        if (door.pose.position() - truth.position()).norm() <= MATCH_RADIUS_M {
            let (depth, lateral, angle) = errors(&truth, &door.pose, eye);
            record.detected = true;
            record.depth_error_m = depth;
            record.lateral_error_m = lateral;
            record.angle_error_rad = angle;
            record.nees = nees(&truth, &door.pose, &door.covariance);
        } else {
            record.false_door = true;
            record.false_door_at_other_door = at_other_door(world, robot, &door.pose);
        }
    }
    Ok(record)
}

/// Whether `reported` (a door pose in the frame of the robot at `robot`) is a door of `world`
/// other than the target: within `MATCH_RADIUS_M` of its centre.
pub fn at_other_door(world: &World, robot: Pose2, reported: &Pose2) -> bool {
    let target = world.target_door_index();
    world.doors().iter().enumerate().any(|(i, d)| {
        i != target
            && (robot.relative(&d.pose).position() - reported.position()).norm() <= MATCH_RADIUS_M
    })
}

/// Writes binary PGM (`P5`), which every image tool reads; the `image` crate's default PNM
/// output is PAM (`P7`), which many do not.
fn save_triplet(dir: &Path, index: usize, images: [&[u8]; 3], rig: &Rig) -> Result<()> {
    use image::ImageEncoder as _;
    use image::codecs::pnm::{PnmEncoder, PnmSubtype, SampleEncoding};
    for (c, (image, cam)) in images.iter().zip(&rig.cameras).enumerate() {
        let k = &cam.intrinsics;
        let path = dir.join(format!("{index:06}_{c}.pgm"));
        let write = || -> Result<()> {
            let mut file = std::io::BufWriter::new(std::fs::File::create(&path)?);
            PnmEncoder::new(&mut file)
                .with_subtype(PnmSubtype::Graymap(SampleEncoding::Binary))
                .write_image(image, k.width, k.height, image::ExtendedColorType::L8)?;
            file.flush()?;
            Ok(())
        };
        write().with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Evaluates views `0..poses` of `world` on two threads; records in pose order.
pub fn evaluate(
    world: &World,
    rig: &Rig,
    cfg: &vision::VisionConfig,
    seed: u64,
    poses: usize,
    save: Option<&Path>,
) -> Result<Vec<ViewRecord>> {
    let make = || -> Result<Worker> {
        let renderer = sim::Renderer::new(world, rig, world.render_config())
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let detector = vision::DoorDetector::new(rig, cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
        let k = &rig.cameras[0].intrinsics;
        Ok(Worker {
            renderer,
            detector,
            images: vec![0; 3 * (k.width * k.height) as usize],
        })
    };
    let run = |parity: usize| -> Result<Vec<ViewRecord>> {
        let mut w = make()?;
        (0..poses)
            .filter(|i| i % 2 == parity)
            .map(|i| evaluate_view(&mut w, world, rig, seed, i, save))
            .collect()
    };
    let (even, odd) = std::thread::scope(|s| {
        let odd = s.spawn(|| run(1));
        (run(0), odd.join())
    });
    let odd = odd.map_err(|_| anyhow::anyhow!("a vision-eval worker panicked"))?;
    let mut all: Vec<ViewRecord> = even?.into_iter().chain(odd?).collect();
    all.sort_by_key(|r| r.pose);
    Ok(all)
}

fn pct(n: usize, of: usize) -> String {
    if of == 0 {
        "-".into()
    } else {
        format!("{:.1} %", 100.0 * n as f64 / of as f64)
    }
}

fn cm(m: f64) -> String {
    if m.is_nan() {
        "-".into()
    } else {
        format!("{:.1}", m * 100.0)
    }
}

/// The report table: one row per distance band, one within 5 m, one for all views.
pub fn table(records: &[ViewRecord]) -> String {
    let mut out = String::from(
        "| distance | views | fully visible | detected (visible) | false doors | depth err median / p90 (cm) | lateral err median / p90 (cm) | mean NEES |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    let mut rows: Vec<(String, BandSummary)> = BANDS
        .iter()
        .map(|&(lo, hi)| {
            (
                format!("{lo:.1}-{hi:.1} m"),
                summarize(
                    records
                        .iter()
                        .filter(|r| r.distance_m >= lo && r.distance_m < hi),
                ),
            )
        })
        .collect();
    rows.push(("within 5 m".into(), summarize_near(records)));
    rows.push(("all".into(), summarize(records)));
    for (name, s) in rows {
        out.push_str(&format!(
            "| {name} | {} | {} / {} | {} / {} | {} |\n",
            counts(&s),
            cm(s.median_depth_error_m),
            cm(s.p90_depth_error_m),
            cm(s.median_lateral_error_m),
            cm(s.p90_lateral_error_m),
            two(s.mean_nees),
        ));
    }
    out
}

/// The views, fully visible views, detection rate and false-door rate cells of a row (with
/// how many of the false doors are other doors of the world).
fn counts(s: &BandSummary) -> String {
    let false_doors = if s.false_doors > 0 {
        format!(
            "{} ({} at other doors)",
            pct(s.false_doors, s.views),
            s.false_at_other_doors
        )
    } else {
        pct(s.false_doors, s.views)
    };
    format!(
        "{} | {} | {} | {false_doors}",
        s.views,
        s.fully_visible,
        pct(s.detected_visible, s.fully_visible),
    )
}

fn two(x: f64) -> String {
    if x.is_nan() {
        "-".into()
    } else {
        format!("{x:.2}")
    }
}

/// The header of the several-worlds report.
const WORLDS_HEADER: &str = "| world | views | fully visible | detected (visible) | false doors | depth / lateral err median within 5 m (cm) | mean NEES | median NEES |\n\
     |---|---|---|---|---|---|---|---|\n";

/// One row of the several-worlds report: `name`'s views, the errors within 5 m.
pub fn world_row(name: &str, records: &[ViewRecord]) -> String {
    let s = summarize(records);
    let near = summarize_near(records);
    format!(
        "| {name} | {} | {} / {} | {} | {} |\n",
        counts(&s),
        cm(near.median_depth_error_m),
        cm(near.median_lateral_error_m),
        two(s.mean_nees),
        two(s.median_nees),
    )
}

/// How many of `worlds` (each one's records) meet each target.
pub fn targets_line(worlds: &[Vec<ViewRecord>]) -> String {
    let sums: Vec<BandSummary> = worlds.iter().map(summarize).collect();
    let near: Vec<BandSummary> = worlds.iter().map(|w| summarize_near(w)).collect();
    let count = |ok: &dyn Fn(&BandSummary) -> bool| sums.iter().filter(|s| ok(s)).count();
    // A world without the evidence (no fully visible view, nothing detected within 5 m: NaN)
    // does not meet the target.
    let detection = count(&|s| {
        s.fully_visible > 0
            && s.detected_visible as f64 >= TARGET_DETECTION * s.fully_visible as f64
    });
    let errors = near
        .iter()
        .filter(|s| {
            s.median_depth_error_m <= TARGET_DEPTH_M && s.median_lateral_error_m <= TARGET_LATERAL_M
        })
        .count();
    let false_doors = count(&|s| s.false_doors as f64 <= TARGET_FALSE_DOORS * s.views as f64);
    let nees = count(&|s| (TARGET_MEAN_NEES.0..=TARGET_MEAN_NEES.1).contains(&s.mean_nees));
    let n = sums.len();
    format!(
        "worlds meeting the targets: detection >= {:.0} % on {detection} of {n}, median errors within 5 m <= {:.0} cm depth and {:.0} cm lateral on {errors} of {n}, false doors <= {:.0} % on {false_doors} of {n}, mean NEES {}-{} on {nees} of {n}\n",
        100.0 * TARGET_DETECTION,
        100.0 * TARGET_DEPTH_M,
        100.0 * TARGET_LATERAL_M,
        100.0 * TARGET_FALSE_DOORS,
        TARGET_MEAN_NEES.0,
        TARGET_MEAN_NEES.1,
    )
}

pub fn run(args: &VisionEvalArgs) -> Result<()> {
    if args.poses == 0 {
        bail!("--poses must be at least 1");
    }
    let files = crate::experiment::world_files(&args.world)?;
    let rig = runtime::config::load_rig(args.cameras.as_deref())?;
    let cfg = load_vision_config(args.vision_config.as_deref())?;
    let mut json = match &args.json {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    let several = files.len() > 1;
    if several {
        println!(
            "vision-eval: {} views of each of {} worlds (seed {})\n",
            args.poses,
            files.len(),
            args.seed
        );
        print!("{WORLDS_HEADER}");
    }
    let mut worlds = Vec::with_capacity(files.len());
    for file in &files {
        let world = World::load(file).map_err(|e| anyhow::anyhow!("{e}"))?;
        let save = match &args.save {
            Some(dir) if several => Some(dir.join(world.name())),
            other => other.clone(),
        };
        if let Some(dir) = &save {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let records = evaluate(&world, &rig, &cfg, args.seed, args.poses, save.as_deref())?;
        if let Some(f) = &mut json {
            for r in &records {
                serde_json::to_writer(&mut *f, r)?;
                writeln!(f)?;
            }
        }
        if several {
            print!("{}", world_row(world.name(), &records));
            std::io::stdout().flush()?;
        } else {
            println!(
                "vision-eval: {} views of {} (seed {})\n",
                records.len(),
                world.name(),
                args.seed
            );
            print!("{}", table(&records));
        }
        worlds.push(records);
    }
    if let Some(f) = &mut json {
        f.flush()?;
    }
    if several {
        let pooled: Vec<ViewRecord> = worlds.iter().flatten().cloned().collect();
        print!("{}", world_row("all (pooled)", &pooled));
        print!("\n{}", targets_line(&worlds));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn depth_is_along_the_ray_and_lateral_across_it() {
        let truth = Pose2::new(4.0, 0.0, 0.0);
        let eye = Vector2::zeros();
        let (d, l, a) = errors(&truth, &Pose2::new(4.1, 0.02, 0.05), eye);
        assert!((d - 0.1).abs() < 1e-12 && (l - 0.02).abs() < 1e-12 && (a - 0.05).abs() < 1e-12);
        // Seen from the side, the same offset swaps roles.
        let truth = Pose2::new(0.0, 4.0, 0.0);
        let (d, l, _) = errors(&truth, &Pose2::new(0.0, 4.1, 0.0), eye);
        assert!((d - 0.1).abs() < 1e-12 && l.abs() < 1e-12);
    }

    fn view(detected: bool, false_door: bool, nees: f64) -> ViewRecord {
        ViewRecord {
            world: "w".into(),
            pose: 0,
            robot_in_world: [0.0; 3],
            distance_m: 3.0,
            fully_visible: true,
            detected,
            false_door,
            false_door_at_other_door: false,
            depth_error_m: if detected { 0.0 } else { f64::NAN },
            lateral_error_m: if detected { 0.0 } else { f64::NAN },
            angle_error_rad: if detected { 0.0 } else { f64::NAN },
            nees: if detected { nees } else { f64::NAN },
            truth_in_robot: [3.0, 0.0, 0.0],
            doors: Vec::new(),
            rejected: Vec::new(),
        }
    }

    #[test]
    fn a_false_door_at_the_decoy_is_another_door_and_one_beside_it_is_not() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../deploy/worlds/decoy-same-wall-0.9.toml"
        );
        let world = World::load(path).unwrap();
        let robot = Pose2::new(3.0, 2.5, 0.2);
        let decoy = world.doors().iter().find(|d| !d.target).unwrap();
        let at_decoy = robot.relative(&decoy.pose);
        assert!(at_other_door(&world, robot, &at_decoy));
        // A report 0.3 m along the wall from the decoy's centre is no door.
        let beside = robot.relative(&Pose2::new(decoy.pose.x, decoy.pose.y - 0.3, 0.0));
        assert!(!at_other_door(&world, robot, &beside));
        // The target is not "another" door.
        assert!(!at_other_door(
            &world,
            robot,
            &robot.relative(&world.target().pose)
        ));
    }

    #[test]
    fn the_targets_are_counted_per_world() {
        // 9 of 10 detected, none false, mean NEES 3: every target met.
        let mut good: Vec<ViewRecord> = (0..9).map(|_| view(true, false, 3.0)).collect();
        good.push(view(false, false, 0.0));
        // 8 of 10 detected, 8 cm off in depth, one false door (10 %), mean NEES 1.5: none met.
        let mut bad: Vec<ViewRecord> = (0..8)
            .map(|_| ViewRecord {
                depth_error_m: 0.08,
                ..view(true, false, 1.5)
            })
            .collect();
        bad.push(view(false, true, 0.0));
        bad.push(view(false, false, 0.0));
        // A world with no fully visible view has no evidence of detection.
        let unseen = vec![ViewRecord {
            fully_visible: false,
            ..view(true, false, 3.0)
        }];
        assert!(targets_line(&[unseen]).contains("detection >= 90 % on 0 of 1"));
        assert_eq!(
            targets_line(&[good, bad]),
            "worlds meeting the targets: detection >= 90 % on 1 of 2, median errors within 5 m <= 5 cm depth and 2 cm lateral on 1 of 2, false doors <= 2 % on 1 of 2, mean NEES 2-4 on 1 of 2\n"
        );
    }

    #[test]
    fn nees_of_a_one_sigma_error_per_axis_is_the_dimension() {
        let p = Matrix3::from_diagonal(&Vector3::new(0.01, 0.0004, 0.0025));
        let truth = Pose2::new(3.0, 0.5, 0.1);
        let reported = Pose2::new(3.1, 0.52, 0.15);
        assert!((nees(&truth, &reported, &p) - 3.0).abs() < 1e-9);
    }
}
