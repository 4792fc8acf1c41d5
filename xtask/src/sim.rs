//! `cargo xtask render` and `cargo xtask scan`: looking at worlds by hand.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use sim2d::{CrashRule, Env, EnvParams, Lidar, Picture, Pose, SensorProfile, World};

/// Arguments of `cargo xtask render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The world file (TOML, see docs/worlds.md).
    #[arg(long)]
    pub world: PathBuf,
    /// Where to write the SVG (written atomically).
    #[arg(long)]
    pub out: PathBuf,
    /// Also draw the lidar rays and the robot at this pose: X,Y,YAW (metres, radians).
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub pose: Option<Pose>,
    /// Sensor profile for the rays: paper or gym-gazebo.
    #[arg(long, default_value = "paper", value_parser = parse_profile)]
    pub profile: SensorProfile,
    /// Pixels per metre (a finite number > 0).
    #[arg(long, default_value_t = 80.0, value_parser = lab::domain::positive_f64, allow_hyphen_values = true)]
    pub scale: f64,
    /// A title line (default: the world's name and source file).
    #[arg(long)]
    pub title: Option<String>,
    /// Draw this policy's 1,000-step deterministic test drive (the authors' protocol: reset
    /// and continue after a crash) on the world.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Test steps for `--policy` (>= 1).
    #[arg(long, default_value_t = 1000, value_parser = lab::domain::at_least_one, allow_hyphen_values = true)]
    pub steps: u64,
}

/// Arguments of `cargo xtask scan`.
#[derive(Debug, Args)]
pub struct ScanArgs {
    /// The world file (TOML, see docs/worlds.md).
    #[arg(long)]
    pub world: PathBuf,
    /// The robot pose: X,Y,YAW (metres, radians).
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub pose: Pose,
    /// Sensor profile: paper or gym-gazebo.
    #[arg(long, default_value = "paper", value_parser = parse_profile)]
    pub profile: SensorProfile,
    /// Crash rule: `clearance` (nearest obstacle in any direction closer than 0.2 m, the
    /// default) or `scan-below` (upstream gym-gazebo: any range of the full scan below 0.2 m;
    /// `scan` for short).
    #[arg(long, default_value = "clearance", value_parser = parse_crash_rule)]
    pub crash_rule: CrashRule,
    /// Print one JSON object (`ranges`, `observation`, `crash`, ...) instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Parses `X,Y,YAW` (three finite numbers, metres and radians).
///
/// # Errors
/// A message saying what was wrong.
pub fn parse_pose(s: &str) -> Result<Pose, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,YAW (three numbers), got {s:?}"));
    }
    let mut v = [0.0; 3];
    for (slot, p) in v.iter_mut().zip(&parts) {
        *slot = p
            .parse::<f64>()
            .map_err(|e| format!("{p:?} in {s:?} is not a number: {e}"))?;
        if !slot.is_finite() {
            return Err(format!("{p:?} in {s:?} is not finite"));
        }
    }
    Ok(Pose::new(v[0], v[1], v[2]))
}

/// Parses `paper` or `gym-gazebo`.
///
/// # Errors
/// A message listing the profiles.
pub fn parse_profile(s: &str) -> Result<SensorProfile, String> {
    SensorProfile::from_name(s).ok_or_else(|| format!("unknown profile {s:?}: paper or gym-gazebo"))
}

/// Parses a crash rule's name (`clearance`, `scan-below` or `scan`) into the rule at the
/// default distance, 0.2 m.
///
/// # Errors
/// A message listing the rules.
pub fn parse_crash_rule(s: &str) -> Result<CrashRule, String> {
    let distance = sim2d::DEFAULT_CRASH_DISTANCE;
    match s {
        "clearance" => Ok(CrashRule::Clearance { distance }),
        "scan-below" | "scan" => Ok(CrashRule::ScanBelow { distance }),
        _ => Err(format!("unknown crash rule {s:?}: clearance or scan-below")),
    }
}

/// `cargo xtask render`.
pub fn render(args: RenderArgs) -> Result<()> {
    let Some(policy) = &args.policy else {
        return render_with_trajectory(&args, &[], &[], &[]);
    };
    let file = knaf::PolicyFile::load(policy)?;
    let sim = file.sim_settings();
    let protocol = lab::Protocol {
        steps: args.steps,
        seed: 0,
    };
    let r = lab::crossval::test_in(&file.model, &args.world, sim, protocol)?;
    let poses: Vec<Pose> = r
        .trajectory
        .iter()
        .map(|&(x, y)| Pose { x, y, yaw: 0.0 })
        .collect();
    println!(
        "{}: test reward {:.0}, {} crashes in {} steps",
        policy.display(),
        r.reward,
        r.crashes,
        r.steps
    );
    render_with_trajectory(&args, &poses, &r.crash_indices, &r.breaks)
}

/// Renders `args.world` to `args.out`, with a trajectory (poses in order), the indices of
/// the poses where it crashed and those after which the line breaks (see
/// `knaf::TestResult::breaks`). `render` passes none; `--policy` passes a test drive.
pub fn render_with_trajectory(
    args: &RenderArgs,
    trajectory: &[Pose],
    crashes: &[usize],
    breaks: &[usize],
) -> Result<()> {
    let world = World::load(&args.world)?;
    let title = args.title.clone().unwrap_or_else(|| {
        format!(
            "{} ({}), {} obstacles",
            world.name(),
            args.world.display(),
            world.obstacles().len()
        )
    });
    let lidar = Lidar::profile(args.profile);
    let mut picture = Picture::new(&world)
        .scale(args.scale)
        .title(title)
        .trajectory(trajectory)
        .crashes(crashes)
        .breaks(breaks);
    if let Some(pose) = args.pose {
        picture = picture.lidar(pose, &lidar);
    }
    picture.write(&args.out)?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

/// `cargo xtask scan`.
pub fn scan(args: ScanArgs) -> Result<()> {
    let world = World::load(&args.world)?;
    let params = EnvParams::builder()
        .profile(args.profile)
        .crash(args.crash_rule)
        .build()?;
    let mut env = Env::new(world, params)
        .with_context(|| format!("building the environment in {}", args.world.display()))?;
    env.set_pose(args.pose);
    let lidar = env.params().lidar();
    let ranges = env.scan().to_vec();
    let observation = env.observation();
    let crashed = env.is_crashed();
    let clearance = env.clearance();
    let angles_deg: Vec<f64> = lidar.scan_angles().iter().map(|a| a.to_degrees()).collect();

    if args.json {
        let v = serde_json::json!({
            "world": args.world.display().to_string(),
            "pose": { "x": args.pose.x, "y": args.pose.y, "yaw": args.pose.yaw },
            "profile": args.profile.name(),
            "angles_deg": angles_deg,
            "ranges": ranges,
            "observation_indices": lidar.observation_indices(),
            "observation": observation,
            "clearance": clearance,
            "crash": crashed,
        });
        println!("{v}");
        return Ok(());
    }
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} at ({}, {}, yaw {}), profile {}",
        args.world.display(),
        args.pose.x,
        args.pose.y,
        args.pose.yaw,
        args.profile.name()
    );
    let _ = writeln!(out, "{:>5} {:>9} {:>9}", "index", "angle", "range");
    for (i, (a, r)) in angles_deg.iter().zip(&ranges).enumerate() {
        let mark = if lidar.observation_indices().contains(&i) {
            "  <- observed"
        } else {
            ""
        };
        let _ = writeln!(out, "{i:>5} {a:>8.2}° {r:>8.4}m{mark}");
    }
    let obs: Vec<String> = observation.iter().map(|o| format!("{o:.4}")).collect();
    let _ = writeln!(out, "observation: [{}]", obs.join(", "));
    let _ = writeln!(out, "clearance:   {clearance:.4} m");
    let _ = writeln!(out, "crash:       {crashed}");
    print!("{out}");
    Ok(())
}
