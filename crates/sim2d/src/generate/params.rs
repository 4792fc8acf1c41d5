//! The families' parameters: [`ParamInfo`], one struct per family (written by the
//! `family_params!` macro: fields, defaults, ranges, docs), and [`FamilyParams`], which sets
//! them by name and validates them.

use super::Family;
use super::zigzag::{zig_lead, zig_per_tooth, zigzag_min_amplitude};
use crate::error::GenProblem;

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
