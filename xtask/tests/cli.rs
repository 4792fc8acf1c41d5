//! The command line, seen from outside: the built `xtask` binary is run with
//! `std::process::Command` and judged by its exit code and what it prints on stderr.
//!
//! clap refuses a bad command line with a usage error, exit code 2, before any subcommand
//! runs; an error of the subcommand itself (a missing file, ...) exits with code 1.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The repository root: the parent of xtask/.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// A fresh, empty scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// How long one run of the binary may take.
const DEADLINE: Duration = Duration::from_secs(60);

/// Exit code and stderr of `xtask ARGS` run in `cwd`.
///
/// Every run is bounded: a command line that should be refused but is accepted would go on
/// to train (`figures`, `reproduce`), so a run still going after the deadline is killed and
/// the test fails instead of hanging.
fn xtask(args: &[&str], cwd: &Path) -> (i32, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the xtask binary");
    let deadline = Instant::now() + DEADLINE;
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "`xtask {}` was still running after {DEADLINE:?}",
                args.join(" ")
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let Output { status, stderr, .. } = child.wait_with_output().unwrap();
    let code = status.code().expect("xtask was killed by a signal");
    (code, String::from_utf8_lossy(&stderr).into_owned())
}

/// `xtask ARGS` (split on whitespace), which must be refused by clap: exit code 2.
fn refused(args: &str, cwd: &Path) -> String {
    let argv: Vec<&str> = args.split_whitespace().collect();
    let (code, stderr) = xtask(&argv, cwd);
    assert_eq!(code, 2, "`{args}` was not a usage error: {stderr}");
    stderr
}

/// The width attribute of an SVG document's root element.
fn svg_width(svg: &str) -> f64 {
    let root = &svg[svg.find("<svg").expect("no <svg> element")..];
    let rest = &root[root.find(" width=\"").expect("<svg> has no width") + " width=\"".len()..];
    rest[..rest.find('"').unwrap()].parse().unwrap()
}

/// Regression: `render --scale 0 / nan / inf` were silently replaced by 80, and `--scale -80`
/// was taken for a flag.
#[test]
fn render_refuses_a_scale_out_of_its_domain() {
    let cwd = scratch("scale-refused");
    for scale in ["0", "nan", "inf", "-80"] {
        let e = refused(
            &format!("render --world w.toml --out o.svg --scale {scale}"),
            &cwd,
        );
        assert!(
            e.contains("--scale") && e.contains("must be a finite number > 0"),
            "--scale {scale}: {e}"
        );
    }
}

/// Regression: `figures --seeds 0` wrote an empty figure; every numeric flag names its domain
/// when refused.
#[test]
fn numeric_flags_out_of_their_domain_are_refused_as_such() {
    let cwd = scratch("domains-refused");
    for flags in [
        "figures --seeds 0",
        "figures --steps 0",
        "render --world w.toml --out o.svg --policy p.knaf --steps 0",
        "reproduce --seeds 0",
        "reproduce --max-steps 0",
        "crossval --seeds 0",
        "crossval --eps -1",
        "crossval --ridge nan",
        "crossval --temperature 0",
        "gen-world --family zigzag --seed -1 --out w.toml",
    ] {
        let e = refused(flags, &cwd);
        assert!(e.contains("must be"), "{flags}: {e}");
    }
}

/// `render --scale 40` is taken, and it sets the picture's pixels per metre: the SVG is half
/// as wide as at the default scale, 80 (the width is the world's bounds plus margins times
/// the scale, rounded up, so twice the width at 40 is within a pixel of the width at 80).
#[test]
fn render_scale_sets_the_width() {
    let cwd = scratch("scale-width");
    let maze = root().join("worlds/maze.toml");
    let maze = maze.to_str().unwrap();
    let mut widths = Vec::new();
    for (name, scale) in [("m.svg", Some("40")), ("default.svg", None)] {
        let out = cwd.join(name);
        let mut args = vec!["render", "--world", maze, "--out", out.to_str().unwrap()];
        args.extend(scale.map(|s| ["--scale", s]).into_iter().flatten());
        let (code, stderr) = xtask(&args, &cwd);
        assert_eq!(code, 0, "{args:?}: {stderr}");
        let svg = std::fs::read_to_string(&out).expect("render wrote no SVG");
        widths.push(svg_width(&svg));
    }
    let (at_40, at_80) = (widths[0], widths[1]);
    assert!(at_40 > 0.0 && at_80 > 0.0, "{widths:?}");
    assert!(
        (2.0 * at_40 - at_80).abs() <= 1.0,
        "width {at_40} at --scale 40, {at_80} at the default 80"
    );
}

/// `crossval --temperature inf --eps 0` is in the flags' domains. Judged from outside, "it
/// parsed" means the subcommand ran: pointed at a runs directory that does not exist, crossval
/// fails fast for that reason (its own error, exit code 1) rather than with clap's usage
/// error (exit code 2) about a flag. This needs no trained policies and runs no training,
/// and unlike `--help` it goes through the same parse as a real run.
#[test]
fn temperature_inf_and_eps_0_are_taken() {
    let cwd = scratch("crossval-parses");
    let runs = cwd.join("no-runs");
    let args = [
        "crossval",
        "--temperature",
        "inf",
        "--eps",
        "0",
        "--runs",
        runs.to_str().unwrap(),
    ];
    let (code, stderr) = xtask(&args, &cwd);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("crossval needs trained policies"),
        "failed for another reason than the missing runs: {stderr}"
    );
    assert!(
        !stderr.contains("--temperature") && !stderr.contains("--eps"),
        "{stderr}"
    );
}
