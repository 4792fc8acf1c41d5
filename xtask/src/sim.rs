//! `cargo xtask render` and `cargo xtask scan`: looking at worlds by hand ([`lab::inspect`]).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use sim2d::{CrashRule, Pose, SensorProfile};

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
    #[arg(long, value_parser = clap::value_parser!(Pose), allow_hyphen_values = true)]
    pub pose: Option<Pose>,
    /// Sensor profile for the rays: paper, gym-gazebo or sector-min.
    #[arg(long, default_value = "paper", value_parser = clap::value_parser!(SensorProfile))]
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
    #[arg(long, value_parser = clap::value_parser!(Pose), allow_hyphen_values = true)]
    pub pose: Pose,
    /// Sensor profile: paper, gym-gazebo or sector-min.
    #[arg(long, default_value = "paper", value_parser = clap::value_parser!(SensorProfile))]
    pub profile: SensorProfile,
    /// Crash rule: `clearance` (nearest obstacle in any direction closer than 0.2 m, the
    /// default) or `scan-below` (upstream gym-gazebo: any range of the full scan below 0.2 m;
    /// `scan` for short).
    #[arg(long, default_value = "clearance", value_parser = clap::value_parser!(CrashRule))]
    pub crash_rule: CrashRule,
    /// Print one JSON object (`ranges`, `observation`, `crash`, ...) instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `cargo xtask render`.
pub fn render(args: RenderArgs) -> Result<()> {
    let options = lab::inspect::RenderOptions {
        pose: args.pose,
        profile: args.profile,
        scale: args.scale,
        title: args.title,
        policy: args.policy,
        steps: args.steps,
    };
    let mut inputs = vec![args.world.as_path()];
    inputs.extend(options.policy.as_deref());
    lab::refuse_overwrite(&args.out, &inputs, "file")?;
    let rendered = lab::inspect::render(&args.world, &options)?;
    if let Some(message) = &rendered.message {
        println!("{message}");
    }
    sim2d::fsio::write_atomic(&args.out, rendered.svg.as_bytes())?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

/// `cargo xtask scan`.
pub fn scan(args: ScanArgs) -> Result<()> {
    let report = lab::inspect::scan(&args.world, args.pose, args.profile, args.crash_rule)?;
    if args.json {
        println!("{}", report.json());
    } else {
        print!("{}", report.text());
    }
    Ok(())
}
