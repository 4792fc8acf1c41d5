//! The reliability cases of issue 12, replayed against an executable (the `xtask` binary), each
//! in its own child process, and judged: concurrent runs, resume mismatches, kill -9, invalid
//! configs, worlds, policy files and flags, a huge evaluation's peak memory.
//!
//! [`run`] trains a base policy first, then runs every case and returns one [`CaseRow`] per
//! case; the caller prints them. The children run in the caller's current directory, so
//! relative paths such as `worlds/maze.toml` resolve from there.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::{Error, Result};

/// How a case ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// As expected.
    Ok,
    /// The child panicked (or was killed by a signal).
    Panic,
    /// The child ran past its time limit.
    Hang,
    /// The child exited 0 where a clean error was expected.
    SilentAcceptance,
    /// The child failed cleanly, but its error lacks what it should name.
    WrongError(String),
    /// The child failed where it should have succeeded, or broke a limit.
    Failed(String),
    /// A file that should exist does not.
    LostFile(String),
}

impl Verdict {
    /// The case passed.
    pub fn passed(&self) -> bool {
        *self == Verdict::Ok
    }

    /// The outcome as the table shows it: `ok`, `PANIC`, `WRONG ERROR: ...`.
    pub fn text(&self) -> String {
        match self {
            Verdict::Ok => "ok".into(),
            Verdict::Panic => "PANIC".into(),
            Verdict::Hang => "HANG".into(),
            Verdict::SilentAcceptance => "SILENTLY ACCEPTED".into(),
            Verdict::WrongError(e) => format!("WRONG ERROR: {e}"),
            Verdict::Failed(e) => format!("FAILED: {e}"),
            Verdict::LostFile(f) => format!("LOST FILE: {f}"),
        }
    }
}

/// One case's outcome.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CaseRow {
    /// What the case does.
    pub name: String,
    /// How it ended.
    pub verdict: Verdict,
    /// The child's peak resident memory in kB (0 when not measured).
    pub peak_kb: u64,
}

/// Runs every case against `exe` with its scratch files in `out` (emptied first), the huge
/// evaluation stopped after `eval_seconds`.
///
/// # Errors
/// [`Error::Io`] naming a file or directory of `out` that cannot be written or `exe` when it
/// cannot be started; [`Error::Setup`] when training the base policy fails.
pub fn run(exe: &Path, out: &Path, eval_seconds: u64) -> Result<Vec<CaseRow>> {
    if out.exists() {
        std::fs::remove_dir_all(out).map_err(io(out))?;
    }
    std::fs::create_dir_all(out).map_err(io(out))?;
    let mut r = Runner {
        exe: exe.to_path_buf(),
        dir: out.to_path_buf(),
        rows: Vec::new(),
        counter: 0,
    };
    let short = Duration::from_secs(60);
    let maze = "worlds/maze.toml";

    // A policy to evaluate and corrupt.
    let base = out.join("base");
    let f = r.run(
        &then_path(
            &["train", "--world", maze, "--max-steps", "20000", "--out"],
            &base,
        ),
        Duration::from_secs(300),
    )?;
    if f.code != Some(0) {
        return Err(Error::Setup {
            what: "training the base policy".into(),
            message: last_line(&f.stderr),
        });
    }
    let policy = base.join("policy.knaf");

    run_dir_cases(&mut r, out, maze)?;
    config_cases(&mut r, out, maze, short)?;
    world_cases(&mut r, out, short)?;
    file_cases(&mut r, &policy, maze, short)?;
    flag_cases(&mut r, &policy, maze, short)?;
    reliability_ii_cases(&mut r, &policy, maze, short)?;

    // A huge evaluation: memory must stay bounded while it runs.
    let f = r.run(
        &then_path(
            &["eval", "--steps", "100000000", "--world", maze, "--policy"],
            &policy,
        ),
        Duration::from_secs(eval_seconds),
    )?;
    let v = if f.stderr.contains("panicked") {
        Verdict::Panic
    } else if f.peak_kb > 100 * 1024 {
        Verdict::Failed(format!("peak memory {} MB >= 100 MB", f.peak_kb / 1024))
    } else {
        Verdict::Ok
    };
    r.record(
        &format!("eval --steps 100000000 (stopped after {eval_seconds} s)"),
        v,
        f.peak_kb,
    );
    Ok(r.rows)
}

/// What a case expects of its command.
enum Expect {
    /// Exit 0.
    Success,
    /// A clean failure (exit code 1, no panic) whose stderr contains every one of these.
    Error(Vec<String>),
}

/// One finished child: exit code (None: killed by us), stderr, peak resident memory (kB).
struct Finished {
    code: Option<i32>,
    stderr: String,
    peak_kb: u64,
    timed_out: bool,
}

/// The verdict on a finished child that was expected to do `expect`.
fn judge(f: &Finished, expect: &Expect) -> Verdict {
    if f.timed_out {
        return Verdict::Hang;
    }
    if f.stderr.contains("panicked") || f.code == Some(101) || f.code.is_none() {
        return Verdict::Panic;
    }
    match expect {
        Expect::Success if f.code == Some(0) => Verdict::Ok,
        Expect::Success => Verdict::Failed(last_line(&f.stderr)),
        Expect::Error(_) if f.code == Some(0) => Verdict::SilentAcceptance,
        Expect::Error(needles) => {
            let lower = f.stderr.to_lowercase();
            match needles.iter().find(|n| !lower.contains(&n.to_lowercase())) {
                None => Verdict::Ok,
                Some(n) => Verdict::WrongError(format!("no {n:?} in {:?}", last_line(&f.stderr))),
            }
        }
    }
}

/// The VmHWM (peak resident set) of a live process, in kB.
fn peak_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// Waits for `child` at most `limit`, polling its peak memory; kills it past the limit.
fn wait(mut child: Child, limit: Duration, stderr_path: &Path, exe: &Path) -> Result<Finished> {
    let start = Instant::now();
    let mut peak = 0;
    let (code, timed_out) = loop {
        if let Some(p) = peak_kb(child.id()) {
            peak = peak.max(p);
        }
        if let Some(status) = child.try_wait().map_err(io(exe))? {
            break (status.code(), false);
        }
        if start.elapsed() > limit {
            child.kill().ok();
            child.wait().ok();
            break (None, true);
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let stderr = std::fs::read_to_string(stderr_path).unwrap_or_default();
    Ok(Finished {
        code,
        stderr,
        peak_kb: peak,
        timed_out,
    })
}

struct Runner {
    exe: PathBuf,
    dir: PathBuf,
    rows: Vec<CaseRow>,
    counter: usize,
}

impl Runner {
    fn spawn(&mut self, args: &[String]) -> Result<(Child, PathBuf)> {
        self.counter += 1;
        let stderr_path = self.dir.join(format!("case-{}.stderr", self.counter));
        let stderr = std::fs::File::create(&stderr_path).map_err(io(&stderr_path))?;
        let child = Command::new(&self.exe)
            .args(args)
            .env("RUST_BACKTRACE", "0")
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .map_err(io(&self.exe))?;
        Ok((child, stderr_path))
    }

    fn run(&mut self, args: &[String], limit: Duration) -> Result<Finished> {
        let (child, stderr) = self.spawn(args)?;
        wait(child, limit, &stderr, &self.exe)
    }

    fn case(&mut self, name: &str, args: &[String], expect: Expect, limit: Duration) -> Result<()> {
        let f = self.run(args, limit)?;
        let v = judge(&f, &expect);
        self.record(name, v, f.peak_kb);
        Ok(())
    }

    fn record(&mut self, name: &str, verdict: Verdict, peak_kb: u64) {
        self.rows.push(CaseRow {
            name: name.to_string(),
            verdict,
            peak_kb,
        });
    }
}

/// Maps an I/O error on `path` to [`Error::Io`].
fn io(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes a case's input file.
fn write(file: &Path, bytes: impl AsRef<[u8]>) -> Result<()> {
    std::fs::write(file, bytes).map_err(io(file))
}

fn last_line(s: &str) -> String {
    s.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .chars()
        .take(160)
        .collect()
}

fn strings(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

/// `args`, then `p`.
fn then_path(args: &[&str], p: &Path) -> Vec<String> {
    let mut v = strings(args);
    v.push(path(p));
    v
}

fn path(p: &Path) -> String {
    p.display().to_string()
}

/// Two runs into one directory, resume in another world, kill -9 then resume.
fn run_dir_cases(r: &mut Runner, out: &Path, maze: &str) -> Result<()> {
    let dir = out.join("shared-run");
    // A run that does not stop at its first perfect tests, checkpointing often.
    let config = out.join("long-run.toml");
    write(&config, "tests_to_pass = 0\ncheckpoint_interval = 5000\n")?;
    let long = strings(&[
        "train",
        "--world",
        maze,
        "--max-steps",
        "5000000",
        "--config",
    ])
    .into_iter()
    .chain([path(&config), "--out".into(), path(&dir)])
    .collect::<Vec<_>>();
    let (first, first_err) = r.spawn(&long)?;
    // Wait until the first run holds the directory (its first checkpoint or lock file).
    let start = Instant::now();
    while !dir.join("run.lock").exists() && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(20));
    }
    r.case(
        "a second train into a directory in use",
        &long,
        Expect::Error(vec!["in use by another run".into(), path(&dir)]),
        Duration::from_secs(60),
    )?;
    // Let the first run write a checkpoint, then kill -9 it.
    let ck = dir.join("checkpoint.knaf");
    let start = Instant::now();
    while !ck.exists() && start.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut first = first;
    first.kill().ok(); // SIGKILL on Unix
    first.wait().ok();
    let f = std::fs::read_to_string(&first_err).unwrap_or_default();
    let v = if f.contains("panicked") {
        Verdict::Panic
    } else if !ck.exists() {
        Verdict::LostFile(path(&ck))
    } else if dir.join("policy.knaf").exists() {
        Verdict::Failed("a killed run left a policy.knaf".into())
    } else {
        Verdict::Ok
    };
    r.record("kill -9 during training keeps its checkpoint", v, 0);

    r.case(
        "resume in another world",
        &then_path(
            &["train", "--world", "worlds/round.toml", "--resume", "--out"],
            &dir,
        ),
        Expect::Error(vec!["world".into()]),
        Duration::from_secs(60),
    )?;
    r.case(
        "resume with another seed",
        &then_path(
            &["train", "--world", maze, "--seed", "7", "--resume", "--out"],
            &dir,
        ),
        Expect::Error(vec!["seed".into()]),
        Duration::from_secs(60),
    )?;
    let resumed = then_path(
        &[
            "train",
            "--world",
            maze,
            "--resume",
            "--max-steps",
            "60000",
            "--out",
        ],
        &dir,
    );
    r.case(
        "resume after kill -9",
        &resumed,
        Expect::Success,
        Duration::from_secs(300),
    )?;
    let v = if dir.join("policy.knaf").exists() {
        Verdict::Ok
    } else {
        Verdict::LostFile(path(&dir.join("policy.knaf")))
    };
    r.record("the resumed run writes its policy", v, 0);
    let stale: Vec<String> = std::fs::read_dir(&dir)
        .map_err(io(&dir))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp") || n.starts_with(".atomicwrite"))
        .collect();
    r.record(
        "no temporary files left after the resumed run",
        if stale.is_empty() {
            Verdict::Ok
        } else {
            Verdict::Failed(format!("left {stale:?}"))
        },
        0,
    );
    Ok(())
}

/// Every invalid config field: a clean error naming the field and the file.
fn config_cases(r: &mut Runner, out: &Path, maze: &str, limit: Duration) -> Result<()> {
    let cases: &[(&str, &str, &str)] = &[
        ("eps = 0", "eps = 0.0\n", "eps"),
        ("eps = -1", "eps = -1.0\n", "eps"),
        ("beta = -1", "beta = -1.0\n", "beta"),
        ("zeta = -1", "zeta = -1.0\n", "zeta"),
        ("noise = -1", "noise = -1.0\n", "noise"),
        ("l0 = -1", "l0 = -1.0\n", "l0"),
        ("gamma = 1.5", "gamma = 1.5\n", "gamma"),
        (
            "bandwidth = [1e-200]",
            "bandwidth = [1e-200]\n",
            "bandwidth",
        ),
        ("bandwidth = []", "bandwidth = []\n", "bandwidth"),
        (
            "bellman_window = 1e18",
            "bellman_window = 1000000000000000000\n",
            "bellman_window",
        ),
        ("test_steps = 0", "test_steps = 0\n", "test_steps"),
        (
            "noise_correlation = 1",
            "noise_correlation = 1.0\n",
            "noise_correlation",
        ),
        (
            "alpha.floor = nan",
            "alpha = { kind = \"exponential\", initial = 0.5, decay = 0.9, floor = nan }\n",
            "floor",
        ),
        (
            "sim.range_noise = -1",
            "[sim]\nrange_noise = -1.0\n",
            "range_noise",
        ),
        (
            "sim.range_noise = nan",
            "[sim]\nrange_noise = nan\n",
            "range_noise",
        ),
        ("sim.dt = 0", "[sim]\ndt = 0.0\n", "dt"),
        ("unknown key", "epsilon = 3.0\n", "epsilon"),
        ("not TOML", "eps = = 3\n", "config"),
    ];
    for (i, (name, text, field)) in cases.iter().enumerate() {
        let file = out.join(format!("bad-config-{i}.toml"));
        write(&file, text)?;
        let run = out.join(format!("bad-config-run-{i}"));
        r.case(
            &format!("config {name}"),
            &strings(&["train", "--world", maze, "--max-steps", "2000", "--config"])
                .into_iter()
                .chain([path(&file), "--out".into(), path(&run)])
                .collect::<Vec<_>>(),
            Expect::Error(vec![field.to_string(), path(&file)]),
            limit,
        )?;
    }
    Ok(())
}

/// Worlds the simulator cannot represent faithfully.
fn world_cases(r: &mut Runner, out: &Path, limit: Duration) -> Result<()> {
    let room = "name = \"stress\"\n[[segment]]\nname = \"wall\"\nx0 = -3.0\ny0 = -3.0\nx1 = 3.0\ny1 = -3.0\nthickness = 0.15\n";
    let cases: &[(&str, String, &str)] = &[
        (
            "a polygon point with 3 coordinates",
            "[[polygon]]\npoints = [[-1.0, -1.0, 1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]\n"
                .into(),
            "points",
        ),
        (
            "a circle at cx = 1e300",
            format!("{room}[[circle]]\nname = \"c\"\ncx = 1e300\ncy = 0.0\nr = 0.3\n"),
            "cx",
        ),
        (
            "a circle of r = 1e39",
            format!("{room}[[circle]]\nname = \"c\"\ncx = 0.0\ncy = 0.0\nr = 1e39\n"),
            "r",
        ),
        (
            "a circle of r = 1e-50",
            format!("{room}[[circle]]\nname = \"c\"\ncx = 0.0\ncy = 0.0\nr = 1e-50\n"),
            "r",
        ),
        (
            "a spawn at x = 1e300",
            format!("{room}[spawn]\nx = 1e300\ny = 0.0\nyaw = 0.0\n"),
            "x",
        ),
        ("not TOML", "[[circle]\n".into(), "world"),
    ];
    for (i, (name, text, field)) in cases.iter().enumerate() {
        let file = out.join(format!("bad-world-{i}.toml"));
        write(&file, text)?;
        r.case(
            &format!("world: {name}"),
            &strings(&["render", "--world"])
                .into_iter()
                .chain([
                    path(&file),
                    "--out".into(),
                    path(&out.join(format!("w{i}.svg"))),
                ])
                .collect::<Vec<_>>(),
            Expect::Error(vec![field.to_string(), path(&file)]),
            limit,
        )?;
    }
    // A 100,000-point polygon must be checked (or refused) quickly.
    let n = 100_000;
    let pts: Vec<String> = (0..n)
        .map(|k| {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            format!("[{:.6}, {:.6}]", 5.0 * a.cos(), 5.0 * a.sin())
        })
        .collect();
    let file = out.join("huge-polygon.toml");
    write(
        &file,
        format!(
            "name = \"huge\"\n[[polygon]]\nname = \"p\"\npoints = [{}]\n",
            pts.join(", ")
        ),
    )?;
    let f = r.run(
        &strings(&["render", "--world"])
            .into_iter()
            .chain([path(&file), "--out".into(), path(&out.join("huge.svg"))])
            .collect::<Vec<_>>(),
        Duration::from_secs(20),
    )?;
    let v = if f.timed_out {
        Verdict::Hang
    } else if f.stderr.contains("panicked") || f.code == Some(101) {
        Verdict::Panic
    } else {
        Verdict::Ok
    };
    r.record("a 100,000-point polygon (within 20 s)", v, f.peak_kb);
    Ok(())
}

/// Corrupted and truncated policy files.
fn file_cases(r: &mut Runner, policy: &Path, maze: &str, limit: Duration) -> Result<()> {
    let out = &r.dir.clone();
    let bytes = std::fs::read(policy).map_err(io(policy))?;
    let mut variants: Vec<(String, Vec<u8>)> = vec![
        ("an empty policy file".into(), Vec::new()),
        (
            "a policy file cut in half".into(),
            bytes[..bytes.len() / 2].to_vec(),
        ),
        (
            "a policy file cut by one byte".into(),
            bytes[..bytes.len() - 1].to_vec(),
        ),
    ];
    for &at in &[0usize, 7, 12, 40, bytes.len() / 3, bytes.len() - 5] {
        let mut b = bytes.clone();
        let at = at.min(b.len() - 1);
        b[at] ^= 0x20;
        variants.push((format!("a policy file with byte {at} flipped"), b));
    }
    for (i, (name, b)) in variants.into_iter().enumerate() {
        let file = out.join(format!("bad-policy-{i}.knaf"));
        write(&file, b)?;
        r.case(
            &name,
            &then_path(
                &["eval", "--world", maze, "--steps", "100", "--policy"],
                &file,
            ),
            Expect::Error(vec![path(&file)]),
            limit,
        )?;
    }
    Ok(())
}

/// Numeric flags outside their domain.
fn flag_cases(r: &mut Runner, policy: &Path, maze: &str, limit: Duration) -> Result<()> {
    let out = &r.dir.clone();
    let svg = path(&out.join("flag.svg"));
    let render = |scale: &str| -> Vec<String> {
        strings(&["render", "--world", maze, "--out", &svg, "--scale", scale])
    };
    for scale in ["0", "nan", "inf", "-80"] {
        r.case(
            &format!("render --scale {scale}"),
            &render(scale),
            Expect::Error(vec!["scale".into()]),
            limit,
        )?;
    }
    r.case(
        "figures --seeds 0",
        &then_path(&["figures", "--seeds", "0", "--out"], &out.join("figures")),
        Expect::Error(vec!["seeds".into()]),
        limit,
    )?;
    r.case(
        "eval --steps 0",
        &then_path(
            &["eval", "--world", maze, "--steps", "0", "--policy"],
            policy,
        ),
        Expect::Error(vec!["steps".into()]),
        limit,
    )?;
    Ok(())
}

/// The defects of issue 24 (Reliability II), each replayed as its report gave it.
fn reliability_ii_cases(r: &mut Runner, policy: &Path, maze: &str, limit: Duration) -> Result<()> {
    let out = &r.dir.clone();
    // 1. A new run into a finished run's directory, killed at once, loses nothing.
    let dir = out.join("replaced-run");
    let quick = then_path(
        &["train", "--world", maze, "--max-steps", "3000", "--out"],
        &dir,
    );
    let f = r.run(&quick, Duration::from_secs(120))?;
    if f.code != Some(0) {
        return Err(Error::Setup {
            what: "training the run to replace".into(),
            message: last_line(&f.stderr),
        });
    }
    let mut long = strings(&["train", "--world", maze, "--seed", "1"]);
    long.extend(strings(&["--max-steps", "600000", "--out"]));
    long.push(path(&dir));
    let (mut child, _) = r.spawn(&long)?;
    std::thread::sleep(Duration::from_millis(300));
    child.kill().map_err(io(&r.exe))?;
    child.wait().map_err(io(&r.exe))?;
    let kept = [
        dir.join("policy.knaf"),
        dir.join("previous").join("policy.knaf"),
    ];
    let v = if kept.iter().any(|p| p.exists()) {
        Verdict::Ok
    } else {
        Verdict::LostFile(path(&kept[0]))
    };
    r.record(
        "kill -9 of a new run into a finished run's directory keeps the earlier policy",
        v,
        0,
    );

    // 2. A second experiment into a directory in use is refused before any work.
    let busy = out.join("busy-experiment");
    let (mut first, _) = r.spawn(&then_path(&["train-all", "--seeds", "2", "--out"], &busy))?;
    let start = Instant::now();
    while !busy.join("run.lock").exists() && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(50));
    }
    for (command, flag) in [
        ("train-all", "--out"),
        ("generalist", "--out"),
        ("crossval", "--runs"),
    ] {
        r.case(
            &format!("{command} into a directory another train-all holds (refused at once)"),
            &then_path(&[command, flag], &busy),
            Expect::Error(vec!["in use".into(), path(&busy)]),
            Duration::from_secs(20),
        )?;
    }
    let mut heldout = strings(&["heldout", "--no-control", "--policies"]);
    heldout.extend([path(policy), "--out".into(), path(&busy)]);
    r.case(
        "heldout into a directory another train-all holds (refused at once)",
        &heldout,
        Expect::Error(vec!["in use".into(), path(&busy)]),
        Duration::from_secs(20),
    )?;
    first.kill().map_err(io(&r.exe))?;
    first.wait().map_err(io(&r.exe))?;

    // 3. Outputs never overwrite inputs.
    let suite = out.join("suite-manifest");
    std::fs::create_dir_all(&suite).map_err(io(&suite))?;
    let manifest = suite.join("manifest.toml");
    let text = "start_seed = 1\n[[world]]\nname = \"manifest\"\nfamily = \"open-room\"\nseed = 1\n";
    write(&manifest, text)?;
    r.case(
        "gen-suite with a world named manifest",
        &then_path(&["gen-suite", "--manifest"], &manifest),
        Expect::Error(vec!["manifest".into()]),
        limit,
    )?;
    if std::fs::read_to_string(&manifest).ok().as_deref() != Some(text) {
        r.record(
            "gen-suite leaves its manifest as it was",
            Verdict::LostFile(path(&manifest)),
            0,
        );
    }
    let copy = out.join("input-policy.knaf");
    std::fs::copy(policy, &copy).map_err(io(&copy))?;
    let mut args = strings(&["compose", "--policies"]);
    args.extend([path(policy), path(&copy), "--out".into(), path(&copy)]);
    r.case(
        "compose --out one of its --policies",
        &args,
        Expect::Error(vec![path(&copy)]),
        limit,
    )?;

    let world_copy = out.join("input-world.toml");
    std::fs::copy(maze, &world_copy).map_err(io(&world_copy))?;
    let mut args = strings(&["render", "--world"]);
    args.extend([path(&world_copy), "--out".into(), path(&world_copy)]);
    r.case(
        "render --out its own --world",
        &args,
        Expect::Error(vec![path(&world_copy)]),
        limit,
    )?;

    // 4. Composition scales: 30 copies of one policy.
    let mut args = strings(&["compose", "--policies"]);
    args.extend((0..30).map(|_| path(policy)));
    args.extend(["--out".into(), path(&out.join("copies.knaf"))]);
    r.case(
        "compose 30 copies of one policy (within 20 s)",
        &args,
        Expect::Success,
        Duration::from_secs(20),
    )?;

    // 5. A runaway step size is named.
    for (field, value) in [("alpha", "1e6"), ("zeta", "1e6")] {
        let config = out.join(format!("runaway-{field}.toml"));
        write(&config, format!("{field} = {value}\n"))?;
        let mut args = strings(&["train", "--world", maze, "--max-steps", "20000"]);
        args.extend(["--config".into(), path(&config), "--out".into()]);
        args.push(path(&out.join(format!("runaway-{field}"))));
        r.case(
            &format!("train with {field} = {value} names {field}"),
            &args,
            Expect::Error(vec![field.into()]),
            limit,
        )?;
    }

    // 6. gen-suite's memory does not grow with the suite.
    let big = out.join("big-suite");
    std::fs::create_dir_all(&big).map_err(io(&big))?;
    let families = [
        "open-room",
        "corridor-loop",
        "zigzag",
        "junctions",
        "furnished",
    ];
    let mut text = String::from("start_seed = 1\n");
    for i in 0..200 {
        let family = families[i % families.len()];
        text.push_str(&format!(
            "[[world]]\nname = \"w{i}\"\nfamily = \"{family}\"\nseed = {i}\n"
        ));
    }
    let manifest = big.join("manifest.toml");
    write(&manifest, &text)?;
    let f = r.run(
        &then_path(&["gen-suite", "--manifest"], &manifest),
        Duration::from_secs(120),
    )?;
    let v = match judge(&f, &Expect::Success) {
        Verdict::Ok if f.peak_kb > 100 * 1024 => {
            Verdict::Failed(format!("peak memory {} MB >= 100 MB", f.peak_kb / 1024))
        }
        v => v,
    };
    r.record("gen-suite of 200 worlds (under 100 MB)", v, f.peak_kb);

    // 7. A stale world file is not scored; repeated values.
    let stale = big.join("w0.toml");
    let world = std::fs::read_to_string(&stale).map_err(io(&stale))?;
    write(&stale, world + "# edited by hand\n")?;
    let mut heldout = strings(&["heldout", "--no-control", "--policies"]);
    heldout.extend([
        path(policy),
        "--suite".into(),
        path(&manifest),
        "--out".into(),
    ]);
    heldout.push(path(&out.join("stale-heldout")));
    r.case(
        "heldout on a suite with a stale world file",
        &heldout,
        Expect::Error(vec![path(&stale), "gen-suite".into()]),
        limit,
    )?;
    // Repeated values.
    let world = path(&out.join("repeated.toml"));
    r.case(
        "gen-world with a repeated --param",
        &strings(&[
            "gen-world",
            "--family",
            "open-room",
            "--seed",
            "1",
            "--out",
            &world,
            "--param",
            "width=5",
            "--param",
            "width=7",
        ]),
        Expect::Error(vec!["width".into()]),
        limit,
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{Expect, Finished, Verdict, judge, last_line};

    fn finished(code: Option<i32>, stderr: &str) -> Finished {
        Finished {
            code,
            stderr: stderr.into(),
            peak_kb: 1024,
            timed_out: false,
        }
    }

    fn error(needles: &[&str]) -> Expect {
        Expect::Error(needles.iter().map(|n| n.to_string()).collect())
    }

    /// Every verdict from the child's exit code, stderr and time limit.
    #[test]
    fn the_judge_tells_every_outcome_apart() {
        let clean = "error: runs/x/bad.toml: eps must be > 0\n";
        // A panic wins over what the case expected, however the child exited.
        let panicked = "thread 'main' panicked at src/main.rs:3:5:\nboom\n";
        assert_eq!(
            judge(&finished(Some(0), panicked), &Expect::Success),
            Verdict::Panic
        );
        assert_eq!(
            judge(&finished(Some(101), ""), &error(&["eps"])),
            Verdict::Panic
        );
        assert_eq!(judge(&finished(None, ""), &Expect::Success), Verdict::Panic);
        let hung = Finished {
            timed_out: true,
            ..finished(None, "")
        };
        assert_eq!(judge(&hung, &Expect::Success), Verdict::Hang);
        // Success expected.
        assert_eq!(judge(&finished(Some(0), ""), &Expect::Success), Verdict::Ok);
        assert_eq!(
            judge(&finished(Some(1), clean), &Expect::Success),
            Verdict::Failed("error: runs/x/bad.toml: eps must be > 0".into())
        );
        // A clean error expected: exit 0 is a silent acceptance; the needles are matched
        // whatever their case; a missing one is named.
        let expect = error(&["EPS", "runs/x/bad.toml"]);
        assert_eq!(
            judge(&finished(Some(0), ""), &expect),
            Verdict::SilentAcceptance
        );
        assert_eq!(judge(&finished(Some(1), clean), &expect), Verdict::Ok);
        let v = judge(&finished(Some(1), clean), &error(&["seed"]));
        assert_eq!(
            v,
            Verdict::WrongError(r#"no "seed" in "error: runs/x/bad.toml: eps must be > 0""#.into())
        );
        assert!(!v.passed() && Verdict::Ok.passed());
        assert_eq!(
            v.text(),
            format!(
                "WRONG ERROR: {}",
                r#"no "seed" in "error: runs/x/bad.toml: eps must be > 0""#
            )
        );
        assert_eq!(Verdict::SilentAcceptance.text(), "SILENTLY ACCEPTED");
        assert_eq!(Verdict::LostFile("p".into()).text(), "LOST FILE: p");
    }

    #[test]
    fn the_last_line_is_the_last_non_blank_one_cut_at_160_characters() {
        assert_eq!(last_line("a\nb\n\n  \n"), "b");
        assert_eq!(last_line(""), "");
        assert_eq!(last_line(&"x".repeat(200)).len(), 160);
    }
}
