//! Procedural worlds: seven families of generated world files, each checked closed and
//! drivable ([`Drivability`]) before it is returned.
//!
//! [`generate`] is a pure function of its parameters and seed (ChaCha8). A candidate that
//! fails validation is regenerated from a derived stream of the same seed (stream = attempt
//! number, at most [`MAX_ATTEMPTS`]); the attempt is recorded in the file's `source`.

//!
//! The parts: [`params`](self) holds the parameter types ([`ParamInfo`], one struct per family,
//! [`FamilyParams`]); each family builds its candidates in a file of its own
//! (`corridor_loop.rs`, `zigzag.rs`, `junctions.rs`, `open_room.rs`, `furnished.rs`,
//! `polygon_room.rs`, `mixed.rs`) from the pieces in `shapes.rs`; this file runs the attempts
//! and validates each candidate.

use std::f64::consts::TAU;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

use crate::drivability::{Drivability, LatticeParams, Report};
use crate::error::{GenProblem, Result};
use crate::world::{World, WorldSpec};

mod corridor_loop;
mod furnished;
mod junctions;
mod mixed;
mod open_room;
mod params;
mod polygon_room;
mod shapes;
mod zigzag;

pub use params::{
    CorridorLoopParams, FamilyParams, FurnishedParams, JunctionsParams, MixedParams,
    OpenRoomParams, ParamInfo, PolygonRoomParams, ZigzagParams,
};
use shapes::{P, dist};

/// How many candidates [`generate`] tries before giving up.
pub const MAX_ATTEMPTS: u32 = 24;

/// The spawn pose's clearance must exceed the crash distance by this much, metres.
pub const SPAWN_MARGIN: f64 = 0.05;

/// How many rays the enclosure check casts from the spawn pose (evenly spaced).
pub const ENCLOSURE_RAYS: usize = 720;

/// A family of generated worlds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    /// A closed single-lane loop around a solid island: a random star-shaped centre line with
    /// turns of 30 to 135 degrees ([`CorridorLoopParams`]).
    CorridorLoop,
    /// A closed loop whose two long sides zig-zag with 45- or 90-degree bends
    /// ([`ZigzagParams`]).
    Zigzag,
    /// A maze-like network of corridors on a grid: a random spanning tree plus extra links,
    /// so T junctions, crossings and dead ends (each ending in a turning pocket)
    /// ([`JunctionsParams`]).
    Junctions,
    /// A rectangular room with cylinders and boxes ([`OpenRoomParams`]).
    OpenRoom,
    /// A room with walls of random thickness, an optional partition with a door, and
    /// furniture boxes of any size ([`FurnishedParams`]).
    Furnished,
    /// An irregular non-convex polygon room, possibly with cylinders ([`PolygonRoomParams`]).
    PolygonRoom,
    /// A room with a corridor loop leaving and re-entering it and a dead-end branch
    /// ([`MixedParams`]).
    Mixed,
}

impl Family {
    /// Every family, in a fixed order.
    pub const ALL: [Family; 7] = [
        Self::CorridorLoop,
        Self::Zigzag,
        Self::Junctions,
        Self::OpenRoom,
        Self::Furnished,
        Self::PolygonRoom,
        Self::Mixed,
    ];

    /// The family's name as files and the command line spell it (`corridor-loop`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::CorridorLoop => "corridor-loop",
            Self::Zigzag => "zigzag",
            Self::Junctions => "junctions",
            Self::OpenRoom => "open-room",
            Self::Furnished => "furnished",
            Self::PolygonRoom => "polygon-room",
            Self::Mixed => "mixed",
        }
    }

    /// The family's parameters: names, ranges, defaults.
    #[must_use]
    pub fn params_info(self) -> &'static [ParamInfo] {
        match self {
            Self::CorridorLoop => CorridorLoopParams::INFO,
            Self::Zigzag => ZigzagParams::INFO,
            Self::Junctions => JunctionsParams::INFO,
            Self::OpenRoom => OpenRoomParams::INFO,
            Self::Furnished => FurnishedParams::INFO,
            Self::PolygonRoom => PolygonRoomParams::INFO,
            Self::Mixed => MixedParams::INFO,
        }
    }

    /// The family's parameter table as text, one line per parameter (name, default, range,
    /// `whole` for whole numbers, meaning) under a `<family> parameters:` heading; what
    /// `--param help` prints.
    #[must_use]
    pub fn params_help(self) -> String {
        let mut s = format!("{self} parameters:\n");
        for p in self.params_info() {
            let whole = if p.integer { " whole" } else { "" };
            let range = format!("[{}, {}]{whole}", p.min, p.max);
            s.push_str(&format!(
                "  {:<14} default {:<6} {range:<16} {}\n",
                p.name,
                p.default,
                p.doc.trim()
            ));
        }
        s
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Family {
    type Err = GenProblem;

    fn from_str(s: &str) -> Result<Self, GenProblem> {
        Self::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| GenProblem::UnknownFamily {
                name: s.to_owned(),
                known: Self::ALL.map(Family::name).join(", "),
            })
    }
}

/// One generated world before validation, with an optional lane check: every point of the
/// closed centre line must have at least this clearance.
struct Candidate {
    spec: WorldSpec,
    lane: Option<(Vec<P>, f64)>,
}

/// A generated, validated world.
#[derive(Clone, Debug)]
pub struct Generated {
    /// The world as a file would write it.
    pub spec: WorldSpec,
    /// The validated world.
    pub world: World,
    /// Its drivability check.
    pub drivability: Drivability,
    /// Which attempt passed (0 = the seed's first candidate).
    pub attempt: u32,
}

impl Generated {
    /// The drivability report.
    #[must_use]
    pub fn report(&self) -> &Report {
        self.drivability.report()
    }

    /// The world file's text: a comment header, then the TOML of [`Generated::spec`]. The
    /// bytes depend only on the generator's inputs.
    #[must_use]
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(&self.spec)
            .expect("a WorldSpec of finite numbers always serialises to TOML");
        let r = self.report();
        format!(
            "# Generated by sim2d::generate; regenerate rather than edit.\n\
             # Drivability (lattice {} m, {} yaw bins): {} of {} free states viable ({:.3}).\n\
             {body}",
            self.drivability.params().cell,
            self.drivability.params().yaw_bins,
            r.viable_states,
            r.free_states,
            r.viable_fraction,
        )
    }

    /// Writes [`Generated::to_toml`] to `path` atomically.
    ///
    /// # Errors
    /// [`crate::Error::Io`] naming the file.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        crate::fsio::write_atomic(path, self.to_toml().as_bytes())
    }
}

/// Generates a world of `params`' family from `seed`, named `name`, and validates it:
/// it loads; rays from the spawn in [`ENCLOSURE_RAYS`] directions all hit and the reachable
/// free cells are enclosed; the spawn's clearance is at least the crash distance plus
/// [`SPAWN_MARGIN`]; the spawn's lattice state is in the viability kernel of
/// [`LatticeParams::default`]. A failing candidate is replaced by the next one (ChaCha8 stream
/// = attempt), at most [`MAX_ATTEMPTS`] times.
///
/// # Errors
/// [`GenProblem`] (in [`crate::Error::Generate`]) for bad parameters, or
/// [`GenProblem::GaveUp`] with the last failure.
pub fn generate(name: &str, params: &FamilyParams, seed: u64) -> Result<Generated> {
    params.validate()?;
    let family = params.family();
    let lattice = LatticeParams::default();
    let mut last = String::new();
    for attempt in 0..MAX_ATTEMPTS {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(u64::from(attempt));
        let candidate = match params {
            FamilyParams::CorridorLoop(p) => corridor_loop::corridor_loop(p, &mut rng),
            FamilyParams::Zigzag(p) => zigzag::zigzag(p, &mut rng),
            FamilyParams::Junctions(p) => junctions::junctions(p, &mut rng),
            FamilyParams::OpenRoom(p) => open_room::open_room(p, &mut rng),
            FamilyParams::Furnished(p) => furnished::furnished(p, &mut rng),
            FamilyParams::PolygonRoom(p) => polygon_room::polygon_room(p, &mut rng),
            FamilyParams::Mixed(p) => mixed::mixed(p, &mut rng),
        };
        let mut candidate = match candidate {
            Ok(c) => c,
            Err(why) => {
                last = why;
                continue;
            }
        };
        candidate.spec.name = name.to_owned();
        candidate.spec.source = Some(format!(
            "generated: family={family} seed={seed} params={} attempt={attempt}",
            params.describe()
        ));
        match validate(&candidate, &lattice) {
            Ok((world, drivability)) => {
                return Ok(Generated {
                    spec: candidate.spec,
                    world,
                    drivability,
                    attempt,
                });
            }
            Err(why) => last = why,
        }
    }
    Err(GenProblem::GaveUp {
        family: family.name(),
        seed,
        attempts: MAX_ATTEMPTS,
        last,
    }
    .into())
}

/// The validation of [`generate`], on any world: `Err` says what failed.
fn validate(c: &Candidate, lattice: &LatticeParams) -> Result<(World, Drivability), String> {
    let world = World::from_spec(c.spec.clone(), "generated").map_err(|e| e.to_string())?;
    let spawn = world.spawn();
    let clearance = world.clearance(spawn.x, spawn.y);
    let need = lattice.crash_distance + SPAWN_MARGIN;
    if clearance < need {
        return Err(format!(
            "spawn clearance {clearance:.3} m is below {need:.3} m"
        ));
    }
    let [x0, y0, x1, y1] = world.bounds();
    let range = (x1 - x0).hypot(y1 - y0) + 1.0;
    for i in 0..ENCLOSURE_RAYS {
        let a = TAU * i as f64 / ENCLOSURE_RAYS as f64;
        if world
            .cast_ray(spawn.x, spawn.y, a.cos(), a.sin(), range)
            .is_none()
        {
            return Err(format!(
                "a ray from the spawn at {:.1} degrees hits nothing: the world is open",
                a.to_degrees()
            ));
        }
    }
    if let Some((centre, min_clearance)) = &c.lane {
        for w in 0..centre.len() {
            let (a, b) = (centre[w], centre[(w + 1) % centre.len()]);
            let n = ((dist(a, b) / 0.05).ceil() as usize).max(1);
            for s in 0..n {
                let t = s as f64 / n as f64;
                let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
                let cl = world.clearance(x, y);
                if cl < *min_clearance {
                    return Err(format!(
                        "the lane narrows to {:.3} m at ({x:.2}, {y:.2})",
                        2.0 * cl
                    ));
                }
            }
        }
    }
    let d = Drivability::check(&world, lattice).map_err(|e| e.to_string())?;
    let r = d.report();
    if !r.enclosed {
        return Err("the free space around the spawn reaches the lattice's border".to_owned());
    }
    if !r.spawn_viable {
        return Err("the spawn pose is not in the viability kernel".to_owned());
    }
    Ok((world, d))
}
