//! The crate's error type: what was wrong with a world file or a parameter, and where.

use std::fmt;

/// A number for an error message: plain (`0.9`) when that is short, scientific (`1e300`,
/// `1e-200`) when plain notation would be long, so no message prints hundreds of digits.
pub(crate) fn num(v: &f64) -> String {
    let a = v.abs();
    if *v == 0.0 || !v.is_finite() || (1e-4..1e6).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The crate's `Result`, with [`Error`] as the default error.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong when loading a world, building parameters or writing a picture.
///
/// Messages start with the file (or the world's origin label) they are about, e.g.
/// `worlds/x.toml: box 3 ("Wall_7"): thickness must be > 0, got -1`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A world file is not valid TOML, or has a field of the wrong type or an unknown field.
    #[error("{path}: {message}")]
    Parse {
        /// The file (or origin label).
        path: String,
        /// The TOML parser's message, with line and column.
        message: String,
    },
    /// A world parsed but its contents are invalid.
    #[error("{path}: {problem}")]
    InvalidWorld {
        /// The file (or origin label).
        path: String,
        /// What was wrong.
        problem: WorldProblem,
    },
    /// A simulation parameter is invalid.
    #[error("invalid parameter: {0}")]
    InvalidParam(#[from] ParamProblem),
    /// World generation failed: bad parameters, or no valid world within the retry budget.
    #[error(transparent)]
    Generate(#[from] GenProblem),
}

impl Error {
    /// The world problem, if this is an [`Error::InvalidWorld`].
    #[must_use]
    pub fn world_problem(&self) -> Option<&WorldProblem> {
        match self {
            Self::InvalidWorld { problem, .. } => Some(problem),
            _ => None,
        }
    }
}

/// The kind of a world item, as the world file spells its table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ObstacleKind {
    /// A `[[box]]`.
    Box,
    /// A `[[segment]]`.
    Segment,
    /// A `[[circle]]`.
    Circle,
    /// A `[[polygon]]`.
    Polygon,
}

impl ObstacleKind {
    /// The table name in the world file.
    #[must_use]
    pub fn table(self) -> &'static str {
        match self {
            Self::Box => "box",
            Self::Segment => "segment",
            Self::Circle => "circle",
            Self::Polygon => "polygon",
        }
    }
}

/// Which obstacle of a world file: its table, its 1-based position among the tables of that
/// kind, and its optional name. Displays as `box 3 ("Wall_7")`.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ObstacleId {
    /// The table kind.
    pub kind: ObstacleKind,
    /// 1-based position among the obstacles of the same kind, in file order.
    pub index: usize,
    /// The obstacle's `name`, if it has one.
    pub name: Option<String>,
}

impl fmt::Display for ObstacleId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.kind.table(), self.index)?;
        if let Some(name) = &self.name {
            write!(f, " ({name:?})")?;
        }
        Ok(())
    }
}

/// The part of a world file a problem is in.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Item {
    /// The `[spawn]` table.
    Spawn,
    /// The `[spawn_region]` table.
    SpawnRegion,
    /// One obstacle.
    Obstacle(ObstacleId),
}

impl fmt::Display for Item {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Spawn => f.write_str("spawn"),
            Self::SpawnRegion => f.write_str("spawn_region"),
            Self::Obstacle(id) => id.fmt(f),
        }
    }
}

/// What is wrong with a world.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WorldProblem {
    /// A number is NaN or infinite.
    #[error("{item}: {field} must be finite, got {}", num(.value))]
    NonFinite {
        /// Where.
        item: Item,
        /// The field name as in the file.
        field: &'static str,
        /// The value read.
        value: f64,
    },
    /// A size (length, thickness, radius) is positive but below [`crate::world::MIN_SIZE`], which the
    /// simulator's f32 geometry does not represent faithfully.
    #[error("{item}: {field} must be at least {} m (smaller sizes vanish in the simulator's f32 geometry), got {}", num(.min), num(.value))]
    TooSmall {
        /// Where.
        item: Item,
        /// The field name.
        field: &'static str,
        /// The value read or computed.
        value: f64,
        /// The smallest size accepted.
        min: f64,
    },
    /// A size (length, thickness, radius) is zero or negative.
    #[error("{item}: {field} must be > 0, got {}", num(.value))]
    NonPositive {
        /// Where.
        item: Item,
        /// The field name (for a segment, `length` is the distance between its end points).
        field: &'static str,
        /// The value read or computed.
        value: f64,
    },
    /// A coordinate, size or angle is beyond what the simulator represents faithfully:
    /// parry2d computes in `f32`, so coordinates and sizes are limited to
    /// [`MAX_COORDINATE`](crate::world::MAX_COORDINATE) metres (where `f32` still resolves 1 mm)
    /// and angles to [`MAX_ANGLE`](crate::world::MAX_ANGLE) radians.
    #[error(
        "{item}: {field} must be within -{} and {} {unit} (the simulator computes in f32), got {}",
        num(.limit), num(.limit), num(.value)
    )]
    OutOfRange {
        /// Where.
        item: Item,
        /// The field name as in the file.
        field: &'static str,
        /// The value read.
        value: f64,
        /// The largest magnitude allowed.
        limit: f64,
        /// `m` or `rad`.
        unit: &'static str,
    },
    /// A polygon has more points than [`MAX_POLYGON_POINTS`](crate::world::MAX_POLYGON_POINTS), or is
    /// not convex and has more than
    /// [`MAX_NONCONVEX_POLYGON_POINTS`](crate::world::MAX_NONCONVEX_POLYGON_POINTS).
    #[error(
        "{item}: a {}polygon may have at most {max} points, got {count}",
        if *.convex { "" } else { "non-convex " }
    )]
    TooManyPoints {
        /// Where.
        item: Item,
        /// Points (in the file; for a non-convex polygon, after cleaning).
        count: usize,
        /// The limit.
        max: usize,
        /// Whether the limit is the one for any polygon (`true`) or for non-convex ones.
        convex: bool,
    },
    /// The world has no obstacle at all.
    #[error("the world has no obstacle (add a [[box]], [[segment]], [[circle]] or [[polygon]])")]
    NoObstacles,
    /// A polygon has fewer than 3 distinct points.
    #[error("{item}: a polygon needs at least 3 distinct points, got {count}")]
    TooFewPoints {
        /// Where.
        item: Item,
        /// Distinct points found.
        count: usize,
    },
    /// A polygon's outline crosses itself, or it has no area.
    #[error("{item}: the outline must be a simple polygon (edges {first} and {second} cross)")]
    SelfIntersecting {
        /// Where.
        item: Item,
        /// 1-based index of one crossing edge (edge k joins point k to point k+1).
        first: usize,
        /// 1-based index of the other.
        second: usize,
    },
    /// A polygon has zero area (all points on a line).
    #[error("{item}: the polygon has zero area")]
    ZeroArea {
        /// Where.
        item: Item,
    },
    /// The spawn pose is inside an obstacle or closer to one than the crash distance.
    #[error(
        "spawn pose ({}, {}) is {clearance:.4} m from {nearest}, which is less than the crash distance {} m",
        num(.x), num(.y), num(.crash_distance)
    )]
    SpawnTooClose {
        /// Spawn x.
        x: f64,
        /// Spawn y.
        y: f64,
        /// Distance to the nearest obstacle surface (0 inside it).
        clearance: f64,
        /// The crash distance it was checked against.
        crash_distance: f64,
        /// The obstacle that is too close.
        nearest: ObstacleId,
    },
    /// No ray of a full scan from the spawn pose ([`crate::env::SPAWN_SCAN_RAYS`] directions,
    /// out to the lidar's range) meets an obstacle: the robot would stand outside every wall,
    /// every beam reading its maximum range, and nothing could crash it.
    #[error(
        "spawn pose ({}, {}) sees no obstacle within the lidar's range ({} m) in any direction: \
         it is outside every wall or too far from them",
        num(.x), num(.y), num(.range)
    )]
    SpawnSeesNothing {
        /// Spawn x.
        x: f64,
        /// Spawn y.
        y: f64,
        /// The lidar's range, m.
        range: f64,
    },
    /// `[spawn_region]` has neither or both of `rect` and `disc`.
    #[error("spawn_region: give exactly one of `rect` or `disc`")]
    SpawnRegionShape,
    /// A range in `[spawn_region]` is empty (`xmin >= xmax`, `yaw_range` reversed).
    #[error(
        "spawn_region: {field} is empty: min {} is not below max {}",
        num(.min), num(.max)
    )]
    EmptyRange {
        /// `x`, `y` or `yaw_range`.
        field: &'static str,
        /// The lower end.
        min: f64,
        /// The upper end.
        max: f64,
    },
    /// Rejection sampling found no pose in the spawn region that passes the crash check.
    #[error(
        "spawn_region: no pose clear of obstacles by {} m found in {tries} random tries",
        num(.crash_distance)
    )]
    SpawnRegionBlocked {
        /// The crash distance.
        crash_distance: f64,
        /// How many samples were tried.
        tries: usize,
    },
    /// The environment asks for random resets but the world has no `[spawn_region]`.
    #[error("random resets need a [spawn_region] table in the world file")]
    NoSpawnRegion,
    /// The environment asks for viable resets but no pose of the world can drive forever.
    #[error("viable resets found no pose from which the robot can drive forever in this world")]
    NoViablePose,
}

/// What is wrong with a simulation parameter.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParamProblem {
    /// A number that must be finite is not.
    #[error("{name} must be finite, got {}", num(.value))]
    NonFinite {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A number that must be positive is not.
    #[error("{name} must be > 0, got {}", num(.value))]
    NonPositive {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A number that must be zero or positive is negative.
    #[error("{name} must be >= 0, got {}", num(.value))]
    Negative {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The lidar has no ray, or the observation no beam.
    #[error("{name} must not be empty")]
    Empty {
        /// The parameter.
        name: &'static str,
    },
    /// An observation index points past the end of the scan.
    #[error("observation index {index} is out of range for a scan of {len} ranges")]
    ObservationIndex {
        /// The bad index.
        index: usize,
        /// The scan length.
        len: usize,
    },
    /// A sector around an observed index reaches past the scan.
    #[error(
        "the sector of observation index {index} (+-{half_width} ranges) reaches past a scan of {len} ranges"
    )]
    SectorWindow {
        /// The observed index.
        index: usize,
        /// The sector's half width, in ranges.
        half_width: usize,
        /// The scan length.
        len: usize,
    },
    /// Interpolating the scan needs at least two rays in increasing angle order.
    #[error("interpolated scans need >= 2 rays with strictly increasing angles and >= 2 ranges")]
    Interpolation,
    /// A number is outside its allowed range.
    #[error("{name} must be in [{}, {}], got {}", num(.min), num(.max), num(.value))]
    OutOfRange {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The smallest allowed value.
        min: f64,
        /// The largest allowed value.
        max: f64,
    },
    /// The step limit is zero.
    #[error("max_steps must be >= 1 when set")]
    ZeroStepLimit,
    /// A shield built for one robot or crash distance is used with another's environment.
    #[error(
        "the shield was built for {field} = {}, but the environment has {field} = {}",
        num(.shield), num(.env)
    )]
    ShieldMismatch {
        /// The setting that differs: `speed`, `max_turn_rate`, `dt`, `radius` or
        /// `crash distance`.
        field: &'static str,
        /// The shield's value.
        shield: f64,
        /// The environment's value.
        env: f64,
    },
    /// Settings that would need more memory than allowed (a table or grid of `size` entries).
    #[error("{what} would have {size} entries, more than the {max} allowed; {hint}")]
    TooLarge {
        /// What would be too large.
        what: &'static str,
        /// Its size.
        size: u64,
        /// The most allowed.
        max: u64,
        /// Which settings to change.
        hint: &'static str,
    },
}

/// `value` if it is finite, else [`ParamProblem::NonFinite`] naming `name`.
pub(crate) fn finite(name: &'static str, value: f64) -> Result<f64, ParamProblem> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ParamProblem::NonFinite { name, value })
    }
}

/// `value` if it is finite and `> 0`: else [`ParamProblem::NonFinite`] or
/// [`ParamProblem::NonPositive`] naming `name`. The one finite-positive check of the crate.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, ParamProblem> {
    if finite(name, value)? > 0.0 {
        Ok(value)
    } else {
        Err(ParamProblem::NonPositive { name, value })
    }
}

/// `value` if it is finite and `>= 0`: else [`ParamProblem::NonFinite`] or
/// [`ParamProblem::Negative`] naming `name`.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64, ParamProblem> {
    if finite(name, value)? >= 0.0 {
        Ok(value)
    } else {
        Err(ParamProblem::Negative { name, value })
    }
}

/// What went wrong generating a world ([`crate::generate()`]).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GenProblem {
    /// No family has this name.
    #[error("unknown world family {name:?} (known: {known})")]
    UnknownFamily {
        /// The name given.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// The family has no parameter of this name.
    #[error("{family}: unknown parameter {name:?} (known: {known})")]
    UnknownParam {
        /// The family.
        family: &'static str,
        /// The name given.
        name: String,
        /// The family's parameter names, comma-separated.
        known: String,
    },
    /// A parameter value is not a number (or not a whole number where one is needed).
    #[error("{family}: parameter {name} = {value:?} is not {expected}")]
    BadValue {
        /// The family.
        family: &'static str,
        /// The parameter.
        name: &'static str,
        /// The text given.
        value: String,
        /// `a number` or `a whole number`.
        expected: &'static str,
    },
    /// A parameter is outside its allowed range.
    #[error("{family}: parameter {name} = {value} is outside its allowed range [{min}, {max}]")]
    OutOfRange {
        /// The family.
        family: &'static str,
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The smallest allowed value.
        min: f64,
        /// The largest allowed value.
        max: f64,
    },
    /// Parameters that are each in range but impossible together.
    #[error("{family}: parameter {name}: {reason}")]
    Infeasible {
        /// The family.
        family: &'static str,
        /// The parameter to change.
        name: &'static str,
        /// Why, with the bound it must meet.
        reason: String,
    },
    /// Every attempt produced a world that failed validation.
    #[error("{family} seed {seed}: no valid world in {attempts} attempts (last failure: {last})")]
    GaveUp {
        /// The family.
        family: &'static str,
        /// The seed.
        seed: u64,
        /// Attempts made.
        attempts: u32,
        /// Why the last attempt failed.
        last: String,
    },
}

/// A value from the command line (or any text) that does not name a [`Pose`](crate::Pose), a
/// [`SensorProfile`](crate::SensorProfile) or a [`CrashRule`](crate::CrashRule).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseProblem {
    /// A pose is not three comma-separated parts.
    #[error("expected X,Y,YAW (three numbers), got {input:?}")]
    PoseArity {
        /// The text given.
        input: String,
    },
    /// A part of a pose is not a number.
    #[error("{part:?} in {input:?} is not a number: {reason}")]
    PoseNotANumber {
        /// The part, trimmed.
        part: String,
        /// The whole text given.
        input: String,
        /// Why the number did not parse.
        reason: String,
    },
    /// A part of a pose is a number but not finite.
    #[error("{part:?} in {input:?} is not finite")]
    PoseNotFinite {
        /// The part, trimmed.
        part: String,
        /// The whole text given.
        input: String,
    },
    /// A name that is none of the accepted ones.
    #[error("unknown {what} {name:?}: {known}")]
    UnknownName {
        /// What was named: `profile`, `crash rule`.
        what: &'static str,
        /// The name given.
        name: String,
        /// The accepted names, `a, b or c`.
        known: String,
    },
}

/// `a`, `a or b`, `a, b or c`: the accepted names for an error message.
pub(crate) fn or_list(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => (*one).to_owned(),
        [rest @ .., last] => format!("{} or {last}", rest.join(", ")),
    }
}
