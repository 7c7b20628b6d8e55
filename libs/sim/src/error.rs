use thiserror::Error;

/// A rejected world file or simulator configuration: where (`origin`, the file path or the name
/// passed to [`crate::World::from_toml_str`]), which entry (`door[1]`, `robot`, `lidar`, or
/// `line 7, column 3` for a syntax error) and why.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{origin}: {entry}: {kind}")]
pub struct WorldError {
    pub origin: String,
    pub entry: String,
    pub kind: WorldErrorKind,
}

/// The reason a world file is rejected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WorldErrorKind {
    #[error("cannot read the file: {0}")]
    Read(String),
    #[error("{0}")]
    Parse(String),
    #[error("`{field}` is not finite")]
    NotFinite { field: &'static str },
    #[error("`{field}` must be positive, got {value}")]
    NotPositive { field: &'static str, value: f64 },
    #[error("`{field}` = {value} is out of range: {expected}")]
    OutOfRange {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
    #[error("degenerate wall: `from` and `to` are {length} m apart (at least {min} m needed)")]
    DegenerateWall { length: f64, min: f64 },
    #[error("empty box: `min` must be below `max` on both axes")]
    EmptyBox,
    #[error("overlapping jambs: they are {width} m apart (a door is at least {min} m wide)")]
    OverlappingJambs { width: f64, min: f64 },
    #[error("its opening overlaps the opening of {other} on wall[{wall}]")]
    OverlappingDoors { other: String, wall: usize },
    #[error("the door is not on a wall (no wall passes within {tolerance} m of both jambs)")]
    DoorNotOnWall { tolerance: f64 },
    #[error("no door has `target = true` (exactly one is needed)")]
    NoTargetDoor,
    #[error("more than one target door: {first} is a target too")]
    SeveralTargetDoors { first: String },
    #[error("the robot (radius {radius} m) starts inside or touching {obstacle}")]
    RobotInsideObstacle { obstacle: String, radius: f64 },
}

impl WorldError {
    pub(crate) fn new(origin: &str, entry: impl Into<String>, kind: WorldErrorKind) -> Self {
        WorldError {
            origin: origin.to_owned(),
            entry: entry.into(),
            kind,
        }
    }
}
