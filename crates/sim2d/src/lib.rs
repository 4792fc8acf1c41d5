//! `sim2d`: a fast 2D lidar robot simulator for the paper's Turtlebot task.
//!
//! A unicycle robot drives at a constant 0.15 m/s through a world of walls, cylinders and
//! polygons; the action is its turn rate `w`, clipped to `[-0.3, 0.3]` rad/s, held for one
//! step of `dt = 0.1` s along the exact arc
//!
//! ```text
//! x' = x + v dt sinc(w dt / 2) cos(yaw + w dt / 2)
//! y' = y + v dt sinc(w dt / 2) sin(yaw + w dt / 2),   yaw' = yaw + w dt.
//! ```
//!
//! A planar lidar at the robot's centre casts rays (parry2d ray casts through the world's
//! bounding-volume hierarchy, so a thousand walls cost about what ten do). The observation is
//! 5 ranges: the paper's beams at -68, -34, 0, 34, 68 degrees ([`SensorProfile::Paper`], the
//! default) or upstream gym-gazebo's 20-range scan sampled at ranges 0, 4, 8, 12, 16
//! ([`SensorProfile::GymGazebo`]). A step is a crash when the robot's centre comes within
//! 0.2 m of an obstacle ([`CrashRule`]); the reward is +1 per step and -200 on the crash,
//! which ends the episode.
//!
//! The principal types:
//!
//! - [`World`]: a validated world, loaded from the TOML format of `docs/worlds.md`
//!   ([`WorldSpec`] is its serde image). The paper's four worlds are `worlds/*.toml`.
//! - [`EnvParams`] (built by [`EnvParams::builder`]) and [`Env`]: the Gymnasium-style
//!   environment, with [`Env::reset`]/[`Env::step`] and the allocation-free
//!   [`Env::reset_into`]/[`Env::step_into`] for hot loops.
//! - [`Lidar`] and [`LidarParams`]: ray layouts, interpolation, noise, observation.
//! - [`Picture`]: SVG drawings of a world, a trajectory and the lidar rays;
//!   [`svg::contact_sheet`] puts many in one grid.
//! - [`generate()`] with a [`Family`] and its [`FamilyParams`]: procedural worlds, validated
//!   closed and drivable before they are returned ([`Generated`]).
//! - [`Drivability`]: the viability kernel of a world on a state lattice ([`LatticeParams`]),
//!   its [`drivability::Report`], and start poses drawn from it.
//!
//! ```
//! use sim2d::{Env, EnvParams, Picture, Pose, World};
//!
//! // A 4 m square room with a pillar, written inline (normally: World::load("worlds/maze.toml")).
//! let world = World::from_toml_str(
//!     r#"
//!     name = "room"
//!     [spawn]
//!     x = -1.0
//!     y = 0.0
//!     yaw = 0.0
//!     [[segment]]
//!     x0 = -2.0
//!     y0 = -2.0
//!     x1 = 2.0
//!     y1 = -2.0
//!     thickness = 0.1
//!     [[segment]]
//!     x0 = 2.0
//!     y0 = -2.0
//!     x1 = 2.0
//!     y1 = 2.0
//!     thickness = 0.1
//!     [[segment]]
//!     x0 = 2.0
//!     y0 = 2.0
//!     x1 = -2.0
//!     y1 = 2.0
//!     thickness = 0.1
//!     [[segment]]
//!     x0 = -2.0
//!     y0 = 2.0
//!     x1 = -2.0
//!     y1 = -2.0
//!     thickness = 0.1
//!     [[circle]]
//!     cx = 1.0
//!     cy = 0.0
//!     r = 0.25
//!     "#,
//!     "room.toml",
//! )?;
//!
//! let params = EnvParams::builder().max_steps(Some(500)).build()?;
//! let mut env = Env::new(world, params)?;
//! let mut obs = env.reset(Some(7));
//! assert_eq!(obs.len(), 5);
//! // The middle beam looks straight at the pillar: 2 m minus its 0.25 m radius.
//! assert!((obs[2] - 1.75).abs() < 1e-4);
//!
//! // Drive in a gentle left circle and record the path.
//! let mut path = vec![env.pose()];
//! let mut crashes = Vec::new();
//! for _ in 0..300 {
//!     let step = env.step(0.3);
//!     path.push(env.pose());
//!     obs = step.observation;
//!     if step.terminated {
//!         crashes.push(path.len() - 1);
//!         obs = env.reset(None);
//!         path.push(env.pose());
//!     } else if step.truncated {
//!         break;
//!     }
//! }
//! assert_eq!(obs.len(), 5);
//!
//! let svg = Picture::new(env.world()).trajectory(&path).crashes(&crashes).to_svg();
//! assert!(svg.contains("<svg"));
//! # let _ = Pose::default();
//! Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Everything is deterministic given the seeds (`rand_chacha`'s ChaCha8); [`Env`] is `Send`
//! and `Sync`. The crate has no kernel code and never prints.
//!
//! Each concept has a public module ([`world`], [`env`](mod@env), [`lidar`], [`robot`], [`pose`],
//! [`shield`], [`generate`](mod@generate), [`drivability`], [`svg`], [`error`], [`fsio`]);
//! [`prelude`] re-exports the names most programs start from:
//!
//! ```
//! use sim2d::prelude::*;
//!
//! let world = World::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../worlds/maze.toml"))?;
//! let params = EnvParams::builder().profile(SensorProfile::Paper).build()?;
//! let shield = Shield::for_env(&ShieldParams::default(), &params)?;
//! let mut scan = ShieldScan::new(&shield, 0.0, 0)?;
//! let mut env = Env::new(world, params)?;
//! env.reset(Some(0));
//! for _ in 0..100 {
//!     let v = scan.filter(&shield, env.world(), env.pose(), 0.0);
//!     assert!(!env.step(v.action).terminated);
//! }
//! Ok::<(), Error>(())
//! ```

#![warn(missing_docs)]

pub mod drivability;
pub mod env;
pub mod error;
pub mod fsio;
pub mod generate;
pub mod import;
pub mod lidar;
mod polygon;
pub mod pose;
pub mod robot;
pub mod shield;
pub mod svg;
pub mod world;

/// The names most programs need: `use sim2d::prelude::*;` brings the world, the environment
/// and its parameters, the lidar, the pose, the robot, the shield, pictures and the error
/// type into scope.
pub mod prelude {
    pub use crate::env::{CrashRule, Env, EnvParams, ResetMode, Step, StepOutcome};
    pub use crate::error::{Error, Result};
    pub use crate::lidar::{Lidar, LidarParams, SensorProfile};
    pub use crate::pose::Pose;
    pub use crate::robot::RobotParams;
    pub use crate::shield::{Shield, ShieldParams, ShieldScan, Verdict};
    pub use crate::svg::Picture;
    pub use crate::world::World;
}

// The names most users need, at the root; everything else through its module (and the
// commonest through `prelude`).
pub use drivability::{Drivability, LatticeParams};
pub use env::{CrashRule, Env, EnvParams, ResetMode, Step, StepOutcome};
pub use error::{Error, Result};
pub use generate::{Family, FamilyParams, Generated, generate};
pub use lidar::{Lidar, LidarParams, SensorProfile};
pub use pose::Pose;
pub use robot::RobotParams;
pub use shield::{Shield, ShieldParams, ShieldScan, Verdict};
pub use svg::Picture;
pub use world::{World, WorldSpec, world_text};
