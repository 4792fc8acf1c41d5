//! Worlds: the TOML world format (`WorldSpec`), its validation, and the validated [`World`]
//! that answers ray and distance queries through parry2d's BVH.

use std::f64::consts::PI;
use std::path::Path;

use parry2d::math::{Pose as PPose, Vector};
use parry2d::partitioning::BvhNode;
use parry2d::query::{PointQuery, Ray, RayCast};
use parry2d::shape::{Ball, CompositeShapeRef, Compound, ConvexPolygon, Cuboid, SharedShape};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Item, ObstacleId, ObstacleKind, Result, WorldProblem};
use crate::pose::Pose;

/// The default crash distance, metres: the robot crashes when its centre is closer than this
/// to an obstacle surface (0.178 m body radius plus about 2 cm, the upstream env's rule).
pub const DEFAULT_CRASH_DISTANCE: f64 = 0.2;

/// The largest magnitude of a coordinate or size in a world file, metres. parry2d computes in
/// `f32`, whose spacing at 10 km is 1 mm (at 1,000 km it is 6 cm, a third of the crash
/// distance), so farther geometry would not be simulated faithfully.
pub const MAX_COORDINATE: f64 = 1e4;

/// The smallest obstacle size (length, thickness, radius) a world may give, in metres: 0.1 mm.
pub const MIN_SIZE: f64 = 1e-4;

/// The largest magnitude of an angle in a world file (`yaw`, `yaw_range`), radians: about 16
/// turns. Box headings are rotated in `f32`, whose spacing at 100 is 8e-6 rad.
pub const MAX_ANGLE: f64 = 100.0;

/// The most points a `[[polygon]]` may have. The simplicity check sorts the edges and sweeps
/// them (`O(n log n)` for the outlines of real obstacles), so a convex outline this long loads
/// in well under a second.
pub const MAX_POLYGON_POINTS: usize = 100_000;

/// The most points a non-convex `[[polygon]]` may have (after dropping repeated and collinear
/// corners): cutting it into convex pieces (ear clipping) costs `O(n^2)` to `O(n^3)`, about
/// 0.2 s at this size.
pub const MAX_NONCONVEX_POLYGON_POINTS: usize = 2_000;

/// How many random poses [`World`] validation and random resets try before giving up.
pub const SPAWN_REGION_TRIES: usize = 10_000;

// ---------------------------------------------------------------------------------------------
// The file format.

/// A world file as written: the serde image of the TOML format documented in `docs/worlds.md`.
///
/// Unknown fields are errors, so a typo (`thicknes = 0.15`) is reported, not ignored. Build a
/// validated [`World`] with [`World::from_spec`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// A short name, e.g. `maze`.
    pub name: String,
    /// Where the geometry came from (free text).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// The start pose; `(0, 0, 0)` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spawn: Option<PoseSpec>,
    /// Where random resets may place the robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spawn_region: Option<SpawnRegionSpec>,
    /// Rotated rectangles (walls).
    #[serde(default, rename = "box", skip_serializing_if = "Vec::is_empty")]
    pub boxes: Vec<BoxSpec>,
    /// Thick line segments (walls given by their centre line).
    #[serde(default, rename = "segment", skip_serializing_if = "Vec::is_empty")]
    pub segments: Vec<SegmentSpec>,
    /// Discs (cylinders).
    #[serde(default, rename = "circle", skip_serializing_if = "Vec::is_empty")]
    pub circles: Vec<CircleSpec>,
    /// Simple polygons, convex or not.
    #[serde(default, rename = "polygon", skip_serializing_if = "Vec::is_empty")]
    pub polygons: Vec<PolygonSpec>,
}

/// `[spawn]`: a pose. `yaw` defaults to 0.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Metres.
    pub x: f64,
    /// Metres.
    pub y: f64,
    /// Radians, counter-clockwise from +x.
    #[serde(default)]
    pub yaw: f64,
}

/// `[spawn_region]`: exactly one of `rect` or `disc`, plus an optional yaw range.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpawnRegionSpec {
    /// An axis-aligned rectangle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rect: Option<RectSpec>,
    /// A disc.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disc: Option<DiscSpec>,
    /// `[min, max]` heading in radians; `[-pi, pi]` when absent.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "strict::option_pair"
    )]
    pub yaw_range: Option<[f64; 2]>,
}

/// An axis-aligned rectangle `[xmin, xmax] x [ymin, ymax]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RectSpec {
    /// Left edge.
    pub xmin: f64,
    /// Bottom edge.
    pub ymin: f64,
    /// Right edge.
    pub xmax: f64,
    /// Top edge.
    pub ymax: f64,
}

/// A disc of centre `(cx, cy)` and radius `r`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiscSpec {
    /// Centre x.
    pub cx: f64,
    /// Centre y.
    pub cy: f64,
    /// Radius, > 0.
    pub r: f64,
}

/// `[[box]]`: a rectangle of `length` along its heading `yaw` and `thickness` across it,
/// centred at `(cx, cy)` (a Gazebo wall's collision box seen from above).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Optional label used in error messages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Centre x.
    pub cx: f64,
    /// Centre y.
    pub cy: f64,
    /// Size along the heading, > 0.
    pub length: f64,
    /// Size across the heading, > 0.
    pub thickness: f64,
    /// Heading of the long side, radians; 0 when absent.
    #[serde(default)]
    pub yaw: f64,
}

/// `[[segment]]`: a wall given by its centre line from `(x0, y0)` to `(x1, y1)` and its
/// `thickness`; flat ends, no caps (the same rectangle a [`BoxSpec`] would describe).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentSpec {
    /// Optional label used in error messages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Start x.
    pub x0: f64,
    /// Start y.
    pub y0: f64,
    /// End x.
    pub x1: f64,
    /// End y.
    pub y1: f64,
    /// Full width across the line, > 0.
    pub thickness: f64,
}

/// `[[circle]]`: a disc (a cylinder seen from above).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleSpec {
    /// Optional label used in error messages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Centre x.
    pub cx: f64,
    /// Centre y.
    pub cy: f64,
    /// Radius, > 0.
    pub r: f64,
}

/// `[[polygon]]`: a solid simple polygon given by its corners in order (either orientation;
/// convex or not; the last point joins the first).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolygonSpec {
    /// Optional label used in error messages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Corners `[[x, y], ...]`, at least 3 and at most [`MAX_POLYGON_POINTS`]; a point with
    /// other than 2 coordinates is a parse error.
    #[serde(deserialize_with = "strict::pairs")]
    pub points: Vec<[f64; 2]>,
}

/// Strict readers for `[x, y]` pairs: serde's own `[f64; 2]` reader takes the first two
/// numbers of a longer array and silently drops the rest.
mod strict {
    use serde::de::{Deserialize, Deserializer, Error, SeqAccess, Visitor};
    use std::fmt;

    struct Pair([f64; 2]);

    impl<'de> Deserialize<'de> for Pair {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            struct V;
            impl<'de> Visitor<'de> for V {
                type Value = Pair;
                fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                    f.write_str("a pair [x, y] of two numbers")
                }
                fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Pair, A::Error> {
                    let mut v = [0.0; 2];
                    let mut n = 0;
                    while let Some(x) = seq.next_element::<f64>()? {
                        if n < 2 {
                            v[n] = x;
                        }
                        n += 1;
                    }
                    if n == 2 {
                        Ok(Pair(v))
                    } else {
                        Err(A::Error::custom(format!(
                            "expected a pair [x, y] of two numbers, got {n} numbers"
                        )))
                    }
                }
            }
            d.deserialize_seq(V)
        }
    }

    pub fn pairs<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[f64; 2]>, D::Error> {
        Ok(Vec::<Pair>::deserialize(d)?
            .into_iter()
            .map(|p| p.0)
            .collect())
    }

    pub fn option_pair<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[f64; 2]>, D::Error> {
        Ok(Option::<Pair>::deserialize(d)?.map(|p| p.0))
    }
}

// ---------------------------------------------------------------------------------------------
// The validated world.

/// The outline of one obstacle in world coordinates, for drawing and inspection.
#[derive(Clone, Debug, PartialEq)]
pub enum Outline {
    /// A disc.
    Circle {
        /// Centre `[x, y]`.
        center: [f64; 2],
        /// Radius.
        radius: f64,
    },
    /// A closed polygon, counter-clockwise (boxes and segments become 4 corners).
    Polygon(Vec<[f64; 2]>),
}

/// One validated obstacle.
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    /// Which table of the file it came from.
    pub id: ObstacleId,
    /// Its shape.
    pub outline: Outline,
}

/// The area random resets sample from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SpawnArea {
    /// `[xmin, xmax] x [ymin, ymax]`.
    Rect {
        /// Left.
        xmin: f64,
        /// Bottom.
        ymin: f64,
        /// Right.
        xmax: f64,
        /// Top.
        ymax: f64,
    },
    /// A disc, sampled uniformly by area.
    Disc {
        /// Centre x.
        cx: f64,
        /// Centre y.
        cy: f64,
        /// Radius.
        r: f64,
    },
}

/// A validated `[spawn_region]`: an area and a heading range, sampled uniformly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpawnRegion {
    /// Where.
    pub area: SpawnArea,
    /// `[min, max]` heading, radians.
    pub yaw_range: [f64; 2],
}

impl SpawnRegion {
    /// One uniform sample (not checked against obstacles).
    pub fn sample(&self, rng: &mut impl Rng) -> Pose {
        let (x, y) = match self.area {
            SpawnArea::Rect {
                xmin,
                ymin,
                xmax,
                ymax,
            } => (rng.random_range(xmin..xmax), rng.random_range(ymin..ymax)),
            SpawnArea::Disc { cx, cy, r } => {
                let rho = r * rng.random::<f64>().sqrt();
                let phi = rng.random_range(-PI..PI);
                (cx + rho * phi.cos(), cy + rho * phi.sin())
            }
        };
        let [lo, hi] = self.yaw_range;
        let yaw = if hi > lo {
            rng.random_range(lo..hi)
        } else {
            lo
        };
        Pose::new(x, y, yaw)
    }
}

/// A validated world: obstacles, spawn pose, optional spawn region, and a parry2d
/// [`Compound`] (with its bounding-volume hierarchy) answering ray and distance queries in
/// `O(log n)` in the number of obstacles.
///
/// parry2d works in `f32`; queries convert at the edge, so distances carry about 1e-6 relative
/// error.
#[derive(Clone, Debug)]
pub struct World {
    name: String,
    source: Option<String>,
    origin: String,
    spawn: Pose,
    spawn_region: Option<SpawnRegion>,
    obstacles: Vec<Obstacle>,
    compound: Compound,
    /// The compound's parts again, as concrete parry shapes, so the hot ray cast dispatches
    /// statically (same order as the compound's parts and BVH leaves).
    parts: Vec<Part>,
    /// For each part of `compound`, the index into `obstacles` it belongs to.
    part_owner: Vec<u32>,
    bounds: [f64; 4],
}

/// A world file's bytes as text: not UTF-8 is a parse error naming the file and the offset
/// (not an I/O error: the file was read).
///
/// # Errors
/// [`Error::Parse`] naming `label`.
pub fn world_text(bytes: Vec<u8>, label: &str) -> Result<String> {
    String::from_utf8(bytes).map_err(|e| Error::Parse {
        path: label.to_owned(),
        message: format!(
            "not UTF-8 text (invalid byte at offset {}); world files are TOML",
            e.utf8_error().valid_up_to()
        ),
    })
}

impl World {
    /// Reads, parses and validates a world file (crash distance [`DEFAULT_CRASH_DISTANCE`]).
    ///
    /// # Errors
    /// [`Error::Io`] if unreadable, [`Error::Parse`] for bad TOML, unknown fields or wrong
    /// types, [`Error::InvalidWorld`] for bad contents. Messages name the file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let label = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: label.clone(),
            source,
        })?;
        Self::from_toml_str(&world_text(bytes, &label)?, &label)
    }

    /// Parses and validates world TOML; `origin` labels error messages (e.g. the file name).
    ///
    /// # Errors
    /// As [`World::load`], without the I/O part.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self> {
        let spec: WorldSpec = toml::from_str(text).map_err(|e| Error::Parse {
            path: origin.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        Self::from_spec(spec, origin)
    }

    /// Validates a [`WorldSpec`] with the default crash distance.
    ///
    /// # Errors
    /// [`Error::InvalidWorld`] naming `origin` and the first problem found.
    pub fn from_spec(spec: WorldSpec, origin: &str) -> Result<Self> {
        Self::from_spec_with_crash_distance(spec, origin, DEFAULT_CRASH_DISTANCE)
    }

    /// Validates a [`WorldSpec`], checking the spawn pose (and spawn region) against
    /// `crash_distance` instead of the default.
    ///
    /// # Errors
    /// [`Error::InvalidWorld`] naming `origin` and the first problem found.
    pub fn from_spec_with_crash_distance(
        spec: WorldSpec,
        origin: &str,
        crash_distance: f64,
    ) -> Result<Self> {
        build(spec, crash_distance)
            .map(|w| w.with_origin(origin))
            .map_err(|problem| Error::InvalidWorld {
                path: origin.to_owned(),
                problem,
            })
    }

    /// The world's `name`.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The world's `source`, if given.
    #[must_use]
    pub fn source(&self) -> Option<&str> {
        self.source.as_deref()
    }

    /// The label errors about this world use (its file path when loaded from a file).
    #[must_use]
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// The spawn pose.
    #[must_use]
    pub fn spawn(&self) -> Pose {
        self.spawn
    }

    /// This world with its spawn pose moved to `pose`: the world its file would give with
    /// `pose` as its `[spawn]` table, validated as that table is ([`World::from_spec`]: finite
    /// coordinates within [`MAX_COORDINATE`], a heading within [`MAX_ANGLE`], at least
    /// [`DEFAULT_CRASH_DISTANCE`] from every obstacle; the spawn region is checked again with
    /// it). The name, source, origin, obstacles and geometry are this world's.
    ///
    /// # Errors
    /// [`Error::InvalidWorld`] naming this world's origin, with the same problem rebuilding
    /// the file with that `[spawn]` would report ([`WorldProblem::NonFinite`],
    /// [`WorldProblem::OutOfRange`], [`WorldProblem::SpawnTooClose`]).
    pub fn with_spawn(&self, pose: Pose) -> Result<World> {
        let invalid = |problem| Error::InvalidWorld {
            path: self.origin.clone(),
            problem,
        };
        let spawn = spawn_pose(PoseSpec {
            x: pose.x,
            y: pose.y,
            yaw: pose.yaw,
        })
        .map_err(invalid)?;
        let world = World {
            spawn,
            ..self.clone()
        };
        world
            .check_clearance(DEFAULT_CRASH_DISTANCE)
            .map_err(invalid)?;
        Ok(world)
    }

    /// The spawn region, if the file has one.
    #[must_use]
    pub fn spawn_region(&self) -> Option<&SpawnRegion> {
        self.spawn_region.as_ref()
    }

    /// The obstacles, boxes first, then segments, circles and polygons, each in file order.
    #[must_use]
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// `[xmin, ymin, xmax, ymax]` of all obstacles.
    #[must_use]
    pub fn bounds(&self) -> [f64; 4] {
        self.bounds
    }

    /// The distance along the ray from `(x, y)` in direction `(dx, dy)` (a unit vector) to the
    /// first obstacle surface, if one is hit within `max_range`. A ray starting inside an
    /// obstacle hits at 0; a ray from a non-finite point hits nothing.
    ///
    /// This walks the compound's BVH with parry's best-first [`Bvh::find_best`], testing nodes
    /// with a slab test that reuses one reciprocal of the direction for the whole ray, and
    /// leaves with parry's own `RayCast` of the concrete shape (no dynamic dispatch). It gives
    /// the same answer as `Compound::cast_local_ray`, about 3x faster.
    ///
    /// [`Bvh::find_best`]: parry2d::partitioning::Bvh::find_best
    #[inline]
    #[must_use]
    pub fn cast_ray(&self, x: f64, y: f64, dx: f64, dy: f64, max_range: f64) -> Option<f64> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let ray = Ray::new(
            Vector::new(x as f32, y as f32),
            Vector::new(dx as f32, dy as f32),
        );
        // A zero component would make 0 * inf = NaN in the slab test; a huge finite
        // reciprocal keeps the test conservative (the leaf test is exact).
        let recip = |c: f32| {
            if c.abs() < 1e-30 { 1e30 } else { 1.0 / c }
        };
        let inv = Vector::new(recip(ray.dir.x), recip(ray.dir.y));
        let origin = ray.origin;
        self.compound
            .bvh()
            .find_best(
                max_range as f32,
                |node: &BvhNode, best: f32| {
                    let t1 = (node.mins() - origin) * inv;
                    let t2 = (node.maxs() - origin) * inv;
                    let tmin = t1.min(t2).max_element().max(0.0);
                    let tmax = t1.max(t2).min_element().min(best);
                    if tmin <= tmax { tmin } else { f32::MAX }
                },
                |leaf: u32, best: f32| self.parts[leaf as usize].cast_ray(&ray, best),
            )
            .map(|(_, t)| f64::from(t))
            .filter(|&t| t <= max_range)
    }

    /// The reference ray cast: parry's `Compound::cast_local_ray` (dynamic dispatch). Same
    /// answers as [`World::cast_ray`]; kept for tests and benches.
    #[must_use]
    pub fn cast_ray_compound(
        &self,
        x: f64,
        y: f64,
        dx: f64,
        dy: f64,
        max_range: f64,
    ) -> Option<f64> {
        let ray = Ray::new(
            Vector::new(x as f32, y as f32),
            Vector::new(dx as f32, dy as f32),
        );
        self.compound
            .cast_local_ray(&ray, max_range as f32, true)
            .map(f64::from)
            .filter(|&t| t <= max_range)
    }

    /// The distance from `(x, y)` to the nearest obstacle surface (0 inside an obstacle).
    #[must_use]
    pub fn clearance(&self, x: f64, y: f64) -> f64 {
        self.nearest(x, y).1
    }

    /// The nearest obstacle to `(x, y)` and the distance to it (0 inside it). For a
    /// non-finite point the distance is NaN (and the obstacle the first one).
    #[must_use]
    pub fn nearest(&self, x: f64, y: f64) -> (&Obstacle, f64) {
        let p = Vector::new(x as f32, y as f32);
        match CompositeShapeRef(&self.compound).project_local_point(p, f32::MAX, true) {
            Some((part, proj)) => {
                let d = if proj.is_inside {
                    0.0
                } else {
                    f64::from((proj.point - p).length())
                };
                (&self.obstacles[self.part_owner[part as usize] as usize], d)
            }
            None => (&self.obstacles[0], f64::NAN),
        }
    }

    /// `true` when an obstacle surface is closer than `distance` to `(x, y)` (or `(x, y)` is
    /// inside one). Cheaper than [`World::clearance`]: the BVH prunes everything farther away.
    #[inline]
    #[must_use]
    pub fn is_within(&self, x: f64, y: f64, distance: f64) -> bool {
        let p = Vector::new(x as f32, y as f32);
        CompositeShapeRef(&self.compound)
            .project_local_point(p, distance as f32, true)
            .is_some_and(|(_, proj)| {
                proj.is_inside || f64::from((proj.point - p).length()) < distance
            })
    }

    /// `min(clearance(x, y), cap)`: the BVH prunes everything farther than `cap`.
    #[inline]
    #[must_use]
    pub fn clearance_capped(&self, x: f64, y: f64, cap: f64) -> f64 {
        let p = Vector::new(x as f32, y as f32);
        CompositeShapeRef(&self.compound)
            .project_local_point(p, cap as f32, true)
            .map_or(cap, |(_, proj)| {
                if proj.is_inside {
                    0.0
                } else {
                    f64::from((proj.point - p).length()).min(cap)
                }
            })
    }

    /// `true` when `(x, y)` is inside an obstacle.
    #[must_use]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        self.compound
            .contains_local_point(Vector::new(x as f32, y as f32))
    }

    /// A uniformly random pose of the spawn region whose clearance is at least
    /// `crash_distance`, by rejection sampling (at most `tries` draws); `None` if the world has
    /// no spawn region or nothing passed.
    pub fn sample_free_pose(
        &self,
        rng: &mut impl Rng,
        crash_distance: f64,
        tries: usize,
    ) -> Option<Pose> {
        let region = self.spawn_region.as_ref()?;
        (0..tries)
            .map(|_| region.sample(rng))
            .find(|p| !self.is_within(p.x, p.y, crash_distance))
    }

    /// Checks the spawn pose and spawn region against `crash_distance`.
    pub(crate) fn check_clearance(&self, crash_distance: f64) -> Result<(), WorldProblem> {
        let (nearest, clearance) = self.nearest(self.spawn.x, self.spawn.y);
        if clearance < crash_distance {
            return Err(WorldProblem::SpawnTooClose {
                x: self.spawn.x,
                y: self.spawn.y,
                clearance,
                crash_distance,
                nearest: nearest.id.clone(),
            });
        }
        if self.spawn_region.is_some() {
            let mut rng = ChaCha8Rng::seed_from_u64(0);
            if self
                .sample_free_pose(&mut rng, crash_distance, SPAWN_REGION_TRIES)
                .is_none()
            {
                return Err(WorldProblem::SpawnRegionBlocked {
                    crash_distance,
                    tries: SPAWN_REGION_TRIES,
                });
            }
        }
        Ok(())
    }
}

/// One convex part of the world as a concrete parry shape.
#[derive(Clone, Debug)]
enum Part {
    Cuboid(PPose, Cuboid),
    Ball(PPose, Ball),
    Convex(ConvexPolygon),
}

impl Part {
    #[inline]
    fn cast_ray(&self, ray: &Ray, max_toi: f32) -> Option<f32> {
        match self {
            Self::Cuboid(pose, c) => c.cast_ray(pose, ray, max_toi, true),
            Self::Ball(pose, b) => b.cast_ray(pose, ray, max_toi, true),
            Self::Convex(p) => p.cast_local_ray(ray, max_toi, true),
        }
    }

    fn shared(&self) -> (PPose, SharedShape) {
        match self {
            Self::Cuboid(pose, c) => (*pose, SharedShape::new(*c)),
            Self::Ball(pose, b) => (*pose, SharedShape::new(*b)),
            Self::Convex(p) => (PPose::IDENTITY, SharedShape::new(p.clone())),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Validation.

fn finite(item: &Item, field: &'static str, value: f64) -> Result<f64, WorldProblem> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(WorldProblem::NonFinite {
            item: item.clone(),
            field,
            value,
        })
    }
}

fn within(
    item: &Item,
    field: &'static str,
    value: f64,
    (limit, unit): (f64, &'static str),
) -> Result<f64, WorldProblem> {
    finite(item, field, value)?;
    if value.abs() <= limit {
        Ok(value)
    } else {
        Err(WorldProblem::OutOfRange {
            item: item.clone(),
            field,
            value,
            limit,
            unit,
        })
    }
}

const METRES: (f64, &str) = (MAX_COORDINATE, "m");
const RADIANS: (f64, &str) = (MAX_ANGLE, "rad");

/// A coordinate: finite and within [`MAX_COORDINATE`].
fn coordinate(item: &Item, field: &'static str, value: f64) -> Result<f64, WorldProblem> {
    within(item, field, value, METRES)
}

/// An angle: finite and within [`MAX_ANGLE`].
fn angle(item: &Item, field: &'static str, value: f64) -> Result<f64, WorldProblem> {
    within(item, field, value, RADIANS)
}

/// A size: finite, at least [`MIN_SIZE`] and at most [`MAX_COORDINATE`].
fn positive(item: &Item, field: &'static str, value: f64) -> Result<f64, WorldProblem> {
    finite(item, field, value)?;
    if value >= MIN_SIZE {
        within(item, field, value, METRES)
    } else if value > 0.0 {
        Err(WorldProblem::TooSmall {
            item: item.clone(),
            field,
            value,
            min: MIN_SIZE,
        })
    } else {
        Err(WorldProblem::NonPositive {
            item: item.clone(),
            field,
            value,
        })
    }
}

/// The four corners (counter-clockwise) of a rectangle.
pub(crate) fn rect_corners(cx: f64, cy: f64, hl: f64, ht: f64, yaw: f64) -> Vec<[f64; 2]> {
    let (s, c) = yaw.sin_cos();
    [(-hl, -ht), (hl, -ht), (hl, ht), (-hl, ht)]
        .iter()
        .map(|&(u, v)| [cx + c * u - s * v, cy + s * u + c * v])
        .collect()
}

/// A `[spawn]` table's pose: finite coordinates within [`MAX_COORDINATE`], a finite heading
/// within [`MAX_ANGLE`].
fn spawn_pose(p: PoseSpec) -> Result<Pose, WorldProblem> {
    Ok(Pose::new(
        coordinate(&Item::Spawn, "x", p.x)?,
        coordinate(&Item::Spawn, "y", p.y)?,
        angle(&Item::Spawn, "yaw", p.yaw)?,
    ))
}

fn build(spec: WorldSpec, crash_distance: f64) -> Result<World, WorldProblem> {
    let spawn = spec.spawn.map_or(Ok(Pose::default()), spawn_pose)?;
    let spawn_region = spec.spawn_region.map(spawn_region).transpose()?;

    let mut obstacles = Vec::new();
    let mut parts: Vec<Part> = Vec::new();
    let mut part_owner = Vec::new();
    // The `index`-th (0-based) obstacle of a kind: its id, and the id as an error's item.
    let id = |kind, index: usize, name: &Option<String>| {
        let oid = ObstacleId {
            kind,
            index: index + 1,
            name: name.clone(),
        };
        (oid.clone(), Item::Obstacle(oid))
    };

    for (i, b) in spec.boxes.iter().enumerate() {
        let (oid, item) = id(ObstacleKind::Box, i, &b.name);
        let cx = coordinate(&item, "cx", b.cx)?;
        let cy = coordinate(&item, "cy", b.cy)?;
        let yaw = angle(&item, "yaw", b.yaw)?;
        let length = positive(&item, "length", b.length)?;
        let thickness = positive(&item, "thickness", b.thickness)?;
        push_rect(
            &mut parts,
            &mut part_owner,
            &mut obstacles,
            oid,
            [cx, cy, length, thickness, yaw],
        );
    }
    for (i, s) in spec.segments.iter().enumerate() {
        let (oid, item) = id(ObstacleKind::Segment, i, &s.name);
        let x0 = coordinate(&item, "x0", s.x0)?;
        let y0 = coordinate(&item, "y0", s.y0)?;
        let x1 = coordinate(&item, "x1", s.x1)?;
        let y1 = coordinate(&item, "y1", s.y1)?;
        let thickness = positive(&item, "thickness", s.thickness)?;
        let length = positive(&item, "length", (x1 - x0).hypot(y1 - y0))?;
        let yaw = (y1 - y0).atan2(x1 - x0);
        push_rect(
            &mut parts,
            &mut part_owner,
            &mut obstacles,
            oid,
            [0.5 * (x0 + x1), 0.5 * (y0 + y1), length, thickness, yaw],
        );
    }
    for (i, c) in spec.circles.iter().enumerate() {
        let (oid, item) = id(ObstacleKind::Circle, i, &c.name);
        let cx = coordinate(&item, "cx", c.cx)?;
        let cy = coordinate(&item, "cy", c.cy)?;
        let r = positive(&item, "r", c.r)?;
        part_owner.push(obstacles.len() as u32);
        parts.push(Part::Ball(
            PPose::translation(cx as f32, cy as f32),
            Ball::new(r as f32),
        ));
        obstacles.push(Obstacle {
            id: oid,
            outline: Outline::Circle {
                center: [cx, cy],
                radius: r,
            },
        });
    }
    for (i, p) in spec.polygons.iter().enumerate() {
        let (oid, item) = id(ObstacleKind::Polygon, i, &p.name);
        if p.points.len() > MAX_POLYGON_POINTS {
            return Err(WorldProblem::TooManyPoints {
                item,
                count: p.points.len(),
                max: MAX_POLYGON_POINTS,
                convex: true,
            });
        }
        for pt in &p.points {
            coordinate(&item, "points", pt[0])?;
            coordinate(&item, "points", pt[1])?;
        }
        let outline = crate::polygon::normalise(&p.points, &item)?;
        if outline.len() > MAX_NONCONVEX_POLYGON_POINTS && !crate::polygon::is_convex(&outline) {
            return Err(WorldProblem::TooManyPoints {
                item,
                count: outline.len(),
                max: MAX_NONCONVEX_POLYGON_POINTS,
                convex: false,
            });
        }
        let pieces = crate::polygon::convex_pieces(&outline);
        let to_f32 = |piece: &[[f64; 2]]| -> Vec<Vector> {
            piece
                .iter()
                .map(|q| Vector::new(q[0] as f32, q[1] as f32))
                .collect()
        };
        let before = parts.len();
        for piece in &pieces {
            let Some(poly) = ConvexPolygon::from_convex_polyline(to_f32(piece)) else {
                // A sliver too thin for f32: it adds nothing to the solid.
                continue;
            };
            part_owner.push(obstacles.len() as u32);
            parts.push(Part::Convex(poly));
        }
        if parts.len() == before {
            // parry merges corners whose edges turn by less than about 1.5 degrees, so a finely
            // drawn convex outline (a circle of a few hundred points) would vanish whole: keep
            // its corners as they are (already cleaned of collinear ones in f64).
            for piece in &pieces {
                if let Some(poly) = ConvexPolygon::from_convex_polyline_unmodified(to_f32(piece)) {
                    part_owner.push(obstacles.len() as u32);
                    parts.push(Part::Convex(poly));
                }
            }
        }
        obstacles.push(Obstacle {
            id: oid,
            outline: Outline::Polygon(outline),
        });
    }

    if parts.is_empty() {
        return Err(WorldProblem::NoObstacles);
    }
    let compound = Compound::new(parts.iter().map(Part::shared).collect());
    let aabb = compound.local_aabb();
    let bounds = [
        f64::from(aabb.mins.x),
        f64::from(aabb.mins.y),
        f64::from(aabb.maxs.x),
        f64::from(aabb.maxs.y),
    ];
    let world = World {
        name: spec.name,
        source: spec.source,
        origin: String::new(),
        spawn,
        spawn_region,
        obstacles,
        compound,
        parts,
        part_owner,
        bounds,
    };
    world.check_clearance(crash_distance)?;
    Ok(world)
}

fn push_rect(
    parts: &mut Vec<Part>,
    part_owner: &mut Vec<u32>,
    obstacles: &mut Vec<Obstacle>,
    oid: ObstacleId,
    [cx, cy, length, thickness, yaw]: [f64; 5],
) {
    let (hl, ht) = (0.5 * length, 0.5 * thickness);
    part_owner.push(obstacles.len() as u32);
    parts.push(Part::Cuboid(
        PPose::new(Vector::new(cx as f32, cy as f32), yaw as f32),
        Cuboid::new(Vector::new(hl as f32, ht as f32)),
    ));
    obstacles.push(Obstacle {
        id: oid,
        outline: Outline::Polygon(rect_corners(cx, cy, hl, ht, yaw)),
    });
}

fn spawn_region(spec: SpawnRegionSpec) -> Result<SpawnRegion, WorldProblem> {
    let item = Item::SpawnRegion;
    let area = match (spec.rect, spec.disc) {
        (Some(r), None) => {
            let xmin = coordinate(&item, "rect.xmin", r.xmin)?;
            let ymin = coordinate(&item, "rect.ymin", r.ymin)?;
            let xmax = coordinate(&item, "rect.xmax", r.xmax)?;
            let ymax = coordinate(&item, "rect.ymax", r.ymax)?;
            if xmin >= xmax {
                return Err(WorldProblem::EmptyRange {
                    field: "x",
                    min: xmin,
                    max: xmax,
                });
            }
            if ymin >= ymax {
                return Err(WorldProblem::EmptyRange {
                    field: "y",
                    min: ymin,
                    max: ymax,
                });
            }
            SpawnArea::Rect {
                xmin,
                ymin,
                xmax,
                ymax,
            }
        }
        (None, Some(d)) => SpawnArea::Disc {
            cx: coordinate(&item, "disc.cx", d.cx)?,
            cy: coordinate(&item, "disc.cy", d.cy)?,
            r: positive(&item, "disc.r", d.r)?,
        },
        _ => return Err(WorldProblem::SpawnRegionShape),
    };
    let yaw_range = match spec.yaw_range {
        None => [-PI, PI],
        Some([lo, hi]) => {
            angle(&item, "yaw_range", lo)?;
            angle(&item, "yaw_range", hi)?;
            if lo > hi {
                return Err(WorldProblem::EmptyRange {
                    field: "yaw_range",
                    min: lo,
                    max: hi,
                });
            }
            [lo, hi]
        }
    };
    Ok(SpawnRegion { area, yaw_range })
}

impl World {
    pub(crate) fn with_origin(mut self, origin: &str) -> Self {
        origin.clone_into(&mut self.origin);
        self
    }
}
