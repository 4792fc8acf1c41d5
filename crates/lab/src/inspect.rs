//! Looking at a world by hand: the lidar reading at a pose ([`scan`], a [`ScanReport`] as a
//! table or JSON) and a picture of the world, its rays and a policy's test drive ([`render`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use sim2d::{CrashRule, Env, EnvParams, Lidar, Picture, Pose, SensorProfile, World};

use crate::error::{Error, Result};

/// The lidar reading at one pose of one world: what `cargo xtask scan` prints.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanReport {
    /// The world file, as given.
    pub world: PathBuf,
    /// The robot's pose.
    pub pose: Pose,
    /// The sensor profile.
    pub profile: SensorProfile,
    /// The angle of each range of the scan, degrees.
    pub angles_deg: Vec<f64>,
    /// The scan's ranges, metres.
    pub ranges: Vec<f64>,
    /// The indices of the ranges the observation is made of.
    pub observation_indices: Vec<usize>,
    /// The observation the learner sees.
    pub observation: Vec<f64>,
    /// The distance from the robot's centre to the nearest obstacle, metres.
    pub clearance: f64,
    /// Whether the pose is a crash under the crash rule.
    pub crash: bool,
}

/// The lidar reading of `profile` at `pose` in the world file `world`, and whether the pose
/// is a crash under `rule`.
///
/// # Errors
/// The world does not load, or the environment cannot be built in it.
pub fn scan(
    world: &Path,
    pose: Pose,
    profile: SensorProfile,
    rule: CrashRule,
) -> Result<ScanReport> {
    let loaded = World::load(world)?;
    let params = EnvParams::builder().profile(profile).crash(rule).build()?;
    let mut env = Env::new(loaded, params).map_err(|e| Error::Setup {
        what: format!("building the environment in {}", world.display()),
        message: e.to_string(),
    })?;
    env.set_pose(pose);
    let lidar = env.params().lidar();
    Ok(ScanReport {
        world: world.to_path_buf(),
        pose,
        profile,
        angles_deg: lidar.scan_angles().iter().map(|a| a.to_degrees()).collect(),
        ranges: env.scan().to_vec(),
        observation_indices: lidar.observation_indices().to_vec(),
        observation: env.observation(),
        clearance: env.clearance(),
        crash: env.is_crashed(),
    })
}

impl ScanReport {
    /// A table: a heading line, one line per range (index, angle, range, `<- observed` on the
    /// observation's), then the observation, the clearance and the crash flag.
    #[must_use]
    pub fn text(&self) -> String {
        let mut out = String::new();
        let Pose { x, y, yaw } = self.pose;
        let _ = writeln!(
            out,
            "{} at ({x}, {y}, yaw {yaw}), profile {}",
            self.world.display(),
            self.profile.name()
        );
        let _ = writeln!(out, "{:>5} {:>9} {:>9}", "index", "angle", "range");
        for (i, (a, r)) in self.angles_deg.iter().zip(&self.ranges).enumerate() {
            let mark = if self.observation_indices.contains(&i) {
                "  <- observed"
            } else {
                ""
            };
            let _ = writeln!(out, "{i:>5} {a:>8.2}° {r:>8.4}m{mark}");
        }
        let obs: Vec<String> = self.observation.iter().map(|o| format!("{o:.4}")).collect();
        let _ = writeln!(out, "observation: [{}]", obs.join(", "));
        let _ = writeln!(out, "clearance:   {:.4} m", self.clearance);
        let _ = writeln!(out, "crash:       {}", self.crash);
        out
    }

    /// One JSON object: `world`, `pose` (`x`, `y`, `yaw`), `profile`, `angles_deg`, `ranges`,
    /// `observation_indices`, `observation`, `clearance` and `crash`.
    #[must_use]
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "world": self.world.display().to_string(),
            "pose": { "x": self.pose.x, "y": self.pose.y, "yaw": self.pose.yaw },
            "profile": self.profile.name(),
            "angles_deg": self.angles_deg,
            "ranges": self.ranges,
            "observation_indices": self.observation_indices,
            "observation": self.observation,
            "clearance": self.clearance,
            "crash": self.crash,
        })
    }
}

/// What [`render`] draws besides the world. The defaults: no rays, the `paper` profile, 80
/// pixels per metre, the default title, no test drive, 1,000 test steps.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Draw the lidar rays and the robot at this pose.
    pub pose: Option<Pose>,
    /// The sensor profile of the rays.
    pub profile: SensorProfile,
    /// Pixels per metre.
    pub scale: f64,
    /// The title line; `None`: the world's name, its file and its obstacle count.
    pub title: Option<String>,
    /// Draw this policy file's deterministic test drive (the authors' protocol: reset and
    /// continue after a crash, seed 0, under the policy's simulator settings).
    pub policy: Option<PathBuf>,
    /// Test steps for `policy`.
    pub steps: u64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            pose: None,
            profile: SensorProfile::Paper,
            scale: 80.0,
            title: None,
            policy: None,
            steps: 1000,
        }
    }
}

/// A picture from [`render`].
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The SVG text.
    pub svg: String,
    /// The policy's test drive, if one was drawn.
    pub test: Option<knaf::TestResult>,
    /// A line about the test drive (`<policy>: test reward R, C crashes in S steps`), if one
    /// was drawn.
    pub message: Option<String>,
}

/// Draws the world file `world` as `options` say: its rays at a pose, a policy's test drive.
///
/// # Errors
/// The world or the policy does not load, or the test fails.
pub fn render(world: &Path, options: &RenderOptions) -> Result<Rendered> {
    let (test, message) = match &options.policy {
        None => (None, None),
        Some(policy) => {
            let file = knaf::PolicyFile::load(policy)?;
            let protocol = crate::Protocol {
                steps: options.steps,
                seed: 0,
            };
            let r = crate::crossval::test_in(&file.model, world, file.sim_settings(), protocol)?;
            let message = format!(
                "{}: test reward {:.0}, {} crashes in {} steps",
                policy.display(),
                r.reward,
                r.crashes,
                r.steps
            );
            (Some(r), Some(message))
        }
    };
    let loaded = World::load(world)?;
    let title = options.title.clone().unwrap_or_else(|| {
        format!(
            "{} ({}), {} obstacles",
            loaded.name(),
            world.display(),
            loaded.obstacles().len()
        )
    });
    let poses: Vec<Pose> = test
        .iter()
        .flat_map(|r| &r.trajectory)
        .map(|&(x, y)| Pose { x, y, yaw: 0.0 })
        .collect();
    let (crashes, breaks) = test.as_ref().map_or((&[][..], &[][..]), |r| {
        (&r.crash_indices[..], &r.breaks[..])
    });
    let lidar = Lidar::profile(options.profile);
    let mut picture = Picture::new(&loaded)
        .scale(options.scale)
        .title(title)
        .trajectory(&poses)
        .crashes(crashes)
        .breaks(breaks);
    if let Some(pose) = options.pose {
        picture = picture.lidar(pose, &lidar);
    }
    let svg = picture.to_svg();
    Ok(Rendered { svg, test, message })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn maze() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds/maze.toml")
    }

    #[test]
    fn a_scan_reports_the_profile_s_ranges_and_its_observation() {
        let r = scan(
            &maze(),
            Pose::new(0.0, 0.0, 0.0),
            SensorProfile::GymGazebo,
            CrashRule::default(),
        )
        .unwrap();
        assert_eq!((r.ranges.len(), r.angles_deg.len()), (20, 20));
        assert_eq!(r.observation_indices, [0, 4, 8, 12, 16]);
        let text = r.text();
        assert_eq!(text.lines().count(), 1 + 1 + 20 + 3);
        assert_eq!(text.matches("<- observed").count(), 5);
        let json = r.json();
        assert_eq!(json["profile"], "gym-gazebo");
        assert_eq!(json["ranges"].as_array().unwrap().len(), 20);
        assert_eq!(json["crash"], r.crash);
    }

    #[test]
    fn a_render_without_a_policy_has_no_message() {
        let options = RenderOptions {
            pose: Some(Pose::new(0.0, 0.0, 0.5)),
            ..RenderOptions::default()
        };
        let r = render(&maze(), &options).unwrap();
        assert!(r.svg.starts_with("<svg"));
        assert!(r.message.is_none() && r.test.is_none());
    }

    #[test]
    fn a_missing_world_is_an_error_naming_it() {
        let e = scan(
            Path::new("no/such.toml"),
            Pose::default(),
            SensorProfile::Paper,
            CrashRule::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("no/such.toml"), "{e}");
    }
}

/// What `cargo xtask import-map` takes: a ROS `map_server` map and how to turn it into a world
/// ([`import_map`]). With the `clap` feature, these are its flags.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct ImportMap {
    /// The map's YAML file (image, resolution, origin, negate, occupied_thresh, free_thresh).
    #[cfg_attr(feature = "clap", arg(long))]
    pub yaml: PathBuf,
    /// The world file to write (TOML); its picture goes beside it (`.svg`).
    #[cfg_attr(feature = "clap", arg(long))]
    pub out: PathBuf,
    /// Multiply the map's resolution (a finite number > 0).
    #[cfg_attr(feature = "clap", arg(long, value_parser = crate::domain::positive_f64,
        allow_hyphen_values = true))]
    pub scale: Option<f64>,
    /// The spawn pose X,Y,YAW in the world's metres [default: the free cell farthest from
    /// any obstacle].
    #[cfg_attr(feature = "clap", arg(long, value_parser = clap::value_parser!(Pose),
        allow_hyphen_values = true))]
    pub spawn: Option<Pose>,
    /// What unknown cells become: obstacle or free.
    #[cfg_attr(feature = "clap", arg(long, default_value = "obstacle"))]
    pub unknown: String,
}

/// Imports a ROS map ([`sim2d::import::import_ros_map`]), validates the world as any world
/// file is validated (and that a robot can start at its spawn), and writes it to `out` with
/// its picture beside it (atomically, never over the map's own files); returns a summary line.
///
/// # Errors
/// The map's ([`sim2d::import::import_ros_map`]); the world's validation, naming the map;
/// `out` over the map's YAML or image; a file that cannot be written.
pub fn import_map(args: &ImportMap) -> Result<String> {
    let opts = sim2d::import::MapOptions {
        scale: args.scale,
        spawn: args.spawn.map(|p| (p.x, p.y, p.yaw)),
        unknown: args.unknown.parse().map_err(|message| Error::Invalid {
            what: "--unknown",
            message,
        })?,
    };
    let start = std::time::Instant::now();
    let map = sim2d::import::import_ros_map(&args.yaml, &opts)?;
    let origin = args.yaml.display().to_string();
    let world = World::from_spec(map.spec.clone(), &origin)?;
    Env::new(world.clone(), EnvParams::default())?;
    let svg_path = args.out.with_extension("svg");
    crate::layout::refuse_overwrite(&args.out, &[args.yaml.as_path()], "map")?;
    crate::layout::refuse_overwrite(&svg_path, &[args.yaml.as_path()], "map")?;
    let body = toml::to_string(&map.spec).map_err(|e| Error::Invalid {
        what: "world",
        message: format!("cannot write the imported world as TOML: {e}"),
    })?;
    let text = format!(
        "# Imported from a ROS map by `cargo xtask import-map`; import again rather than edit.\n{body}"
    );
    sim2d::fsio::write_atomic(&args.out, text.as_bytes())?;
    sim2d::fsio::write_atomic(&svg_path, Picture::new(&world).to_svg().as_bytes())?;
    let s = world.spawn();
    Ok(format!(
        "wrote {} ({} x {} cells of {} m, {} obstacle cells in {} boxes, spawn ({:.2}, {:.2}, \
         {:.2}); {:.2} s) and {}",
        args.out.display(),
        map.cells.0,
        map.cells.1,
        map.resolution,
        map.obstacle_cells,
        map.spec.boxes.len(),
        s.x,
        s.y,
        s.yaw,
        start.elapsed().as_secs_f64(),
        svg_path.display()
    ))
}
