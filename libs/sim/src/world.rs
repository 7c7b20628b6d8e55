//! World files (DESIGN.md section 7): parsing, validation, and the derived obstacle geometry.

use crate::config::{BaseConfig, CameraConfig, Check, LidarConfig, OdometryConfig, RenderConfig};
use crate::error::{WorldError, WorldErrorKind};
use geometry::{Pose2, Vector2};
use serde::Deserialize;
use std::fmt;
use std::path::Path;

/// Shortest wall accepted.
pub const MIN_WALL_LENGTH: f64 = 0.01;
/// Narrowest door accepted; closer jambs count as overlapping.
pub const MIN_DOOR_WIDTH: f64 = 0.1;
/// How far a jamb may lie from its wall's line.
pub const DOOR_ON_WALL_TOLERANCE: f64 = 0.01;
/// Wall pieces shorter than this left between two door openings are dropped.
const MIN_PIECE: f64 = 1e-3;

// ---- the file as written -------------------------------------------------------------------

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldFile {
    name: String,
    robot: RobotEntry,
    #[serde(default)]
    wall: Vec<WallEntry>,
    #[serde(default)]
    door: Vec<DoorEntry>,
    #[serde(default)]
    cylinder: Vec<CylinderEntry>,
    #[serde(default, rename = "box")]
    boxes: Vec<BoxEntry>,
    #[serde(default)]
    lidar: LidarConfig,
    #[serde(default)]
    odometry: OdometryConfig,
    #[serde(default)]
    camera: CameraConfig,
    #[serde(default)]
    render: RenderConfig,
    #[serde(default)]
    mission: toml::Table,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotEntry {
    start: [f64; 3],
    radius: f64,
    wheelbase: Option<f64>,
    max_wheel_speed: Option<f64>,
    max_wheel_accel: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WallEntry {
    from: [f64; 2],
    to: [f64; 2],
    height: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DoorEntry {
    jambs: [[f64; 2]; 2],
    height: f64,
    #[serde(default = "yes")]
    open: bool,
    #[serde(default)]
    target: bool,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CylinderEntry {
    center: [f64; 2],
    radius: f64,
    height: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BoxEntry {
    min: [f64; 2],
    max: [f64; 2],
    height: f64,
}

// ---- the validated world -------------------------------------------------------------------

/// The robot as the world file places it.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSpec {
    /// True start pose in the world frame (the odometry frame's origin).
    pub start: Pose2,
    /// Radius of the robot's footprint disc.
    pub radius: f64,
}

/// A straight wall as written (before door openings are cut).
#[derive(Debug, Clone, PartialEq)]
pub struct Wall {
    pub from: Vector2<f64>,
    pub to: Vector2<f64>,
    pub height: f64,
}

/// A door: an opening cut into a wall between two jambs, closed by a leaf when `open == false`.
#[derive(Debug, Clone, PartialEq)]
pub struct Door {
    pub jambs: [Vector2<f64>; 2],
    pub height: f64,
    pub open: bool,
    pub target: bool,
    /// Index of the wall it is cut into.
    pub wall: usize,
    /// Centre of the opening, `theta` the normal of the jamb line pointing out of the room (away
    /// from the side where the robot starts).
    pub pose: Pose2,
    /// Distance between the jambs.
    pub width: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Cylinder {
    pub center: Vector2<f64>,
    pub radius: f64,
    pub height: f64,
}

/// An axis-aligned box obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxObstacle {
    pub min: Vector2<f64>,
    pub max: Vector2<f64>,
    pub height: f64,
}

/// What a derived obstacle primitive comes from, for collision reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleId {
    Wall(usize),
    DoorLeaf(usize),
    Cylinder(usize),
    Box(usize),
}

impl fmt::Display for ObstacleId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ObstacleId::Wall(i) => write!(f, "wall[{i}]"),
            ObstacleId::DoorLeaf(i) => write!(f, "the leaf of door[{i}]"),
            ObstacleId::Cylinder(i) => write!(f, "cylinder[{i}]"),
            ObstacleId::Box(i) => write!(f, "box[{i}]"),
        }
    }
}

/// A straight obstacle edge: a wall piece, a closed door leaf or a box side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub a: Vector2<f64>,
    pub b: Vector2<f64>,
    pub height: f64,
    pub source: ObstacleId,
}

/// A round obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub center: Vector2<f64>,
    pub radius: f64,
    pub height: f64,
    pub source: ObstacleId,
}

/// Everything solid, as segments and circles: walls with their door openings cut out, closed
/// door leaves, box sides and cylinders. A jamb is where a wall piece ends.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Obstacles {
    pub segments: Vec<Segment>,
    pub circles: Vec<Circle>,
    /// Boxes, to catch a disc entirely inside one.
    boxes: Vec<(Vector2<f64>, Vector2<f64>, usize)>,
}

impl Obstacles {
    /// The first obstacle the disc at `p` with radius `r` touches or overlaps, if any.
    pub fn disc_hit(&self, p: Vector2<f64>, r: f64) -> Option<ObstacleId> {
        let r2 = r * r;
        for s in &self.segments {
            if point_segment_distance_sq(p, s.a, s.b) < r2 {
                return Some(s.source);
            }
        }
        for c in &self.circles {
            let rr = r + c.radius;
            if (p - c.center).norm_squared() < rr * rr {
                return Some(c.source);
            }
        }
        for (min, max, i) in &self.boxes {
            if p.x > min.x && p.x < max.x && p.y > min.y && p.y < max.y {
                return Some(ObstacleId::Box(*i));
            }
        }
        None
    }
}

/// Squared distance from `p` to the segment `a`-`b`.
pub fn point_segment_distance_sq(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let d = b - a;
    let len2 = d.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + d * t - p).norm_squared()
}

/// A validated world: geometry, the target door, and the sensor/base parameters with the file's
/// overrides applied. Read-only, so the derived obstacle geometry always matches the entries;
/// [`World::with_start`] moves the robot's start with the same checks.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    pub(crate) name: String,
    pub(crate) origin: String,
    pub(crate) robot: RobotSpec,
    pub(crate) walls: Vec<Wall>,
    pub(crate) doors: Vec<Door>,
    pub(crate) cylinders: Vec<Cylinder>,
    pub(crate) boxes: Vec<BoxObstacle>,
    pub(crate) target_door: usize,
    target: Door,
    pub(crate) base: BaseConfig,
    pub(crate) lidar: LidarConfig,
    pub(crate) odometry: OdometryConfig,
    pub(crate) camera: CameraConfig,
    pub(crate) render: RenderConfig,
    pub(crate) mission: toml::Table,
    obstacles: Obstacles,
}

fn v2(p: [f64; 2]) -> Vector2<f64> {
    Vector2::new(p[0], p[1])
}

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

impl World {
    /// Reads and validates a world file.
    pub fn load(path: impl AsRef<Path>) -> Result<World, WorldError> {
        let path = path.as_ref();
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| WorldError::new(&origin, "file", WorldErrorKind::Read(e.to_string())))?;
        World::from_toml_str(&text, &origin)
    }

    /// Parses and validates a world from TOML text; `origin` names it in errors. Pure.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<World, WorldError> {
        let file: WorldFile = toml::from_str(text).map_err(|e| {
            let entry = match e.span().and_then(|span| text.get(..span.start)) {
                Some(before) => {
                    let line = before.matches('\n').count() + 1;
                    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
                    let column = before[line_start..].chars().count() + 1;
                    format!("line {line}, column {column}")
                }
                None => "file".to_owned(),
            };
            WorldError::new(
                origin,
                entry,
                WorldErrorKind::Parse(e.message().trim().to_owned()),
            )
        })?;
        validate(file, origin)
    }

    /// Every solid primitive, whatever its height (collisions ignore heights).
    pub fn obstacles(&self) -> &Obstacles {
        &self.obstacles
    }

    /// The `name` of the world file.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The file path or name used in error messages.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    pub fn robot(&self) -> &RobotSpec {
        &self.robot
    }

    /// The walls as written, before the door openings are cut ([`World::obstacles`] has the pieces).
    pub fn walls(&self) -> &[Wall] {
        &self.walls
    }

    pub fn doors(&self) -> &[Door] {
        &self.doors
    }

    pub fn cylinders(&self) -> &[Cylinder] {
        &self.cylinders
    }

    pub fn boxes(&self) -> &[BoxObstacle] {
        &self.boxes
    }

    /// Index into [`World::doors`] of the door the robot must pass.
    pub fn target_door_index(&self) -> usize {
        self.target_door
    }

    /// The base parameters (the optional base keys of `[robot]`).
    pub fn base(&self) -> &BaseConfig {
        &self.base
    }

    pub fn lidar(&self) -> &LidarConfig {
        &self.lidar
    }

    pub fn odometry(&self) -> &OdometryConfig {
        &self.odometry
    }

    pub fn camera(&self) -> &CameraConfig {
        &self.camera
    }

    /// The image renderer's parameters (the optional `[render]` table).
    pub fn render_config(&self) -> &RenderConfig {
        &self.render
    }

    /// The world file's `[mission]` table (empty without one): what a harness runs in this
    /// world (its expected outcome, the robot's mission settings). The simulator reads none of
    /// it; `robotctl experiment` checks it.
    pub fn mission(&self) -> &toml::Table {
        &self.mission
    }

    /// The same world with the robot starting at `start` (e.g. a randomised start for a
    /// Monte-Carlo run). Rejected like a file whose start touches an obstacle. Door normals keep
    /// the orientation the file's start gave them.
    pub fn with_start(&self, start: Pose2) -> Result<World, WorldError> {
        let check = Check::new(&self.origin, "robot");
        check.finite("start", &[start.x, start.y, start.theta])?;
        if let Some(hit) = self.obstacles.disc_hit(start.position(), self.robot.radius) {
            return Err(WorldError::new(
                &self.origin,
                "robot",
                WorldErrorKind::RobotInsideObstacle {
                    obstacle: hit.to_string(),
                    radius: self.robot.radius,
                },
            ));
        }
        let mut w = self.clone();
        w.robot.start = Pose2::new(start.x, start.y, start.theta);
        Ok(w)
    }

    /// The door the robot must pass.
    pub fn target(&self) -> &Door {
        &self.target
    }

    /// True when the straight move of the robot centre from `a` to `b` crosses the target door's
    /// opening (between the jambs) from the room side to the outside.
    pub fn crossed_door_line(&self, a: Vector2<f64>, b: Vector2<f64>) -> bool {
        let door = self.target();
        let n = Vector2::new(door.pose.theta.cos(), door.pose.theta.sin());
        let c = door.pose.position();
        let (da, db) = ((a - c).dot(&n), (b - c).dot(&n));
        if !(da < 0.0 && db >= 0.0) {
            return false;
        }
        let t = da / (da - db);
        let p = a + (b - a) * t;
        let along = Vector2::new(-n.y, n.x);
        (p - c).dot(&along).abs() <= door.width / 2.0
    }
}

fn validate(file: WorldFile, origin: &str) -> Result<World, WorldError> {
    let err = |entry: String, kind| WorldError::new(origin, entry, kind);

    // Numbers first, so geometry checks only see finite values.
    let r = &file.robot;
    let robot_check = Check::new(origin, "robot");
    robot_check.finite("start", &r.start)?;
    robot_check.positive("radius", r.radius)?;
    let defaults = BaseConfig::default();
    let base = BaseConfig {
        wheelbase: r.wheelbase.unwrap_or(defaults.wheelbase),
        max_wheel_speed: r.max_wheel_speed.unwrap_or(defaults.max_wheel_speed),
        max_wheel_accel: r.max_wheel_accel.unwrap_or(defaults.max_wheel_accel),
    };
    base.validate(origin)?;
    file.lidar.validate(origin)?;
    file.odometry.validate(origin)?;
    file.camera.validate(origin)?;
    file.render.validate(origin)?;

    let mut walls = Vec::with_capacity(file.wall.len());
    for (i, w) in file.wall.iter().enumerate() {
        let entry = format!("wall[{i}]");
        let c = Check::new(origin, &entry);
        c.finite("from", &w.from)?;
        c.finite("to", &w.to)?;
        c.positive("height", w.height)?;
        let (from, to) = (v2(w.from), v2(w.to));
        let length = (to - from).norm();
        if length < MIN_WALL_LENGTH {
            return Err(err(
                entry,
                WorldErrorKind::DegenerateWall {
                    length,
                    min: MIN_WALL_LENGTH,
                },
            ));
        }
        walls.push(Wall {
            from,
            to,
            height: w.height,
        });
    }

    let mut cylinders = Vec::with_capacity(file.cylinder.len());
    for (i, cy) in file.cylinder.iter().enumerate() {
        let entry = format!("cylinder[{i}]");
        let c = Check::new(origin, &entry);
        c.finite("center", &cy.center)?;
        c.positive("radius", cy.radius)?;
        c.positive("height", cy.height)?;
        cylinders.push(Cylinder {
            center: v2(cy.center),
            radius: cy.radius,
            height: cy.height,
        });
    }

    let mut boxes = Vec::with_capacity(file.boxes.len());
    for (i, b) in file.boxes.iter().enumerate() {
        let entry = format!("box[{i}]");
        let c = Check::new(origin, &entry);
        c.finite("min", &b.min)?;
        c.finite("max", &b.max)?;
        c.positive("height", b.height)?;
        if !(b.min[0] < b.max[0] && b.min[1] < b.max[1]) {
            return Err(err(entry, WorldErrorKind::EmptyBox));
        }
        boxes.push(BoxObstacle {
            min: v2(b.min),
            max: v2(b.max),
            height: b.height,
        });
    }

    let start = Pose2::new(r.start[0], r.start[1], r.start[2].to_radians());

    // Doors: on a wall, wide enough, exactly one target.
    let mut doors: Vec<Door> = Vec::with_capacity(file.door.len());
    // Per door: its wall and the opening as wall parameters (s0 < s1), in metres along the wall.
    let mut openings: Vec<(usize, f64, f64)> = Vec::with_capacity(file.door.len());
    let mut target: Option<usize> = None;
    for (i, d) in file.door.iter().enumerate() {
        let entry = format!("door[{i}]");
        let c = Check::new(origin, &entry);
        c.finite(
            "jambs",
            &[d.jambs[0][0], d.jambs[0][1], d.jambs[1][0], d.jambs[1][1]],
        )?;
        c.positive("height", d.height)?;
        let (j0, j1) = (v2(d.jambs[0]), v2(d.jambs[1]));
        let width = (j1 - j0).norm();
        if width < MIN_DOOR_WIDTH {
            return Err(err(
                entry,
                WorldErrorKind::OverlappingJambs {
                    width,
                    min: MIN_DOOR_WIDTH,
                },
            ));
        }
        let on_wall = walls.iter().enumerate().find_map(|(k, w)| {
            let dir = w.to - w.from;
            let len = dir.norm();
            let u = dir / len;
            let s = |p: Vector2<f64>| (p - w.from).dot(&u);
            let off = |p: Vector2<f64>| cross(u, p - w.from).abs();
            let tol = DOOR_ON_WALL_TOLERANCE;
            let inside = |p| s(p) >= -tol && s(p) <= len + tol && off(p) <= tol;
            (inside(j0) && inside(j1)).then(|| (k, s(j0).min(s(j1)), s(j0).max(s(j1))))
        });
        let Some((wall, s0, s1)) = on_wall else {
            return Err(err(
                entry,
                WorldErrorKind::DoorNotOnWall {
                    tolerance: DOOR_ON_WALL_TOLERANCE,
                },
            ));
        };
        if let Some(k) = openings
            .iter()
            .position(|&(w, a, b)| w == wall && s0 < b && a < s1)
        {
            return Err(err(
                entry,
                WorldErrorKind::OverlappingDoors {
                    other: format!("door[{k}]"),
                    wall,
                },
            ));
        }
        openings.push((wall, s0, s1));
        if d.target {
            if let Some(first) = target {
                return Err(err(
                    entry,
                    WorldErrorKind::SeveralTargetDoors {
                        first: format!("door[{first}]"),
                    },
                ));
            }
            target = Some(i);
        }
        let centre = (j0 + j1) / 2.0;
        let along = (j1 - j0) / width;
        let mut normal = Vector2::new(-along.y, along.x);
        if (start.position() - centre).dot(&normal) > 0.0 {
            normal = -normal;
        }
        doors.push(Door {
            jambs: [j0, j1],
            height: d.height,
            open: d.open,
            target: d.target,
            wall,
            pose: Pose2::new(centre.x, centre.y, normal.y.atan2(normal.x)),
            width,
        });
    }
    let Some(target_door) = target else {
        return Err(err("door".to_owned(), WorldErrorKind::NoTargetDoor));
    };

    let Some(target_door_entry) = doors.get(target_door).cloned() else {
        return Err(err("door".to_owned(), WorldErrorKind::NoTargetDoor));
    };
    let obstacles = build_obstacles(&walls, &doors, &openings, &cylinders, &boxes);
    if let Some(hit) = obstacles.disc_hit(start.position(), r.radius) {
        return Err(err(
            "robot".to_owned(),
            WorldErrorKind::RobotInsideObstacle {
                obstacle: hit.to_string(),
                radius: r.radius,
            },
        ));
    }

    Ok(World {
        name: file.name,
        origin: origin.to_owned(),
        robot: RobotSpec {
            start,
            radius: r.radius,
        },
        walls,
        doors,
        cylinders,
        boxes,
        target_door,
        target: target_door_entry,
        base,
        lidar: file.lidar,
        odometry: file.odometry,
        camera: file.camera,
        render: file.render,
        mission: file.mission,
        obstacles,
    })
}

fn build_obstacles(
    walls: &[Wall],
    doors: &[Door],
    openings: &[(usize, f64, f64)],
    cylinders: &[Cylinder],
    boxes: &[BoxObstacle],
) -> Obstacles {
    let mut segments = Vec::new();
    for (k, w) in walls.iter().enumerate() {
        let dir = w.to - w.from;
        let len = dir.norm();
        let u = dir / len;
        let mut cuts: Vec<(f64, f64)> = openings
            .iter()
            .filter(|o| o.0 == k)
            .map(|o| (o.1, o.2))
            .collect();
        cuts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut s = 0.0;
        let mut push = |a: f64, b: f64| {
            let (a, b) = (a.max(0.0), b.min(len));
            if b - a > MIN_PIECE {
                segments.push(Segment {
                    a: w.from + u * a,
                    b: w.from + u * b,
                    height: w.height,
                    source: ObstacleId::Wall(k),
                });
            }
        };
        for (a, b) in cuts {
            push(s, a);
            s = b;
        }
        push(s, len);
    }
    for (i, d) in doors.iter().enumerate() {
        if !d.open {
            segments.push(Segment {
                a: d.jambs[0],
                b: d.jambs[1],
                height: d.height,
                source: ObstacleId::DoorLeaf(i),
            });
        }
    }
    for (i, b) in boxes.iter().enumerate() {
        let c = [
            b.min,
            Vector2::new(b.max.x, b.min.y),
            b.max,
            Vector2::new(b.min.x, b.max.y),
        ];
        for e in 0..4 {
            segments.push(Segment {
                a: c[e],
                b: c[(e + 1) % 4],
                height: b.height,
                source: ObstacleId::Box(i),
            });
        }
    }
    let circles = cylinders
        .iter()
        .enumerate()
        .map(|(i, c)| Circle {
            center: c.center,
            radius: c.radius,
            height: c.height,
            source: ObstacleId::Cylinder(i),
        })
        .collect();
    Obstacles {
        segments,
        circles,
        boxes: boxes
            .iter()
            .enumerate()
            .map(|(i, b)| (b.min, b.max, i))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4 x 3 m room with a 0.9 m target door in the right wall.
    const ROOM: &str = r#"
name = "box-room"
[robot]
start = [1.0, 1.5, 0.0]
radius = 0.3
[[wall]]
from = [0.0, 0.0]
to = [4.0, 0.0]
height = 2.5
[[wall]]
from = [4.0, 0.0]
to = [4.0, 3.0]
height = 2.5
[[wall]]
from = [4.0, 3.0]
to = [0.0, 3.0]
height = 2.5
[[wall]]
from = [0.0, 3.0]
to = [0.0, 0.0]
height = 2.5
"#;

    const DOOR: &str = r#"
[[door]]
jambs = [[4.0, 1.05], [4.0, 1.95]]
height = 2.0
target = true
"#;

    fn load(extra: &str) -> Result<World, WorldError> {
        World::from_toml_str(&format!("{ROOM}{DOOR}{extra}"), "test.toml")
    }

    fn kind_of(r: Result<World, WorldError>) -> (String, WorldErrorKind) {
        match r {
            Ok(_) => panic!("accepted a bad world"),
            Err(e) => {
                assert_eq!(e.origin, "test.toml");
                (e.entry, e.kind)
            }
        }
    }

    #[test]
    fn a_good_room_loads_and_cuts_the_door() {
        let w = load("").unwrap();
        assert_eq!(w.doors.len(), 1);
        assert_eq!(w.target().wall, 1);
        // The right wall is split in two pieces ending at the jambs.
        let right: Vec<_> = w
            .obstacles()
            .segments
            .iter()
            .filter(|s| s.source == ObstacleId::Wall(1))
            .collect();
        assert_eq!(right.len(), 2);
        assert!((right[0].b - Vector2::new(4.0, 1.05)).norm() < 1e-12);
        assert!((right[1].a - Vector2::new(4.0, 1.95)).norm() < 1e-12);
        // The normal points out of the room (+x), the centre is between the jambs.
        let p = w.target().pose;
        assert!((p.x - 4.0).abs() < 1e-12 && (p.y - 1.5).abs() < 1e-12 && p.theta.abs() < 1e-12);
        assert!((w.target().width - 0.9).abs() < 1e-12);
        assert_eq!(w.lidar, LidarConfig::default());
    }

    #[test]
    fn a_closed_door_is_a_leaf() {
        let text = format!(
            "{ROOM}{}",
            DOOR.replace("target = true", "target = true\nopen = false")
        );
        let w = World::from_toml_str(&text, "test.toml").unwrap();
        assert!(
            w.obstacles()
                .segments
                .iter()
                .any(|s| s.source == ObstacleId::DoorLeaf(0))
        );
    }

    #[test]
    fn syntax_errors_give_the_line() {
        let (entry, kind) = kind_of(World::from_toml_str("name = \"x\"\n[robot\n", "test.toml"));
        assert!(entry.starts_with("line 2"), "{entry}");
        assert!(matches!(kind, WorldErrorKind::Parse(_)));
    }

    #[test]
    fn unknown_keys_are_rejected() {
        let (_, kind) = kind_of(load(
            "[[cylinder]]\ncenter = [2.0, 2.0]\nradius = 0.1\nheight = 1.0\ncolour = 3\n",
        ));
        match kind {
            WorldErrorKind::Parse(m) => assert!(m.contains("colour"), "{m}"),
            k => panic!("{k:?}"),
        }
        let (_, kind) = kind_of(load("[lidar]\nbeam_count = 3\n"));
        assert!(matches!(kind, WorldErrorKind::Parse(_)));
    }

    #[test]
    fn missing_fields_are_rejected() {
        let (_, kind) = kind_of(load("[[cylinder]]\ncenter = [2.0, 2.0]\nheight = 1.0\n"));
        match kind {
            WorldErrorKind::Parse(m) => assert!(m.contains("radius"), "{m}"),
            k => panic!("{k:?}"),
        }
    }

    #[test]
    fn overlapping_jambs() {
        let (entry, kind) = kind_of(load(
            "[[door]]\njambs = [[2.0, 0.0], [2.0, 0.0]]\nheight = 2.0\n",
        ));
        assert_eq!(entry, "door[1]");
        assert!(matches!(kind, WorldErrorKind::OverlappingJambs { .. }));
    }

    #[test]
    fn overlapping_doors_on_one_wall() {
        let (entry, kind) = kind_of(load(
            "[[door]]\njambs = [[4.0, 1.5], [4.0, 2.5]]\nheight = 2.0\n",
        ));
        assert_eq!(entry, "door[1]");
        assert_eq!(
            kind,
            WorldErrorKind::OverlappingDoors {
                other: "door[0]".into(),
                wall: 1
            }
        );
    }

    #[test]
    fn door_not_on_a_wall() {
        let (entry, kind) = kind_of(load(
            "[[door]]\njambs = [[2.0, 1.0], [2.0, 1.9]]\nheight = 2.0\n",
        ));
        assert_eq!(entry, "door[1]");
        assert!(matches!(kind, WorldErrorKind::DoorNotOnWall { .. }));
        // On the wall's line but beyond its end.
        let (_, kind) = kind_of(load(
            "[[door]]\njambs = [[4.5, 0.0], [5.5, 0.0]]\nheight = 2.0\n",
        ));
        assert!(matches!(kind, WorldErrorKind::DoorNotOnWall { .. }));
    }

    #[test]
    fn no_target_door() {
        let (entry, kind) = kind_of(World::from_toml_str(
            &format!("{ROOM}{}", DOOR.replace("target = true", "")),
            "test.toml",
        ));
        assert_eq!(entry, "door");
        assert_eq!(kind, WorldErrorKind::NoTargetDoor);
        let (_, kind) = kind_of(World::from_toml_str(ROOM, "test.toml"));
        assert_eq!(kind, WorldErrorKind::NoTargetDoor);
    }

    #[test]
    fn more_than_one_target_door() {
        let (entry, kind) = kind_of(load(
            "[[door]]\njambs = [[1.0, 3.0], [2.0, 3.0]]\nheight = 2.0\ntarget = true\n",
        ));
        assert_eq!(entry, "door[1]");
        assert_eq!(
            kind,
            WorldErrorKind::SeveralTargetDoors {
                first: "door[0]".into()
            }
        );
    }

    #[test]
    fn robot_inside_an_obstacle_or_wall() {
        let (entry, kind) = kind_of(load(
            "[[cylinder]]\ncenter = [1.2, 1.5]\nradius = 0.2\nheight = 1.0\n",
        ));
        assert_eq!(entry, "robot");
        assert!(
            matches!(&kind, WorldErrorKind::RobotInsideObstacle { obstacle, .. } if obstacle == "cylinder[0]"),
            "{kind:?}"
        );
        let (_, kind) = kind_of(load(
            "[[box]]\nmin = [0.5, 1.0]\nmax = [1.5, 2.0]\nheight = 0.5\n",
        ));
        assert!(
            matches!(&kind, WorldErrorKind::RobotInsideObstacle { obstacle, .. } if obstacle == "box[0]")
        );
        let text =
            format!("{ROOM}{DOOR}").replace("start = [1.0, 1.5, 0.0]", "start = [0.2, 1.5, 0.0]");
        let (_, kind) = kind_of(World::from_toml_str(&text, "test.toml"));
        assert!(
            matches!(&kind, WorldErrorKind::RobotInsideObstacle { obstacle, .. } if obstacle == "wall[3]")
        );
    }

    #[test]
    fn degenerate_wall() {
        let (entry, kind) = kind_of(load(
            "[[wall]]\nfrom = [1.0, 1.0]\nto = [1.0, 1.0]\nheight = 2.0\n",
        ));
        assert_eq!(entry, "wall[4]");
        assert!(matches!(kind, WorldErrorKind::DegenerateWall { .. }));
    }

    #[test]
    fn negative_sizes() {
        let (entry, kind) = kind_of(load(
            "[[cylinder]]\ncenter = [2.0, 2.0]\nradius = -0.1\nheight = 1.0\n",
        ));
        assert_eq!(entry, "cylinder[0]");
        assert_eq!(
            kind,
            WorldErrorKind::NotPositive {
                field: "radius",
                value: -0.1
            }
        );
        let (entry, kind) = kind_of(load(
            "[[wall]]\nfrom = [1.0, 1.0]\nto = [2.0, 1.0]\nheight = -2.0\n",
        ));
        assert_eq!(entry, "wall[4]");
        assert!(matches!(
            kind,
            WorldErrorKind::NotPositive {
                field: "height",
                ..
            }
        ));
        let text = format!("{ROOM}{DOOR}").replace("radius = 0.3", "radius = 0.0");
        let (entry, _) = kind_of(World::from_toml_str(&text, "test.toml"));
        assert_eq!(entry, "robot");
        let (entry, kind) = kind_of(load(
            "[[box]]\nmin = [2.0, 2.0]\nmax = [1.5, 2.5]\nheight = 1.0\n",
        ));
        assert_eq!(entry, "box[0]");
        assert_eq!(kind, WorldErrorKind::EmptyBox);
    }

    #[test]
    fn nan_and_infinities() {
        let (entry, kind) = kind_of(load(
            "[[cylinder]]\ncenter = [nan, 2.0]\nradius = 0.1\nheight = 1.0\n",
        ));
        assert_eq!(entry, "cylinder[0]");
        assert_eq!(kind, WorldErrorKind::NotFinite { field: "center" });
        let text =
            format!("{ROOM}{DOOR}").replace("start = [1.0, 1.5, 0.0]", "start = [1.0, 1.5, inf]");
        let (entry, kind) = kind_of(World::from_toml_str(&text, "test.toml"));
        assert_eq!(entry, "robot");
        assert_eq!(kind, WorldErrorKind::NotFinite { field: "start" });
    }

    #[test]
    fn sensor_overrides_are_applied_and_checked() {
        let w = load("[lidar]\nheight = 0.5\nbeams = 541\n[odometry]\ned = 1.01\n").unwrap();
        assert_eq!(w.lidar.beams, 541);
        assert!((w.lidar.height - 0.5).abs() < 1e-12);
        assert!((w.lidar.step_deg() - 0.25).abs() < 1e-12);
        assert!((w.odometry.ed - 1.01).abs() < 1e-12);
        let (entry, kind) = kind_of(load("[lidar]\nspurious_rate = 1.5\n"));
        assert_eq!(entry, "lidar");
        assert!(matches!(
            kind,
            WorldErrorKind::OutOfRange {
                field: "spurious_rate",
                ..
            }
        ));
        let (entry, kind) = kind_of(load("[lidar]\nmax_range = 0.8\n"));
        assert_eq!(entry, "lidar");
        assert!(matches!(
            kind,
            WorldErrorKind::OutOfRange {
                field: "spurious_max_range",
                ..
            }
        ));
        let (entry, _) = kind_of(load("[camera]\ndepth_sigma = -0.1\n"));
        assert_eq!(entry, "camera");
        let (entry, _) = kind_of(load("[lidar]\nmax_range = nan\n"));
        assert_eq!(entry, "lidar");
    }

    #[test]
    fn the_lidar_step_comes_from_steps_per_rev_and_the_first_beam_lies_on_a_step() {
        // One fact, one key: the step is 360 / steps_per_rev, so it cannot disagree with the
        // ARES the simulated sensor reports.
        let (_, kind) = kind_of(load("[lidar]\nbeams = 541\nstep_deg = 0.5\n"));
        match kind {
            WorldErrorKind::Parse(m) => assert!(m.contains("step_deg"), "{m}"),
            k => panic!("{k:?}"),
        }
        let w = load("[lidar]\nbeams = 541\nsteps_per_rev = 720\n").unwrap();
        assert!((w.lidar.step_deg() - 0.5).abs() < 1e-12);
        assert_eq!(w.lidar.front_beam(), 270);
        // -135.1 is not a whole number of 0.25 degree steps; +10 would put the front step
        // before beam 0; -360 is a whole revolution.
        for first in ["-135.1", "10.0", "-360.0"] {
            let (entry, kind) = kind_of(load(&format!("[lidar]\nfirst_angle_deg = {first}\n")));
            assert_eq!(entry, "lidar");
            assert!(
                matches!(
                    kind,
                    WorldErrorKind::OutOfRange {
                        field: "first_angle_deg",
                        ..
                    }
                ),
                "{first}: {kind:?}"
            );
        }
        let w = load("[lidar]\nfirst_angle_deg = -90.0\nbeams = 721\n").unwrap();
        assert_eq!(w.lidar.front_beam(), 360);
        let (_, kind) = kind_of(load("[lidar]\nsteps_per_rev = 0\n"));
        assert!(matches!(
            kind,
            WorldErrorKind::OutOfRange { field: "beams", .. }
        ));
    }

    #[test]
    fn errors_read_well() {
        let e = load("[[door]]\njambs = [[2.0, 1.0], [2.0, 1.9]]\nheight = 2.0\n").unwrap_err();
        let text = e.to_string();
        assert!(
            text.starts_with("test.toml: door[1]: the door is not on a wall"),
            "{text}"
        );
        let e = World::load("/nonexistent/world.toml").unwrap_err();
        assert_eq!(e.origin, "/nonexistent/world.toml");
        assert!(matches!(e.kind, WorldErrorKind::Read(_)));
    }

    #[test]
    fn the_door_line_is_crossed_outwards_only_between_the_jambs() {
        let w = load("").unwrap();
        let v = Vector2::new;
        assert!(w.crossed_door_line(v(3.9, 1.5), v(4.1, 1.6)));
        assert!(!w.crossed_door_line(v(4.1, 1.5), v(3.9, 1.5)), "inwards");
        assert!(
            !w.crossed_door_line(v(3.9, 2.2), v(4.1, 2.2)),
            "beside the opening"
        );
        assert!(
            !w.crossed_door_line(v(3.0, 1.5), v(3.5, 1.5)),
            "not reaching it"
        );
    }

    /// Every world shipped in deploy/worlds loads and validates.
    #[test]
    fn deployed_worlds_validate() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let w = World::load(&path).unwrap_or_else(|e| panic!("{e}"));
                assert!(
                    (0.8 - 1e-9..=1.0 + 1e-9).contains(&w.target().width),
                    "{}",
                    path.display()
                );
                n += 1;
            }
        }
        assert!(n >= 1);
    }

    #[test]
    fn paper_room_layout() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds/paper-room.toml");
        let w = World::load(path).unwrap();
        assert_eq!(w.name, "paper-room");
        let door = w.target();
        assert!((door.width - 0.9).abs() < 1e-9);
        assert!((door.pose.x - 9.0).abs() < 1e-9 && (door.pose.y - 2.5).abs() < 1e-9);
        assert!(door.pose.theta.abs() < 1e-9, "normal points out along +x");
        // The decoy: an open 0.8 m doorway, not the target, at right angles to the exit.
        let decoy = &w.doors[1];
        assert!(decoy.open && !decoy.target);
        assert!((decoy.width - 0.8).abs() < 1e-9);
        assert!((decoy.pose.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!(w.cylinders().len() >= 2);
    }
}
