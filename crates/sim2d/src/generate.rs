//! Procedural worlds: seven families of generated world files, each checked closed and
//! drivable ([`Drivability`]) before it is returned.
//!
//! [`generate`] is a pure function of its parameters and seed (ChaCha8). A candidate that
//! fails validation is regenerated from a derived stream of the same seed (stream = attempt
//! number, at most [`MAX_ATTEMPTS`]); the attempt is recorded in the file's `source`.

use std::f64::consts::{PI, TAU};
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

use crate::drivability::{Drivability, LatticeParams, Report};
use crate::error::{GenProblem, Result};
use crate::pose::Pose;
use crate::world::{
    BoxSpec, CircleSpec, PolygonSpec, PoseSpec, RectSpec, SpawnRegionSpec, World, WorldSpec,
};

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

/// One parameter of a family: its name, allowed range and default.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamInfo {
    /// The name (as in `--param name=value` and the manifest).
    pub name: &'static str,
    /// The smallest allowed value.
    pub min: f64,
    /// The largest allowed value.
    pub max: f64,
    /// The default.
    pub default: f64,
    /// Whether the value must be a whole number.
    pub integer: bool,
    /// What it means.
    pub doc: &'static str,
}

macro_rules! family_params {
    (
        $(#[doc = $sdoc:literal])*
        $name:ident {
            $(
                #[doc = $doc:literal]
                $field:ident : $kind:ident = $default:literal in [$min:literal, $max:literal],
            )*
        }
    ) => {
        $(#[doc = $sdoc])*
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct $name {
            $(
                #[doc = $doc]
                #[doc = concat!("Default ", stringify!($default), ", range [", stringify!($min), ", ", stringify!($max), "].")]
                pub $field: family_params!(@ty $kind),
            )*
        }

        impl Default for $name {
            fn default() -> Self {
                Self { $( $field: $default, )* }
            }
        }

        impl $name {
            /// Every parameter: name, range, default, meaning.
            pub const INFO: &'static [ParamInfo] = &[
                $(
                    ParamInfo {
                        name: stringify!($field),
                        min: $min as f64,
                        max: $max as f64,
                        default: $default as f64,
                        integer: family_params!(@int $kind),
                        doc: $doc,
                    },
                )*
            ];

            fn values(&self) -> Vec<f64> {
                vec![ $( self.$field as f64, )* ]
            }

            fn set_value(&mut self, name: &str, value: f64) {
                match name {
                    $( stringify!($field) => self.$field = value as family_params!(@ty $kind), )*
                    _ => {}
                }
            }
        }
    };
    (@ty real) => { f64 };
    (@ty count) => { u32 };
    (@int real) => { false };
    (@int count) => { true };
}

family_params! {
    /// Parameters of [`Family::CorridorLoop`].
    CorridorLoopParams {
        /// Lane width between the walls, metres.
        lane_width: real = 1.2 in [1.0, 2.0],
        /// The centre line fits in a square of about this side, metres.
        size: real = 8.0 in [5.0, 14.0],
        /// Corners of the centre line.
        corners: count = 7 in [4, 12],
        /// Smallest turn at a corner, degrees.
        min_turn_deg: real = 30.0 in [30.0, 135.0],
        /// Largest turn at a corner, degrees.
        max_turn_deg: real = 135.0 in [30.0, 135.0],
        /// Outer wall thickness, metres.
        wall: real = 0.15 in [0.05, 0.5],
    }
}

family_params! {
    /// Parameters of [`Family::Zigzag`].
    ZigzagParams {
        /// Lane width between the walls, metres.
        lane_width: real = 1.2 in [1.0, 2.0],
        /// Length of the long sides, metres.
        length: real = 10.0 in [5.0, 16.0],
        /// Distance between the long sides' base lines, metres.
        width: real = 6.0 in [3.0, 10.0],
        /// Typical zig height, metres (teeth vary by up to 15%).
        amplitude: real = 1.4 in [0.8, 2.5],
        /// Bend angle of the zig-zags, degrees: 45 or 90.
        bend_deg: count = 90 in [45, 90],
        /// Outer wall thickness, metres.
        wall: real = 0.15 in [0.05, 0.5],
    }
}

family_params! {
    /// Parameters of [`Family::Junctions`].
    JunctionsParams {
        /// Corridor width, metres.
        lane_width: real = 1.2 in [1.0, 2.0],
        /// Grid nodes across.
        cols: count = 4 in [2, 6],
        /// Grid nodes up.
        rows: count = 3 in [2, 6],
        /// Distance between neighbouring grid nodes, metres.
        pitch: real = 3.0 in [2.4, 5.0],
        /// Fraction of the grid links outside the spanning tree that are added (at least one).
        extra_links: real = 0.3 in [0.0, 1.0],
        /// Side of the square turning pocket at each dead end, metres.
        pocket: real = 1.8 in [1.5, 2.6],
        /// Outer wall thickness, metres (inner walls fill the space between corridors).
        wall: real = 0.3 in [0.15, 1.0],
    }
}

family_params! {
    /// Parameters of [`Family::OpenRoom`].
    OpenRoomParams {
        /// Room width (inside the walls), metres.
        width: real = 6.0 in [3.0, 8.0],
        /// Room height (inside the walls), metres.
        height: real = 6.0 in [3.0, 8.0],
        /// Cylinders to place (fewer if they do not fit).
        cylinders: count = 5 in [0, 16],
        /// Boxes to place (fewer if they do not fit).
        boxes: count = 3 in [0, 10],
        /// Smallest cylinder radius (boxes: half the shortest side), metres.
        radius_min: real = 0.1 in [0.1, 0.5],
        /// Largest cylinder radius (boxes: half the longest side), metres.
        radius_max: real = 0.5 in [0.1, 0.5],
        /// Smallest gap between two obstacles or an obstacle and a wall, metres.
        gap: real = 0.9 in [0.8, 2.0],
        /// Wall thickness, metres.
        wall: real = 0.15 in [0.05, 0.5],
    }
}

family_params! {
    /// Parameters of [`Family::Furnished`].
    FurnishedParams {
        /// Room width (inside the walls), metres.
        width: real = 6.0 in [3.5, 8.0],
        /// Room height (inside the walls), metres.
        height: real = 5.0 in [3.5, 8.0],
        /// Furniture pieces to place (fewer if they do not fit).
        pieces: count = 6 in [1, 12],
        /// Longest furniture side, metres (the other side is 0.3 to 1.0 m).
        piece_max: real = 1.8 in [0.6, 2.5],
        /// Thinnest wall, metres.
        wall_min: real = 0.2 in [0.1, 1.0],
        /// Thickest wall, metres.
        wall_max: real = 0.6 in [0.1, 1.0],
        /// Smallest gap between furniture and anything but the wall it stands against, metres.
        gap: real = 1.0 in [0.8, 2.0],
        /// 1: a partition wall with a door splits the room; 0: none.
        partition: count = 1 in [0, 1],
        /// Door width in the partition, metres.
        door: real = 1.4 in [1.2, 2.5],
    }
}

family_params! {
    /// Parameters of [`Family::PolygonRoom`].
    PolygonRoomParams {
        /// Largest distance from the centre to a corner, metres.
        radius: real = 3.5 in [2.5, 5.0],
        /// Corners of the room.
        corners: count = 9 in [5, 16],
        /// Corners lie between `radius x (1 - irregularity)` and `radius` from the centre.
        irregularity: real = 0.5 in [0.2, 0.6],
        /// Cylinders to place (fewer if they do not fit).
        cylinders: count = 1 in [0, 4],
        /// Smallest gap between a cylinder and anything else, metres.
        gap: real = 0.9 in [0.8, 2.0],
        /// Wall thickness, metres.
        wall: real = 0.2 in [0.1, 0.5],
    }
}

family_params! {
    /// Parameters of [`Family::Mixed`].
    MixedParams {
        /// Room width, metres.
        room_width: real = 5.0 in [3.5, 7.0],
        /// Room height, metres.
        room_height: real = 4.0 in [3.5, 7.0],
        /// Corridor width, metres.
        lane_width: real = 1.2 in [1.0, 2.0],
        /// How far the corridor loop may reach out from the room, metres.
        reach: real = 3.0 in [1.0, 5.0],
        /// Cylinders in the room (fewer if they do not fit).
        cylinders: count = 2 in [0, 6],
        /// 1: a dead-end branch with a turning pocket; 0: none.
        dead_end: count = 1 in [0, 1],
        /// Side of the dead end's turning pocket, metres.
        pocket: real = 1.8 in [1.5, 2.6],
        /// Smallest gap between a cylinder and anything else, metres.
        gap: real = 0.9 in [0.8, 2.0],
        /// Outer wall thickness, metres.
        wall: real = 0.3 in [0.15, 1.0],
    }
}

/// The parameters of one family (the variant says which).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FamilyParams {
    /// [`Family::CorridorLoop`].
    CorridorLoop(CorridorLoopParams),
    /// [`Family::Zigzag`].
    Zigzag(ZigzagParams),
    /// [`Family::Junctions`].
    Junctions(JunctionsParams),
    /// [`Family::OpenRoom`].
    OpenRoom(OpenRoomParams),
    /// [`Family::Furnished`].
    Furnished(FurnishedParams),
    /// [`Family::PolygonRoom`].
    PolygonRoom(PolygonRoomParams),
    /// [`Family::Mixed`].
    Mixed(MixedParams),
}

impl FamilyParams {
    /// The defaults of `family`.
    #[must_use]
    pub fn defaults(family: Family) -> Self {
        match family {
            Family::CorridorLoop => Self::CorridorLoop(CorridorLoopParams::default()),
            Family::Zigzag => Self::Zigzag(ZigzagParams::default()),
            Family::Junctions => Self::Junctions(JunctionsParams::default()),
            Family::OpenRoom => Self::OpenRoom(OpenRoomParams::default()),
            Family::Furnished => Self::Furnished(FurnishedParams::default()),
            Family::PolygonRoom => Self::PolygonRoom(PolygonRoomParams::default()),
            Family::Mixed => Self::Mixed(MixedParams::default()),
        }
    }

    /// Which family.
    #[must_use]
    pub fn family(&self) -> Family {
        match self {
            Self::CorridorLoop(_) => Family::CorridorLoop,
            Self::Zigzag(_) => Family::Zigzag,
            Self::Junctions(_) => Family::Junctions,
            Self::OpenRoom(_) => Family::OpenRoom,
            Self::Furnished(_) => Family::Furnished,
            Self::PolygonRoom(_) => Family::PolygonRoom,
            Self::Mixed(_) => Family::Mixed,
        }
    }

    /// Every parameter with its current value, in the family's order.
    #[must_use]
    pub fn values(&self) -> Vec<(&'static str, f64)> {
        let values = match self {
            Self::CorridorLoop(p) => p.values(),
            Self::Zigzag(p) => p.values(),
            Self::Junctions(p) => p.values(),
            Self::OpenRoom(p) => p.values(),
            Self::Furnished(p) => p.values(),
            Self::PolygonRoom(p) => p.values(),
            Self::Mixed(p) => p.values(),
        };
        self.family()
            .params_info()
            .iter()
            .map(|i| i.name)
            .zip(values)
            .collect()
    }

    /// `name=value` pairs joined by commas, every parameter (defaults included).
    #[must_use]
    pub fn describe(&self) -> String {
        self.values()
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(",")
    }

    /// Sets one parameter, checking its name, range and (for counts) that it is whole.
    ///
    /// # Errors
    /// [`GenProblem::UnknownParam`], [`GenProblem::BadValue`] or [`GenProblem::OutOfRange`].
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), GenProblem> {
        let family = self.family();
        let info = family
            .params_info()
            .iter()
            .find(|i| i.name == name)
            .ok_or_else(|| GenProblem::UnknownParam {
                family: family.name(),
                name: name.to_owned(),
                known: family
                    .params_info()
                    .iter()
                    .map(|i| i.name)
                    .collect::<Vec<_>>()
                    .join(", "),
            })?;
        if info.integer && value.fract() != 0.0 {
            return Err(GenProblem::BadValue {
                family: family.name(),
                name: info.name,
                value: value.to_string(),
                expected: "a whole number",
            });
        }
        if !(value.is_finite() && (info.min..=info.max).contains(&value)) {
            return Err(GenProblem::OutOfRange {
                family: family.name(),
                name: info.name,
                value,
                min: info.min,
                max: info.max,
            });
        }
        match self {
            Self::CorridorLoop(p) => p.set_value(name, value),
            Self::Zigzag(p) => p.set_value(name, value),
            Self::Junctions(p) => p.set_value(name, value),
            Self::OpenRoom(p) => p.set_value(name, value),
            Self::Furnished(p) => p.set_value(name, value),
            Self::PolygonRoom(p) => p.set_value(name, value),
            Self::Mixed(p) => p.set_value(name, value),
        }
        Ok(())
    }

    /// [`FamilyParams::set`] from text (`"1.2"`).
    ///
    /// # Errors
    /// As [`FamilyParams::set`]; [`GenProblem::BadValue`] when the text is not a number.
    pub fn set_str(&mut self, name: &str, value: &str) -> Result<(), GenProblem> {
        let family = self.family();
        let parsed = value.trim().parse::<f64>().ok().filter(|v| v.is_finite());
        match parsed {
            Some(v) => self.set(name, v),
            None => {
                // Name errors first, so `--param typo=x` says the name is unknown.
                let info = family.params_info().iter().find(|i| i.name == name);
                match info {
                    None => self.set(name, 0.0),
                    Some(info) => Err(GenProblem::BadValue {
                        family: family.name(),
                        name: info.name,
                        value: value.to_owned(),
                        expected: if info.integer {
                            "a whole number"
                        } else {
                            "a number"
                        },
                    }),
                }
            }
        }
    }

    /// Checks every range (fields are public, so they may have been set directly) and the
    /// constraints between parameters.
    ///
    /// # Errors
    /// [`GenProblem::OutOfRange`], [`GenProblem::BadValue`] or [`GenProblem::Infeasible`]
    /// naming the parameter.
    pub fn validate(&self) -> Result<(), GenProblem> {
        let family = self.family();
        for (name, value) in self.values() {
            let mut copy = *self;
            copy.set(name, value)?;
        }
        let infeasible = |name: &'static str, reason: String| {
            Err(GenProblem::Infeasible {
                family: family.name(),
                name,
                reason,
            })
        };
        match self {
            Self::CorridorLoop(p) => {
                if p.min_turn_deg > p.max_turn_deg {
                    return infeasible(
                        "min_turn_deg",
                        format!(
                            "{} is above max_turn_deg = {}",
                            p.min_turn_deg, p.max_turn_deg
                        ),
                    );
                }
                if f64::from(p.corners) * p.max_turn_deg < 360.0 + 1.0 {
                    return infeasible(
                        "corners",
                        format!(
                            "{} corners of at most {} degrees cannot close a loop (need corners x max_turn_deg > 360)",
                            p.corners, p.max_turn_deg
                        ),
                    );
                }
                if p.size < 3.5 * p.lane_width {
                    return infeasible(
                        "size",
                        format!(
                            "{} m is too small for lane_width {} m (need size >= 3.5 x lane_width = {} m)",
                            p.size,
                            p.lane_width,
                            3.5 * p.lane_width
                        ),
                    );
                }
            }
            Self::Zigzag(p) => {
                if p.bend_deg != 45 && p.bend_deg != 90 {
                    return infeasible("bend_deg", format!("must be 45 or 90, got {}", p.bend_deg));
                }
                let need = zigzag_min_amplitude(p);
                if p.amplitude < need {
                    return infeasible(
                        "amplitude",
                        format!(
                            "{} m gives zig segments too short for lane_width {} m (need amplitude >= {need:.3} m)",
                            p.amplitude, p.lane_width
                        ),
                    );
                }
                let need = p.lane_width + 2.4 * p.amplitude + 0.4;
                if p.width < need {
                    return infeasible(
                        "width",
                        format!(
                            "{} m leaves no island between the long sides (need width >= lane_width + 2.4 x amplitude + 0.4 = {need:.3} m)",
                            p.width
                        ),
                    );
                }
                let need = 2.0 * zig_lead(p) + zig_per_tooth(p) * p.amplitude;
                if p.length < need {
                    return infeasible(
                        "length",
                        format!(
                            "{} m has room for less than one tooth (need length >= {need:.3} m: two leads of 0.75 x lane_width + 0.3 and one tooth)",
                            p.length
                        ),
                    );
                }
            }
            Self::Junctions(p) => {
                let need = p.pocket.max(p.lane_width) + 0.3;
                if p.pitch < need {
                    return infeasible(
                        "pitch",
                        format!(
                            "{} m leaves no wall between neighbouring pockets (need pitch >= max(pocket, lane_width) + 0.3 = {need} m)",
                            p.pitch
                        ),
                    );
                }
            }
            Self::OpenRoom(p) => {
                if p.radius_min > p.radius_max {
                    return infeasible(
                        "radius_min",
                        format!("{} is above radius_max = {}", p.radius_min, p.radius_max),
                    );
                }
            }
            Self::Furnished(p) => {
                if p.wall_min > p.wall_max {
                    return infeasible(
                        "wall_min",
                        format!("{} is above wall_max = {}", p.wall_min, p.wall_max),
                    );
                }
                if p.partition == 1 && p.door + 0.6 > p.height {
                    return infeasible(
                        "door",
                        format!(
                            "{} m does not fit in height {} m (need door <= height - 0.6)",
                            p.door, p.height
                        ),
                    );
                }
            }
            Self::PolygonRoom(_) => {}
            Self::Mixed(p) => {
                if p.room_height < 2.0 * p.lane_width + 0.6 {
                    return infeasible(
                        "room_height",
                        format!(
                            "{} m is too low for two doors of lane_width {} m (need >= 2 x lane_width + 0.6)",
                            p.room_height, p.lane_width
                        ),
                    );
                }
            }
        }
        Ok(())
    }
}

/// The smallest zig amplitude whose segments outlast the lane's corner offsets.
fn zigzag_min_amplitude(p: &ZigzagParams) -> f64 {
    // The shortest tooth's run is about 0.75 of the amplitude. With 90-degree bends a zig
    // segment of run `a` is `a sqrt 2` long and must exceed its two corners' miters (half the
    // lane each) plus 0.2 m of straight; with 45-degree bends the shortest segment is a flat of
    // length `a`, and the miters are `lane/2 tan(22.5 deg)` each.
    // Below 1.4 m, the S-bends of 90-degree teeth in a 1 m lane are too quick for the robot's
    // 0.5 m turning radius (found with the drivability check: 0 of 6 seeds at 1.3 m, 6 of 6 at
    // 1.4 m).
    if p.bend_deg == 45 {
        (p.lane_width * (PI / 8.0).tan() + 0.2) / 0.75
    } else {
        ((p.lane_width + 0.2) / (0.75 * std::f64::consts::SQRT_2)).max(1.4)
    }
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
            FamilyParams::CorridorLoop(p) => corridor_loop(p, &mut rng),
            FamilyParams::Zigzag(p) => zigzag(p, &mut rng),
            FamilyParams::Junctions(p) => junctions(p, &mut rng),
            FamilyParams::OpenRoom(p) => open_room(p, &mut rng),
            FamilyParams::Furnished(p) => furnished(p, &mut rng),
            FamilyParams::PolygonRoom(p) => polygon_room(p, &mut rng),
            FamilyParams::Mixed(p) => mixed(p, &mut rng),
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

// ---------------------------------------------------------------------------------------------
// Geometry helpers.

type P = [f64; 2];

/// One generated world before validation, with an optional lane check: every point of the
/// closed centre line must have at least this clearance.
struct Candidate {
    spec: WorldSpec,
    lane: Option<(Vec<P>, f64)>,
}

/// Rounds to 0.1 mm so files are short and exact.
fn r4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

fn dist(a: P, b: P) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn cross(o: P, a: P, b: P) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn signed_area(pts: &[P]) -> f64 {
    let n = pts.len();
    0.5 * (0..n)
        .map(|i| pts[i][0] * pts[(i + 1) % n][1] - pts[(i + 1) % n][0] * pts[i][1])
        .sum::<f64>()
}

/// Signed turn at each corner of a closed polyline, radians (left positive).
fn turns(pts: &[P]) -> Vec<f64> {
    let n = pts.len();
    (0..n)
        .map(|i| {
            let (a, b, c) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
            let h0 = (b[1] - a[1]).atan2(b[0] - a[0]);
            let h1 = (c[1] - b[1]).atan2(c[0] - b[0]);
            crate::pose::wrap_angle(h1 - h0)
        })
        .collect()
}

/// The miter offset of a closed counter-clockwise polygon by `d` (outward when positive), or
/// `None` when an offset edge would reverse or vanish.
fn offset(pts: &[P], d: f64) -> Option<Vec<P>> {
    let n = pts.len();
    let normal = |a: P, b: P| {
        let l = dist(a, b);
        [(b[1] - a[1]) / l, -(b[0] - a[0]) / l]
    };
    let out: Vec<P> = (0..n)
        .map(|i| {
            let (a, b, c) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
            let (n1, n2) = (normal(a, b), normal(b, c));
            let k = d / (1.0 + n1[0] * n2[0] + n1[1] * n2[1]);
            [b[0] + k * (n1[0] + n2[0]), b[1] + k * (n1[1] + n2[1])]
        })
        .collect();
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        let (p, q) = (out[i], out[(i + 1) % n]);
        let dot = (b[0] - a[0]) * (q[0] - p[0]) + (b[1] - a[1]) * (q[1] - p[1]);
        if dot <= 0.0 || dist(p, q) < 0.05 {
            return None;
        }
    }
    Some(out)
}

fn point_segment_distance(p: P, a: P, b: P) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * dx, a[1] + t * dy])
}

/// Whether `p` is inside the polygon (even-odd rule).
fn inside(p: P, poly: &[P]) -> bool {
    let n = poly.len();
    let mut c = false;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0])
        {
            c = !c;
        }
    }
    c
}

/// Distance from `p` to a polygon's outline (0 inside).
fn point_polygon_distance(p: P, poly: &[P]) -> f64 {
    if inside(p, poly) {
        return 0.0;
    }
    let n = poly.len();
    (0..n)
        .map(|i| point_segment_distance(p, poly[i], poly[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

/// A placed obstacle for gap tests.
#[derive(Clone, Debug)]
enum Shape {
    Circle(P, f64),
    /// A polygon, convex or not (distances are exact for any simple polygon).
    Poly(Vec<P>),
}

fn segments_cross(a: P, b: P, c: P, d: P) -> bool {
    let (d1, d2) = (cross(c, d, a), cross(c, d, b));
    let (d3, d4) = (cross(a, b, c), cross(a, b, d));
    (d1 > 0.0) != (d2 > 0.0) && (d3 > 0.0) != (d4 > 0.0)
}

/// Surface-to-surface distance (0 when they overlap).
fn gap(a: &Shape, b: &Shape) -> f64 {
    match (a, b) {
        (Shape::Circle(c1, r1), Shape::Circle(c2, r2)) => (dist(*c1, *c2) - r1 - r2).max(0.0),
        (Shape::Circle(c, r), Shape::Poly(p)) | (Shape::Poly(p), Shape::Circle(c, r)) => {
            (point_polygon_distance(*c, p) - r).max(0.0)
        }
        (Shape::Poly(p), Shape::Poly(q)) => {
            let (n, m) = (p.len(), q.len());
            for i in 0..n {
                for j in 0..m {
                    if segments_cross(p[i], p[(i + 1) % n], q[j], q[(j + 1) % m]) {
                        return 0.0;
                    }
                }
            }
            let a = p.iter().map(|&v| point_polygon_distance(v, q));
            let b = q.iter().map(|&v| point_polygon_distance(v, p));
            a.chain(b).fold(f64::INFINITY, f64::min)
        }
    }
}

/// The corners of a rectangle (counter-clockwise).
fn rect_corners(c: P, length: f64, thickness: f64, yaw: f64) -> Vec<P> {
    let (s, co) = yaw.sin_cos();
    let (hl, ht) = (0.5 * length, 0.5 * thickness);
    [(-hl, -ht), (hl, -ht), (hl, ht), (-hl, ht)]
        .iter()
        .map(|&(u, v)| [c[0] + co * u - s * v, c[1] + s * u + co * v])
        .collect()
}

/// An axis-aligned rectangle `[x0, y0, x1, y1]`.
type Rect = [f64; 4];

fn rect_poly(r: Rect) -> Vec<P> {
    vec![[r[0], r[1]], [r[2], r[1]], [r[2], r[3]], [r[0], r[3]]]
}

fn spec_box(name: String, c: P, length: f64, thickness: f64, yaw: f64) -> BoxSpec {
    BoxSpec {
        name: Some(name),
        cx: r4(c[0]),
        cy: r4(c[1]),
        length: r4(length),
        thickness: r4(thickness),
        yaw: r4(yaw),
    }
}

fn spec_circle(name: String, c: P, r: f64) -> CircleSpec {
    CircleSpec {
        name: Some(name),
        cx: r4(c[0]),
        cy: r4(c[1]),
        r: r4(r),
    }
}

fn spec_polygon(name: String, pts: &[P]) -> PolygonSpec {
    PolygonSpec {
        name: Some(name),
        points: pts.iter().map(|p| [r4(p[0]), r4(p[1])]).collect(),
    }
}

fn spawn_spec(p: Pose) -> PoseSpec {
    PoseSpec {
        x: r4(p.x),
        y: r4(p.y),
        yaw: r4(crate::pose::wrap_angle(p.yaw)),
    }
}

fn region_spec(r: Rect) -> SpawnRegionSpec {
    SpawnRegionSpec {
        rect: Some(RectSpec {
            xmin: r4(r[0]),
            ymin: r4(r[1]),
            xmax: r4(r[2]),
            ymax: r4(r[3]),
        }),
        disc: None,
        yaw_range: Some([-PI, PI]),
    }
}

fn bounds_of(pts: &[P]) -> Rect {
    pts.iter().fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, p| {
            [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ]
        },
    )
}

/// The walls of a closed lane around `centre` (counter-clockwise): the inner island as one
/// polygon, the outer wall as one quadrilateral per edge (mitered, so they meet exactly).
/// Spawn at the middle of the longest edge, heading along it.
fn lane_loop(centre: &[P], lane: f64, wall: f64) -> Result<Candidate, String> {
    let island = offset(centre, -0.5 * lane).ok_or("the island's outline folds")?;
    let inner = offset(centre, 0.5 * lane).ok_or("the outer wall's face folds")?;
    let outer = offset(centre, 0.5 * lane + wall).ok_or("the outer wall folds")?;
    let n = centre.len();
    let mut spec = WorldSpec {
        polygons: vec![spec_polygon("island".to_owned(), &island)],
        ..WorldSpec::default()
    };
    for i in 0..n {
        let j = (i + 1) % n;
        spec.polygons.push(spec_polygon(
            format!("wall_{}", i + 1),
            &[inner[i], inner[j], outer[j], outer[i]],
        ));
    }
    let longest = (0..n)
        .max_by(|&a, &b| {
            dist(centre[a], centre[(a + 1) % n]).total_cmp(&dist(centre[b], centre[(b + 1) % n]))
        })
        .expect("a loop has edges");
    let (a, b) = (centre[longest], centre[(longest + 1) % n]);
    let spawn = Pose::new(
        0.5 * (a[0] + b[0]),
        0.5 * (a[1] + b[1]),
        (b[1] - a[1]).atan2(b[0] - a[0]),
    );
    spec.spawn = Some(spawn_spec(spawn));
    spec.spawn_region = Some(region_spec(bounds_of(&inner)));
    Ok(Candidate {
        spec,
        lane: Some((centre.to_vec(), 0.5 * lane - 0.02)),
    })
}

/// Turn limits and edge lengths of a lane's centre line: every |turn| in `[lo, hi]`, and each
/// edge longer than the miters at its two ends plus `straight`.
fn lane_shape_ok(centre: &[P], lane: f64, lo: f64, hi: f64, straight: f64) -> bool {
    let t = turns(centre);
    let n = centre.len();
    t.iter().all(|a| (lo..=hi).contains(&a.abs()))
        && (0..n).all(|i| {
            let j = (i + 1) % n;
            let miter = 0.5 * lane * ((0.5 * t[i].abs()).tan() + (0.5 * t[j].abs()).tan());
            dist(centre[i], centre[j]) >= miter + straight
        })
}

// ---------------------------------------------------------------------------------------------
// The families.

fn corridor_loop(p: &CorridorLoopParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let n = p.corners as usize;
    let (lo, hi) = (p.min_turn_deg.to_radians(), p.max_turn_deg.to_radians());
    let radius = 0.5 * p.size;
    for _ in 0..20_000 {
        let phase = rng.random_range(0.0..TAU);
        let pts: Vec<P> = (0..n)
            .map(|i| {
                let a = phase + (i as f64 + rng.random_range(-0.35..0.35)) * TAU / n as f64;
                let r = radius * rng.random_range(0.45..1.0);
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        if signed_area(&pts) > 0.0 && lane_shape_ok(&pts, p.lane_width, lo, hi, 0.4) {
            return lane_loop(&pts, p.lane_width, p.wall);
        }
    }
    Err("no centre line met the turn limits in 20000 draws".to_owned())
}

/// The straight run at each end of a zig-zag side, so the loop's corners are 90 degrees and
/// the first bend 45.
fn zig_lead(p: &ZigzagParams) -> f64 {
    0.75 * p.lane_width + 0.3
}

/// The run of one zig-zag tooth in units of its height: a 90-degree tooth rises and falls;
/// a 45-degree tooth also has a flat top and a flat gap.
fn zig_per_tooth(p: &ZigzagParams) -> f64 {
    if p.bend_deg == 90 { 2.0 } else { 4.0 }
}

/// One zig-zag side from `(0, 0)` to `(length, 0)`: a straight lead, teeth toward +y when
/// `up`, a straight lead.
fn zig_side(p: &ZigzagParams, up: bool, rng: &mut ChaCha8Rng) -> Vec<P> {
    let sign = if up { 1.0 } else { -1.0 };
    let lead = zig_lead(p);
    let per_tooth = zig_per_tooth(p);
    let span = p.length - 2.0 * lead;
    let teeth = ((span / (per_tooth * p.amplitude)).floor() as usize).max(1);
    let weights: Vec<f64> = (0..teeth).map(|_| rng.random_range(0.85..1.15)).collect();
    let total: f64 = weights.iter().sum();
    let mut pts = vec![[0.0, 0.0], [lead, 0.0]];
    let mut x = lead;
    for w in weights {
        let a = span * w / total / per_tooth;
        if p.bend_deg == 90 {
            pts.push([x + a, sign * a]);
            pts.push([x + 2.0 * a, 0.0]);
        } else {
            pts.push([x + a, sign * a]);
            pts.push([x + 2.0 * a, sign * a]);
            pts.push([x + 3.0 * a, 0.0]);
            pts.push([x + 4.0 * a, 0.0]);
        }
        x += per_tooth * a;
    }
    pts.push([p.length, 0.0]);
    pts
}

fn zigzag(p: &ZigzagParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let bottom = zig_side(p, rng.random_bool(0.5), rng);
    let top = zig_side(p, rng.random_bool(0.5), rng);
    // Bottom side left to right at y = 0; top side right to left at y = width.
    let mut centre: Vec<P> = bottom;
    let top_pts: Vec<P> = top
        .iter()
        .map(|q| [p.length - q[0], p.width - q[1]])
        .collect();
    centre.extend(top_pts);
    // Drop the duplicated closing point and any collinear corner.
    centre.dedup_by(|a, b| dist(*a, *b) < 1e-9);
    if dist(centre[0], centre[centre.len() - 1]) < 1e-9 {
        centre.pop();
    }
    let mut k = 0;
    while k < centre.len() {
        let n = centre.len();
        let (a, b, c) = (centre[(k + n - 1) % n], centre[k], centre[(k + 1) % n]);
        if cross(a, b, c).abs() < 1e-9 {
            centre.remove(k);
        } else {
            k += 1;
        }
    }
    let centre: Vec<P> = centre
        .iter()
        .map(|q| [q[0] - 0.5 * p.length, q[1] - 0.5 * p.width])
        .collect();
    if !lane_shape_ok(&centre, p.lane_width, 0.7, 2.4, 0.2) {
        return Err("a zig segment is shorter than its corners need".to_owned());
    }
    lane_loop(&centre, p.lane_width, p.wall)
}

/// Boxes filling the complement of `free` (axis-aligned rectangles) inside their bounding
/// box grown by `wall`: a grid on every rectangle edge, blocked cells merged into row runs,
/// equal runs of consecutive rows merged into one box.
fn walls_around(free: &[Rect], wall: f64) -> Vec<BoxSpec> {
    let bb = free.iter().fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, r| {
            [
                b[0].min(r[0]),
                b[1].min(r[1]),
                b[2].max(r[2]),
                b[3].max(r[3]),
            ]
        },
    );
    let outer = [bb[0] - wall, bb[1] - wall, bb[2] + wall, bb[3] + wall];
    let mut xs: Vec<f64> = free.iter().flat_map(|r| [r[0], r[2]]).collect();
    let mut ys: Vec<f64> = free.iter().flat_map(|r| [r[1], r[3]]).collect();
    xs.extend([outer[0], outer[2]]);
    ys.extend([outer[1], outer[3]]);
    for v in [&mut xs, &mut ys] {
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    }
    let is_free = |x: f64, y: f64| {
        free.iter()
            .any(|r| x > r[0] && x < r[2] && y > r[1] && y < r[3])
    };
    // Row runs of blocked cells: (x0, x1) per row.
    let mut done: Vec<Rect> = Vec::new();
    let mut open: Vec<Rect> = Vec::new(); // runs still growing upward
    for j in 0..ys.len() - 1 {
        let yc = 0.5 * (ys[j] + ys[j + 1]);
        let mut runs: Vec<(f64, f64)> = Vec::new();
        for i in 0..xs.len() - 1 {
            let xc = 0.5 * (xs[i] + xs[i + 1]);
            if !is_free(xc, yc) {
                match runs.last_mut() {
                    Some(r) if (r.1 - xs[i]).abs() < 1e-9 => r.1 = xs[i + 1],
                    _ => runs.push((xs[i], xs[i + 1])),
                }
            }
        }
        let mut next: Vec<Rect> = Vec::new();
        for (x0, x1) in runs {
            if let Some(k) = open
                .iter()
                .position(|r| (r[0] - x0).abs() < 1e-9 && (r[2] - x1).abs() < 1e-9)
            {
                let mut r = open.swap_remove(k);
                r[3] = ys[j + 1];
                next.push(r);
            } else {
                next.push([x0, ys[j], x1, ys[j + 1]]);
            }
        }
        done.append(&mut open);
        open = next;
    }
    done.append(&mut open);
    done.sort_by(|a, b| a[1].total_cmp(&b[1]).then(a[0].total_cmp(&b[0])));
    done.iter()
        .enumerate()
        .map(|(i, r)| {
            spec_box(
                format!("wall_{}", i + 1),
                [0.5 * (r[0] + r[2]), 0.5 * (r[1] + r[3])],
                r[2] - r[0],
                r[3] - r[1],
                0.0,
            )
        })
        .collect()
}

fn junctions(p: &JunctionsParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let (cols, rows) = (p.cols as usize, p.rows as usize);
    let node = |c: usize, r: usize| r * cols + c;
    // All grid links, then a random spanning tree (randomised Kruskal) plus extra links.
    let mut links: Vec<(usize, usize)> = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            if c + 1 < cols {
                links.push((node(c, r), node(c + 1, r)));
            }
            if r + 1 < rows {
                links.push((node(c, r), node(c, r + 1)));
            }
        }
    }
    for i in (1..links.len()).rev() {
        let j = rng.random_range(0..=i);
        links.swap(i, j);
    }
    let mut parent: Vec<usize> = (0..cols * rows).collect();
    fn find(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    let mut chosen = Vec::new();
    let mut spare = Vec::new();
    for &(a, b) in &links {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra == rb {
            spare.push((a, b));
        } else {
            parent[ra] = rb;
            chosen.push((a, b));
        }
    }
    // At least one extra link, so the network has a loop to drive around (the lattice finds
    // no viable circling in a pocket below about 2.6 m).
    let before = chosen.len();
    for &l in &spare {
        if rng.random_bool(p.extra_links) {
            chosen.push(l);
        }
    }
    if chosen.len() == before && !spare.is_empty() {
        chosen.push(spare[0]);
    }
    let mut degree = vec![0_usize; cols * rows];
    for &(a, b) in &chosen {
        degree[a] += 1;
        degree[b] += 1;
    }
    let pos = |v: usize| [(v % cols) as f64 * p.pitch, (v / cols) as f64 * p.pitch];
    let hl = 0.5 * p.lane_width;
    let mut free: Vec<Rect> = Vec::new();
    for &(a, b) in &chosen {
        let (pa, pb) = (pos(a), pos(b));
        free.push([
            pa[0].min(pb[0]) - hl,
            pa[1].min(pb[1]) - hl,
            pa[0].max(pb[0]) + hl,
            pa[1].max(pb[1]) + hl,
        ]);
    }
    for (v, &d) in degree.iter().enumerate() {
        if d == 1 {
            let c = pos(v);
            let h = 0.5 * p.pocket;
            free.push([c[0] - h, c[1] - h, c[0] + h, c[1] + h]);
        }
    }
    let boxes = walls_around(&free, p.wall);
    // Spawn: the middle of a random link, heading along it.
    let (a, b) = chosen[rng.random_range(0..chosen.len())];
    let (pa, pb) = (pos(a), pos(b));
    let spawn = Pose::new(
        0.5 * (pa[0] + pb[0]),
        0.5 * (pa[1] + pb[1]),
        (pb[1] - pa[1]).atan2(pb[0] - pa[0]),
    );
    let [x0, y0, x1, y1] = bounds_of(&free.iter().flat_map(|&r| rect_poly(r)).collect::<Vec<_>>());
    Ok(Candidate {
        spec: WorldSpec {
            spawn: Some(spawn_spec(spawn)),
            spawn_region: Some(region_spec([x0, y0, x1, y1])),
            boxes,
            ..WorldSpec::default()
        },
        lane: None,
    })
}

/// The four walls of an axis-aligned room `[0, w] x [0, h]` (inner faces), each of its own
/// thickness (south, east, north, west), overlapping at the corners.
fn room_walls(w: f64, h: f64, t: [f64; 4]) -> (Vec<BoxSpec>, Vec<Shape>) {
    let [s, e, n, wt] = t;
    let rects: [Rect; 4] = [
        [-wt, -s, w + e, 0.0],
        [w, -s, w + e, h + n],
        [-wt, h, w + e, h + n],
        [-wt, -s, 0.0, h + n],
    ];
    let names = ["south", "east", "north", "west"];
    let boxes = rects
        .iter()
        .zip(names)
        .map(|(r, name)| {
            spec_box(
                name.to_owned(),
                [0.5 * (r[0] + r[2]), 0.5 * (r[1] + r[3])],
                r[2] - r[0],
                r[3] - r[1],
                0.0,
            )
        })
        .collect();
    (
        boxes,
        rects.iter().map(|&r| Shape::Poly(rect_poly(r))).collect(),
    )
}

/// The pose of the largest clearance among `tries` random points of `area` accepted by
/// `accept`, with a random heading; clearance measured to `shapes`.
fn roomy_spawn(
    area: Rect,
    shapes: &[Shape],
    accept: impl Fn(P) -> bool,
    tries: usize,
    rng: &mut ChaCha8Rng,
) -> Option<Pose> {
    let mut best: Option<(f64, P)> = None;
    for _ in 0..tries {
        let q = [
            rng.random_range(area[0]..area[2]),
            rng.random_range(area[1]..area[3]),
        ];
        if !accept(q) {
            continue;
        }
        let probe = Shape::Circle(q, 0.0);
        let c = shapes
            .iter()
            .map(|s| gap(&probe, s))
            .fold(f64::INFINITY, f64::min);
        if best.is_none_or(|(b, _)| c > b) {
            best = Some((c, q));
        }
    }
    best.map(|(_, q)| Pose::new(q[0], q[1], rng.random_range(-PI..PI)))
}

/// Places up to `count` obstacles drawn by `draw`, each at least `min_gap` from every shape
/// in `shapes` (which grows), at most 400 draws per obstacle.
fn scatter(
    count: u32,
    min_gap: f64,
    shapes: &mut Vec<Shape>,
    rng: &mut ChaCha8Rng,
    mut draw: impl FnMut(&mut ChaCha8Rng) -> Shape,
) -> Vec<Shape> {
    let mut placed = Vec::new();
    for _ in 0..count {
        for _ in 0..400 {
            let s = draw(rng);
            if shapes.iter().all(|o| gap(&s, o) >= min_gap) {
                shapes.push(s.clone());
                placed.push(s);
                break;
            }
        }
    }
    placed
}

fn open_room(p: &OpenRoomParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let (w, h) = (p.width, p.height);
    let (boxes, mut shapes) = room_walls(w, h, [p.wall; 4]);
    let mut spec = WorldSpec {
        boxes,
        ..WorldSpec::default()
    };
    let (rmin, rmax) = (p.radius_min, p.radius_max);
    let rnd = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| {
        if hi > lo {
            rng.random_range(lo..hi)
        } else {
            lo
        }
    };
    let cylinders = scatter(p.cylinders, p.gap, &mut shapes, rng, |rng| {
        let r = rnd(rng, rmin, rmax);
        Shape::Circle([rnd(rng, r, w - r), rnd(rng, r, h - r)], r)
    });
    let obstacles = scatter(p.boxes, p.gap, &mut shapes, rng, |rng| {
        let (a, b) = (2.0 * rnd(rng, rmin, rmax), 2.0 * rnd(rng, rmin, rmax));
        let c = [rnd(rng, 0.0, w), rnd(rng, 0.0, h)];
        Shape::Poly(rect_corners(c, a, b, rng.random_range(0.0..PI)))
    });
    for (i, s) in cylinders.iter().enumerate() {
        if let Shape::Circle(c, r) = s {
            spec.circles
                .push(spec_circle(format!("cylinder_{}", i + 1), *c, *r));
        }
    }
    for (i, s) in obstacles.iter().enumerate() {
        if let Shape::Poly(q) = s {
            spec.polygons
                .push(spec_polygon(format!("box_{}", i + 1), q));
        }
    }
    let spawn =
        roomy_spawn([0.0, 0.0, w, h], &shapes, |_| true, 64, rng).ok_or("no spawn point found")?;
    spec.spawn = Some(spawn_spec(spawn));
    spec.spawn_region = Some(region_spec([0.2, 0.2, w - 0.2, h - 0.2]));
    Ok(Candidate { spec, lane: None })
}

fn furnished(p: &FurnishedParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let (w, h) = (p.width, p.height);
    let mut thick = || {
        if p.wall_max > p.wall_min {
            rng.random_range(p.wall_min..p.wall_max)
        } else {
            p.wall_min
        }
    };
    let t = [thick(), thick(), thick(), thick()];
    let (mut boxes, walls) = room_walls(w, h, t);
    let mut shapes = walls.clone();
    if p.partition == 1 {
        let pt = if p.wall_max > p.wall_min {
            rng.random_range(p.wall_min..p.wall_max)
        } else {
            p.wall_min
        };
        let x = rng.random_range(0.35..0.65) * w;
        let dc = rng.random_range(0.3 + 0.5 * p.door..h - 0.3 - 0.5 * p.door);
        let (d0, d1) = (dc - 0.5 * p.door, dc + 0.5 * p.door);
        for (k, (y0, y1)) in [(0.0, d0), (d1, h)].into_iter().enumerate() {
            let r = [x - 0.5 * pt, y0, x + 0.5 * pt, y1];
            boxes.push(spec_box(
                format!("partition_{}", k + 1),
                [x, 0.5 * (y0 + y1)],
                pt,
                y1 - y0,
                0.0,
            ));
            shapes.push(Shape::Poly(rect_poly(r)));
        }
    }
    // Furniture: against a wall (flush, touching only it) or free-standing at any heading.
    let piece_max = p.piece_max;
    let mut pieces: Vec<(P, f64, f64, f64)> = Vec::new();
    for _ in 0..p.pieces {
        for _ in 0..400 {
            let length = rng.random_range(0.5_f64.min(piece_max)..=piece_max);
            let depth = rng.random_range(0.3..1.0_f64).min(length);
            let (c, yaw, flush) = if rng.random_bool(0.6) {
                let side = rng.random_range(0..4);
                let along = |span: f64, rng: &mut ChaCha8Rng| {
                    rng.random_range(0.5 * length..(span - 0.5 * length).max(0.5 * length + 1e-6))
                };
                match side {
                    0 => ([along(w, rng), 0.5 * depth], 0.0, Some(0)),
                    1 => ([w - 0.5 * depth, along(h, rng)], 0.5 * PI, Some(1)),
                    2 => ([along(w, rng), h - 0.5 * depth], 0.0, Some(2)),
                    _ => ([0.5 * depth, along(h, rng)], 0.5 * PI, Some(3)),
                }
            } else {
                (
                    [rng.random_range(0.0..w), rng.random_range(0.0..h)],
                    rng.random_range(0.0..PI),
                    None,
                )
            };
            let poly = rect_corners(c, length, depth, yaw);
            if poly
                .iter()
                .any(|q| q[0] < -1e-9 || q[1] < -1e-9 || q[0] > w + 1e-9 || q[1] > h + 1e-9)
            {
                continue;
            }
            let s = Shape::Poly(poly);
            let clear = shapes
                .iter()
                .enumerate()
                .all(|(k, o)| Some(k) == flush || gap(&s, o) >= p.gap);
            if clear {
                shapes.push(s);
                pieces.push((c, length, depth, yaw));
                break;
            }
        }
    }
    for (i, &(c, length, depth, yaw)) in pieces.iter().enumerate() {
        boxes.push(spec_box(
            format!("furniture_{}", i + 1),
            c,
            length,
            depth,
            yaw,
        ));
    }
    let spawn =
        roomy_spawn([0.0, 0.0, w, h], &shapes, |_| true, 96, rng).ok_or("no spawn point found")?;
    Ok(Candidate {
        spec: WorldSpec {
            spawn: Some(spawn_spec(spawn)),
            spawn_region: Some(region_spec([0.2, 0.2, w - 0.2, h - 0.2])),
            boxes,
            ..WorldSpec::default()
        },
        lane: None,
    })
}

fn polygon_room(p: &PolygonRoomParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let n = p.corners as usize;
    let mut room = None;
    for _ in 0..5_000 {
        let phase = rng.random_range(0.0..TAU);
        let pts: Vec<P> = (0..n)
            .map(|i| {
                let a = phase + (i as f64 + rng.random_range(-0.3..0.3)) * TAU / n as f64;
                let r = p.radius * (1.0 - p.irregularity * rng.random::<f64>());
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let t = turns(&pts);
        // Non-convex: at least one corner turns right by 20 degrees or more.
        let reflex = t.iter().any(|&a| a < -20_f64.to_radians());
        let edges_ok = (0..n).all(|i| dist(pts[i], pts[(i + 1) % n]) >= 0.9);
        // No corner sharper than 60 degrees inside (a turn above 120 degrees).
        let corners_ok = t.iter().all(|&a| a < 120_f64.to_radians());
        if reflex && edges_ok && corners_ok {
            room = Some(pts);
            break;
        }
    }
    let room = room.ok_or("no non-convex outline met the corner limits")?;
    let outer = offset(&room, p.wall).ok_or("the wall folds")?;
    let mut spec = WorldSpec::default();
    let mut shapes = Vec::new();
    for i in 0..n {
        let j = (i + 1) % n;
        let quad = [room[i], room[j], outer[j], outer[i]];
        spec.polygons
            .push(spec_polygon(format!("wall_{}", i + 1), &quad));
        shapes.push(Shape::Poly(quad.to_vec()));
    }
    let b = bounds_of(&room);
    let cylinders = scatter(p.cylinders, p.gap, &mut shapes, rng, |rng| {
        let r = rng.random_range(0.15..0.45);
        let c = loop {
            let q = [rng.random_range(b[0]..b[2]), rng.random_range(b[1]..b[3])];
            if inside(q, &room) {
                break q;
            }
        };
        Shape::Circle(c, r)
    });
    for (i, s) in cylinders.iter().enumerate() {
        if let Shape::Circle(c, r) = s {
            spec.circles
                .push(spec_circle(format!("cylinder_{}", i + 1), *c, *r));
        }
    }
    let spawn =
        roomy_spawn(b, &shapes, |q| inside(q, &room), 128, rng).ok_or("no spawn point found")?;
    spec.spawn = Some(spawn_spec(spawn));
    spec.spawn_region = Some(region_spec(b));
    Ok(Candidate { spec, lane: None })
}

fn mixed(p: &MixedParams, rng: &mut ChaCha8Rng) -> Result<Candidate, String> {
    let (rw, rh, l) = (p.room_width, p.room_height, p.lane_width);
    let hl = 0.5 * l;
    let e = 0.05; // corridors reach this far into the room so the union has no seam
    let a = rng.random_range(hl + 0.3..(0.5 * rw).max(hl + 0.31));
    let yc = rh + 0.3 + hl + rng.random_range(0.0..p.reach);
    let xr = rw + 0.3 + hl + rng.random_range(0.0..p.reach);
    let b = rng.random_range(hl + 0.3..rh - hl - 0.3);
    let mut free: Vec<Rect> = vec![
        [0.0, 0.0, rw, rh],
        [a - hl, rh - e, a + hl, yc + hl],
        [a - hl, yc - hl, xr + hl, yc + hl],
        [xr - hl, b - hl, xr + hl, yc + hl],
        [rw - e, b - hl, xr + hl, b + hl],
    ];
    if p.dead_end == 1 {
        let c = rng.random_range(hl + 0.3..rh - hl - 0.3);
        let len = rng.random_range(1.0..1.0 + p.reach);
        let ph = 0.5 * p.pocket;
        free.push([-len, c - hl, e, c + hl]);
        free.push([-len - ph, c - ph, -len + ph, c + ph]);
    }
    let boxes = walls_around(&free, p.wall);
    let mut shapes: Vec<Shape> = boxes
        .iter()
        .map(|bx| {
            Shape::Poly(rect_poly([
                bx.cx - 0.5 * bx.length,
                bx.cy - 0.5 * bx.thickness,
                bx.cx + 0.5 * bx.length,
                bx.cy + 0.5 * bx.thickness,
            ]))
        })
        .collect();
    let cylinders = scatter(p.cylinders, p.gap, &mut shapes, rng, |rng| {
        let r = rng.random_range(0.15..0.45);
        Shape::Circle(
            [rng.random_range(r..rw - r), rng.random_range(r..rh - r)],
            r,
        )
    });
    let mut spec = WorldSpec {
        boxes,
        ..WorldSpec::default()
    };
    for (i, s) in cylinders.iter().enumerate() {
        if let Shape::Circle(c, r) = s {
            spec.circles
                .push(spec_circle(format!("cylinder_{}", i + 1), *c, *r));
        }
    }
    let spawn = roomy_spawn([0.0, 0.0, rw, rh], &shapes, |_| true, 96, rng)
        .ok_or("no spawn point found")?;
    spec.spawn = Some(spawn_spec(spawn));
    spec.spawn_region = Some(region_spec([0.2, 0.2, rw - 0.2, rh - 0.2]));
    Ok(Candidate { spec, lane: None })
}
