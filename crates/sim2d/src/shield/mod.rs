//! A safety filter that reads a range scan: before each step it checks, with the robot's own
//! dynamics, that the commanded turn rate leads to a pose from which some manoeuvre stays clear
//! of every obstacle the scan shows for most of a look-ahead horizon
//! ([`ShieldParams::pass_fraction`]), and when it does not, replaces the command with the
//! nearest turn rate from which one stays clear for the whole horizon.
//!
//! The filter knows only what the scan shows: it never reads the world. Obstacles are the
//! scan's hit points, each grown into two discs on a grid in the robot's frame: a narrow one of
//! the crash distance plus the margin (plus about 1.4 cells for the grid), which the manoeuvre
//! under way must clear, and a wide one about 2.8 cells larger, which a new manoeuvre must
//! clear, so that what passes at one step still passes at the next, where the grid lies
//! differently, as long as the next scan shows nothing new (`tests/shield_invariant.rs`
//! checks this in rooms where nothing can hide; among obstacles that hide others, as in the
//! paper's Maze, about one passing step in a hundred is followed by a shorter manoeuvre). A
//! new manoeuvre must also stay where the scan sees free space (unless
//! [`ShieldParams::unseen_is_free`]). A manoeuvre is one turn rate held for a while and then
//! another (a circle at the turn limit is the longest-lived escape), all at the robot's
//! constant speed. When the robot is inside the narrow margin already (range noise can show a
//! wall it drives beside a little nearer than it is), the filter falls back on exact distances:
//! the turn rate nearest the command that does not bring the robot nearer the hits.
//!
//! ```
//! use sim2d::{EnvParams, Shield, ShieldParams, World};
//!
//! // A 4 x 4 m box, the robot 1.1 m from its east wall and facing it.
//! let walls = [(0.0, 2.0, 4.2, 0.2), (0.0, -2.0, 4.2, 0.2), (2.0, 0.0, 0.2, 4.2), (-2.0, 0.0, 0.2, 4.2)];
//! let mut text = String::from("name = \"box\"\nspawn = { x = 0.8, y = 0.0, yaw = 0.0 }\n");
//! for (cx, cy, length, thickness) in walls {
//!     text += &format!("[[box]]\ncx = {cx}\ncy = {cy}\nlength = {length}\nthickness = {thickness}\n");
//! }
//! let world = World::from_toml_str(&text, "example")?;
//! let params = EnvParams::default();
//! let shield = Shield::new(&ShieldParams::default(), params.robot(), params.crash().distance())?;
//! let mut state = shield.state();
//! let robot = params.robot();
//! let mut pose = world.spawn();
//! let mut turned = 0;
//! // Straight ahead would reach the wall in 7 s; the filter turns away in time.
//! for _ in 0..500 {
//!     let scan = shield.lidar().scan(&world, pose);
//!     let v = shield.filter(&scan, 0.0, &mut state);
//!     turned += usize::from(v.overridden);
//!     pose = pose.advance(robot.speed, v.action, robot.dt);
//!     assert!(world.clearance(pose.x, pose.y) > 0.2);
//! }
//! assert!(turned > 0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::VecDeque;
use std::f64::consts::PI;

use crate::env::EnvParams;
use crate::error::{Error, ParamProblem, Result, positive};
use crate::lidar::{Lidar, LidarParams};
use crate::pose::Pose;
use crate::robot::RobotParams;

mod params;
mod scan;
#[cfg(test)]
mod tests;

pub use params::ShieldParams;
pub use scan::{NOISE_SEED_MIX, ShieldScan};

/// What the filter decided for one command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// The turn rate to apply, rad/s (the command when it passed).
    pub action: f64,
    /// `true` when the command was replaced.
    pub overridden: bool,
    /// Steps the manoeuvre behind `action` stays clear, capped at the horizon: for a command
    /// that passed, the first found that clears the pass check
    /// ([`ShieldParams::pass_fraction`] of the horizon), so at least that; else the best.
    pub survival: usize,
}

/// What [`Shield::filter`] keeps between the steps of an episode: the manoeuvre it last found
/// clear (followed when nothing else is), and its buffers, so that filtering allocates
/// nothing. Made by [`Shield::state`]; [`ShieldState::reset`] it when an episode starts.
#[derive(Clone, Debug)]
pub struct ShieldState {
    /// The obstacles of the last scan.
    grid: Grid,
    /// The manoeuvre that passed last, tried first (it usually passes again).
    hint: Option<usize>,
    /// Per ray, the shortest range of it and its two neighbours, less the crash distance.
    seen: Vec<f64>,
    /// The turn rates of the last clear manoeuvre still ahead, the next one first.
    plan: VecDeque<f64>,
    /// The last resort's hit points near the robot (robot frame, metres).
    near: Vec<(f64, f64)>,
}

impl ShieldState {
    /// Forgets the last manoeuvre (the robot was moved).
    pub fn reset(&mut self) {
        self.plan.clear();
        self.hint = None;
    }
}

/// The obstacle grid of one scan. A cell is blocked for new manoeuvres when it lies in the
/// wide disc of some hit's cell, and for the manoeuvre under way when it lies in the narrow
/// one. Rather than stamping every disc (most of the grid is never asked about), the hits'
/// cells are sorted into square tiles as wide as the wide disc's radius, and a cell is
/// worked out from the hits of the tiles about it the first time it is asked about in a
/// scan. (Stamping the discs into a tile when one of its cells is first asked about took
/// longer on the bench: a hit's disc reaches nine tiles.)
#[derive(Clone, Debug)]
struct Grid {
    /// Per cell, `4 epoch + k` once worked out in scan `epoch` ([`CLEAR`], [`WIDE`] or
    /// [`NARROW`]); older values are earlier scans', so it is never cleared.
    memo: Vec<u32>,
    epoch: u32,
    /// The hits' cells `(x, y)` of this scan, tile by tile.
    hits: Vec<(i32, i32)>,
    /// Per tile, where its hits start in `hits` (and one more entry, `hits.len()`).
    start: Vec<u32>,
    /// The hits' cells in scan order, with their tiles.
    unsorted: Vec<(u32, i32, i32)>,
}

/// A cell no hit's wide disc reaches.
const CLEAR: u32 = 1;
/// A cell some hit's wide disc reaches, but no narrow one.
const WIDE: u32 = 2;
/// A cell some hit's narrow disc reaches.
const NARROW: u32 = 3;

/// A manoeuvre after its first step: candidate `first` held for `hold` steps, then `then`
/// for `turn` steps (to the horizon when `usize::MAX`), then straight ahead.
#[derive(Clone, Copy, Debug)]
struct Manoeuvre {
    first: usize,
    hold: usize,
    then: f64,
    turn: usize,
}

impl Manoeuvre {
    /// The turn rate at step `k >= 1`, given the candidates' rates.
    fn rate(&self, k: usize, candidate: impl Fn(usize) -> f64) -> f64 {
        if k <= self.hold {
            candidate(self.first)
        } else if k - self.hold <= self.turn {
            self.then
        } else {
            0.0
        }
    }
}

/// The filter, built once for a robot and crash distance. `Send` and `Sync`.
#[derive(Clone, Debug)]
pub struct Shield {
    params: ShieldParams,
    robot: RobotParams,
    crash_distance: f64,
    lidar: Lidar,
    /// The first-step turn rates the tables are built for (the command is checked as the
    /// nearest of them); every `LEVELS_PER_CANDIDATE`-th is a candidate.
    levels: Vec<f64>,
    /// Each manoeuvre's turn rates after the first step. The first `candidates` hold their
    /// rate throughout.
    rates: Vec<Manoeuvre>,
    /// Per first-step level and manoeuvre, the grid cell of each of its `horizon` poses
    /// (the first step's first); `u32::MAX` off the grid.
    cells: Vec<u32>,
    /// Cells from the grid's centre to its edge.
    half: i64,
    /// Per row offset `dy` in `-r..=r`, the half-width of the blocked disc, in cells: for
    /// new manoeuvres (`strict`) and for the one under way (`lenient`).
    strict: Vec<i64>,
    lenient: Vec<i64>,
    /// The side of the grid's tiles, cells (the wide disc's radius), and tiles per side.
    tile: i64,
    tiles: i64,
    /// Hit points further away than this cannot block any manoeuvre.
    reach: f64,
    /// The wide disc's radius, metres: farther from every hit is as good as can be for the
    /// last resort.
    wide: f64,
    /// `(cos, sin)` of each ray's angle.
    ray_dirs: Vec<(f64, f64)>,
    /// Per cell, the distance of the cell's far corner from the robot and the nearest ray.
    cell_rays: Vec<(f32, u16)>,
}

/// The index of the cell of `(x, y)` (robot frame, metres) in a grid of `cell`-metre cells
/// reaching `half` cells from the robot each way, if it lies on the grid.
fn grid_cell(x: f64, y: f64, cell: f64, half: i64) -> Option<usize> {
    let ix = (x / cell).round() as i64 + half;
    let iy = (y / cell).round() as i64 + half;
    let side = 2 * half + 1;
    ((0..side).contains(&ix) && (0..side).contains(&iy)).then(|| (iy * side + ix) as usize)
}

/// Steps the last resort of [`Shield::filter`] looks ahead (3 s at the default time step).
pub const RECOVERY_STEPS: usize = 30;

/// Least distances (metres) within this of the largest count as equal in the last resort of
/// [`Shield::filter`], which then takes the one nearest the command.
pub const RECOVERY_TIE: f64 = 0.005;

/// First-step levels per gap between two candidates.
const LEVELS_PER_CANDIDATE: usize = 4;

/// The most candidate turn rates.
pub const MAX_CANDIDATES: usize = 64;

/// The most first-step levels.
const MAX_LEVELS: usize = LEVELS_PER_CANDIDATE * (MAX_CANDIDATES - 1) + 1;

/// The longest look-ahead, in steps.
pub const MAX_HORIZON: usize = 10_000;

/// The most cells of the obstacle grid (the grid reaches the look-ahead's travel plus the
/// margins each way: 0.03 m cells and 20 s give 229 x 229).
const MAX_GRID_CELLS: u64 = 1 << 22;

/// The most entries of the table of every manoeuvre's cells (33 first-step levels x 153
/// manoeuvres x 200 steps by default: 1.0 M).
const MAX_TABLE_ENTRIES: u64 = 1 << 26;

impl Shield {
    /// A filter for `robot` that keeps the robot's centre at least `crash_distance` plus the
    /// margin from every obstacle the scan shows.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the setting: no rays, no candidate, a horizon under 2
    /// steps, a non-positive or non-finite cell, range or crash distance, a negative margin.
    pub fn new(params: &ShieldParams, robot: &RobotParams, crash_distance: f64) -> Result<Self> {
        params.validate()?;
        robot.validate()?;
        positive("crash distance", crash_distance)?;
        let bad = |p: ParamProblem| Err(Error::InvalidParam(p));
        let w = robot.max_turn_rate;
        let n = params.candidates;
        let nl = LEVELS_PER_CANDIDATE * (n - 1) + 1;
        let levels: Vec<f64> = (0..nl)
            .map(|i| -w + 2.0 * w * i as f64 / (nl - 1) as f64)
            .collect();
        let candidate = |j: usize| levels[LEVELS_PER_CANDIDATE * j];
        let horizon = params.horizon;
        // Held throughout (each candidate), then held for a while and switched to a limit or
        // straight ahead (with `corners`, also to a limit for 45 or 90 degrees and then
        // straight ahead).
        let held = |j: usize, hold: usize, then: f64, turn: usize| Manoeuvre {
            first: j,
            hold,
            then,
            turn,
        };
        let mut rates: Vec<Manoeuvre> = (0..n)
            .map(|j| held(j, horizon, candidate(j), usize::MAX))
            .collect();
        let corners: &[usize] = if params.corners {
            &[
                (PI / 4.0 / (w * robot.dt)).round() as usize,
                (PI / 2.0 / (w * robot.dt)).round() as usize,
            ]
        } else {
            &[]
        };
        for hold in [5, 10, 20, 35, 50, 80] {
            if hold + 1 >= horizon {
                continue;
            }
            for j in 0..n {
                for then in [-w, 0.0, w] {
                    if then != candidate(j) {
                        rates.push(held(j, hold, then, usize::MAX));
                    }
                }
            }
            for &turn in corners {
                if turn == 0 || hold + 1 + turn >= horizon {
                    continue;
                }
                for j in 0..n {
                    for then in [-w, w] {
                        if then != candidate(j) {
                            rates.push(held(j, hold, then, turn));
                        }
                    }
                }
            }
        }
        let d = crash_distance + params.margin;
        let h = params.cell;
        // A point q in a cell whose centre c is blocked by hit p (in cell centre pc) when
        // |c - pc| <= d + sqrt(2) h covers every q within d of p: |q - c| and |p - pc| are
        // each at most h / sqrt(2). A manoeuvre clear at one step may not be at the next,
        // where the grid lies differently: new manoeuvres are checked with 2 sqrt(2) h more
        // (clear then means farther than d + 2 sqrt(2) h from every hit), so that the one
        // under way stays clear at every later step unless the scan shows something new.
        let q = std::f64::consts::SQRT_2 * h;
        let disc = |radius: f64| {
            let r = radius / h;
            let ri = r.floor() as i64;
            (-ri..=ri)
                .map(|dy| ((r * r - (dy * dy) as f64).max(0.0)).sqrt().floor() as i64)
                .collect::<Vec<_>>()
        };
        let travel = horizon as f64 * robot.speed * robot.dt;
        let reach = travel + d + 4.0 * q;
        // Checked before anything of these sizes is allocated.
        let half_cells = (reach / h).ceil() + 1.0;
        let grid_cells = (2.0 * half_cells + 1.0).powi(2);
        if grid_cells.is_nan() || grid_cells > MAX_GRID_CELLS as f64 {
            return bad(ParamProblem::TooLarge {
                what: "the shield's obstacle grid",
                size: grid_cells.min(u64::MAX as f64) as u64,
                max: MAX_GRID_CELLS,
                hint: "use larger shield cells, a shorter horizon or a smaller margin",
            });
        }
        let table = (nl * rates.len()) as u64 * horizon as u64;
        if table > MAX_TABLE_ENTRIES {
            return bad(ParamProblem::TooLarge {
                what: "the shield's manoeuvre table",
                size: table,
                max: MAX_TABLE_ENTRIES,
                hint: "use fewer shield candidates or a shorter horizon",
            });
        }
        let half = half_cells as i64;
        let strict = disc(d + 3.0 * q);
        let lenient = disc(d + q);
        let tile = ((strict.len() / 2) as i64).max(1);
        let tiles = (2 * half + 1 + tile - 1) / tile;
        // No hit beyond `reach` blocks a cell, and every cell a manoeuvre visits lies within
        // `travel + h` of the robot: a scan that stops at `reach` plus the crash distance
        // decides the same, and its rays stop early.
        let range = params.max_range.min(reach + crash_distance);
        let angles = (0..params.rays)
            .map(|i| -PI + 2.0 * PI * i as f64 / params.rays as f64)
            .collect();
        let lidar = Lidar::new(LidarParams::with_angles(angles).max_range(range))?;
        let ray_dirs = lidar
            .scan_angles()
            .iter()
            .map(|a| {
                let (s, c) = a.sin_cos();
                (c, s)
            })
            .collect();
        let side = 2 * half + 1;
        let cell_of = |x: f64, y: f64| grid_cell(x, y, h, half).map_or(u32::MAX, |c| c as u32);
        let mut cells = Vec::with_capacity(nl * rates.len() * horizon);
        for &first in &levels {
            let start = robot.step(Pose::default(), first);
            for m in &rates {
                let mut p = start;
                cells.push(cell_of(p.x, p.y));
                for k in 1..horizon {
                    p = robot.step(p, m.rate(k, candidate));
                    cells.push(cell_of(p.x, p.y));
                }
            }
        }
        let nr = params.rays as f64;
        let mut cell_rays = Vec::with_capacity((side * side) as usize);
        for iy in 0..side {
            for ix in 0..side {
                let (x, y) = (((ix - half) as f64) * h, ((iy - half) as f64) * h);
                let k = ((y.atan2(x) + PI) / (2.0 * PI) * nr).round() as usize % params.rays;
                let far = (x.hypot(y) + std::f64::consts::FRAC_1_SQRT_2 * h) as f32;
                cell_rays.push((far, k as u16));
            }
        }
        Ok(Self {
            params: params.clone(),
            robot: *robot,
            crash_distance,
            lidar,
            levels,
            rates,
            cells,
            half,
            strict,
            lenient,
            tile,
            tiles,
            reach,
            wide: d + 3.0 * q,
            ray_dirs,
            cell_rays,
        })
    }

    /// A filter of `params` for the robot and crash distance of `env`: the shield
    /// [`Shield::check_env`] accepts for `env`.
    ///
    /// # Errors
    /// As [`Shield::new`].
    pub fn for_env(params: &ShieldParams, env: &EnvParams) -> Result<Self> {
        Self::new(params, env.robot(), env.crash().distance())
    }

    /// Checks that this filter was built for the robot and crash distance of `env` (a filter
    /// for another robot would check manoeuvres that robot cannot drive).
    ///
    /// # Errors
    /// [`Error::InvalidParam`] with [`ParamProblem::ShieldMismatch`] naming the first
    /// setting that differs (`speed`, `max_turn_rate`, `dt`, `radius` or `crash distance`)
    /// and both values.
    pub fn check_env(&self, env: &EnvParams) -> Result<()> {
        let (mine, theirs) = (self.robot, env.robot());
        for (field, shield, env) in [
            ("speed", mine.speed, theirs.speed),
            ("max_turn_rate", mine.max_turn_rate, theirs.max_turn_rate),
            ("dt", mine.dt, theirs.dt),
            ("radius", mine.radius, theirs.radius),
            (
                "crash distance",
                self.crash_distance,
                env.crash().distance(),
            ),
        ] {
            if shield != env {
                return Err(ParamProblem::ShieldMismatch { field, shield, env }.into());
            }
        }
        Ok(())
    }

    /// The robot it was built for.
    #[must_use]
    pub fn robot(&self) -> &RobotParams {
        &self.robot
    }

    /// The crash distance it was built for, metres.
    #[must_use]
    pub fn crash_distance(&self) -> f64 {
        self.crash_distance
    }

    /// The settings.
    #[must_use]
    pub fn params(&self) -> &ShieldParams {
        &self.params
    }

    /// The filter's lidar: scan with it at the robot's pose to get what [`Shield::filter`]
    /// reads.
    #[must_use]
    pub fn lidar(&self) -> &Lidar {
        &self.lidar
    }

    /// Buffers for [`Shield::filter`].
    #[must_use]
    pub fn state(&self) -> ShieldState {
        let side = (2 * self.half + 1) as usize;
        let rays = self.lidar.scan_len();
        ShieldState {
            grid: Grid {
                memo: vec![0; side * side],
                epoch: 0,
                hits: Vec::with_capacity(rays),
                start: vec![0; (self.tiles * self.tiles) as usize + 1],
                unsorted: Vec::with_capacity(rays),
            },
            hint: None,
            seen: vec![0.0; self.lidar.scan_len()],
            plan: VecDeque::with_capacity(self.params.horizon),
            near: Vec::with_capacity(self.lidar.scan_len()),
        }
    }

    /// Checks turn rate `action` (clipped to the turn limit) against `scan`, a scan of
    /// [`Shield::lidar`] at the robot's pose, and returns the turn rate to apply:
    ///
    /// 1. `action` itself when some manoeuvre from the pose it leads to stays clear of the
    ///    wide discs for the horizon (its [`ShieldParams::pass_fraction`]);
    /// 2. else the candidate turn rate (with [`ShieldParams::fine`], first-step level)
    ///    nearest `action` for which one does for the horizon;
    /// 3. else the rest of the manoeuvre kept from an earlier step (its last turn rate held
    ///    on), when it stays clear of the narrow discs at least as long as any new one does;
    /// 4. else the turn rate (`action` or a candidate) whose best manoeuvre stays clear of the
    ///    narrow discs longest, the nearest `action` among equals;
    /// 5. when not even the first step clears the narrow discs and there is no manoeuvre
    ///    under way (range noise can show the hits of a wall the robot drives beside a little
    ///    nearer than they are), the turn rate that, held for [`RECOVERY_STEPS`], keeps the
    ///    largest least distance from the hits (measured exactly, not on the grid; distances
    ///    beyond the wide disc's radius count as equal), the nearest `action` among those
    ///    within [`RECOVERY_TIE`] of the largest.
    ///
    /// The manoeuvre behind the answer is kept in `state` for step 3 of later calls.
    ///
    /// # Panics
    /// If `scan` is not [`Lidar::scan_len`] long or `action` is NaN.
    #[track_caller]
    pub fn filter(&self, scan: &[f64], action: f64, state: &mut ShieldState) -> Verdict {
        assert_eq!(
            scan.len(),
            self.lidar.scan_len(),
            "Shield::filter: scan length"
        );
        assert!(!action.is_nan(), "Shield::filter: action is NaN");
        self.mark(scan, state);
        let n = scan.len();
        for (i, seen) in state.seen.iter_mut().enumerate() {
            let r = |j: usize| {
                let r = scan[j % n];
                if r.is_finite() {
                    r
                } else {
                    self.params.max_range
                }
            };
            *seen = r(i + n - 1).min(r(i)).min(r(i + 1)) - self.crash_distance;
        }
        let w = self.robot.max_turn_rate;
        let action = self.robot.clip(action);
        let horizon = self.params.horizon;
        let nl = self.levels.len();
        let level = (((action + w) / (2.0 * w) * (nl - 1) as f64).round() as usize).min(nl - 1);
        let pass = ((self.params.pass_fraction * horizon as f64).ceil() as usize).clamp(1, horizon);
        let need = horizon;
        let (survival, m) = self.survival(level, state, true, pass);
        if survival >= pass {
            state.hint = m;
            self.keep(m, &mut state.plan);
            return Verdict {
                action,
                overridden: false,
                survival,
            };
        }
        // The choices (first-step levels) nearest the command first (the lower turn rate
        // first among equals).
        let (n, stride) = if self.params.fine {
            (nl, 1)
        } else {
            (self.params.candidates, LEVELS_PER_CANDIDATE)
        };
        let mut order = [0usize; MAX_LEVELS];
        for (j, o) in order.iter_mut().enumerate().take(n) {
            *o = j * stride;
        }
        let away = |l: usize| (self.levels[l] - action).abs();
        order[..n].sort_by(|&a, &b| away(a).total_cmp(&away(b)).then(a.cmp(&b)));
        // The choice whose best manoeuvre stays clear longest, the nearest the command
        // among equals; the command itself when nothing beats it. The first choice in
        // `order` that clears `need` is that one, so the search stops there.
        let best = |state: &mut ShieldState, strict: bool, first: (usize, Option<usize>)| {
            if first.0 >= need {
                return (action, first.0, first.1);
            }
            let mut found = [(0, None); MAX_LEVELS];
            for &l in &order[..n] {
                let (s, m) = self.survival(l, state, strict, need);
                if s >= need {
                    return (self.levels[l], s, m);
                }
                found[l] = (s, m);
            }
            let mut best = (action, first.0, first.1);
            for l in (0..n).map(|j| j * stride) {
                let (s, m) = found[l];
                let u = self.levels[l];
                if s > best.1 || (s == best.1 && (u - action).abs() < (best.0 - action).abs()) {
                    best = (u, s, m);
                }
            }
            best
        };
        let mut chosen = best(state, true, (survival, m));
        if chosen.1 < need {
            // Nothing new clears the wide margin: the manoeuvre under way, or whatever lasts
            // longest with the narrow one.
            let plan = self.plan_survival(state);
            let first = self.survival(level, state, false, need);
            chosen = best(state, false, first);
            if plan > 0 && plan >= chosen.1 {
                let u = state.plan.pop_front().expect("a clear plan is not empty");
                if state.plan.is_empty() {
                    state.plan.push_back(u);
                }
                return Verdict {
                    action: u,
                    overridden: u != action,
                    survival: plan,
                };
            }
            if chosen.1 == 0 {
                let u = self.recover(scan, action, &order[..n], state);
                state.plan.clear();
                state.hint = None;
                return Verdict {
                    action: u,
                    overridden: u != action,
                    survival: 0,
                };
            }
        }
        self.keep(chosen.2, &mut state.plan);
        Verdict {
            action: chosen.0,
            overridden: chosen.0 != action,
            survival: chosen.1,
        }
    }

    /// Step 5 of [`Shield::filter`]: of `action` and the candidates (`order`, nearest `action`
    /// first), the turn rate that, held, keeps the largest least distance from the hits of
    /// `scan` over the next [`RECOVERY_STEPS`], the first within [`RECOVERY_TIE`] of the
    /// largest.
    fn recover(&self, scan: &[f64], action: f64, order: &[usize], state: &mut ShieldState) -> f64 {
        let (speed, dt) = (self.robot.speed, self.robot.dt);
        // Distances are capped at the wide disc's radius, so hits farther than `within` from
        // the robot cannot count.
        let far = self.wide;
        let within = RECOVERY_STEPS as f64 * speed * dt + far;
        state.near.clear();
        for (&r, &(c, s)) in scan.iter().zip(&self.ray_dirs) {
            if r.is_finite() && r <= within && r < self.lidar.params().max_range {
                state.near.push((r * c, r * s));
            }
        }
        let least = |u: f64| {
            let mut p = Pose::default();
            let mut least = far * far;
            for _ in 0..RECOVERY_STEPS {
                p = self.robot.step(p, u);
                for &(x, y) in &state.near {
                    least = least.min((x - p.x).powi(2) + (y - p.y).powi(2));
                }
            }
            least.sqrt()
        };
        let mut scored = [(0.0, 0.0); MAX_LEVELS + 1];
        scored[0] = (action, least(action));
        for (k, &l) in order.iter().enumerate() {
            let u = self.levels[l];
            scored[k + 1] = (u, least(u));
        }
        let scored = &scored[..=order.len()];
        let top = scored.iter().map(|s| s.1).fold(f64::NEG_INFINITY, f64::max);
        scored
            .iter()
            .find(|s| s.1 >= top - RECOVERY_TIE)
            .map_or(action, |s| s.0)
    }

    /// Makes manoeuvre `m` (if any) the plan: its turn rates after the first step (the last
    /// held on when they run out).
    fn keep(&self, m: Option<usize>, plan: &mut VecDeque<f64>) {
        plan.clear();
        if let Some(m) = m {
            let m = self.rates[m];
            let candidate = |j: usize| self.levels[LEVELS_PER_CANDIDATE * j];
            plan.extend((1..self.params.horizon).map(|k| m.rate(k, candidate)));
        }
    }

    /// Steps the plan stays clear from the robot's pose (its last turn rate held on), up to
    /// the horizon; 0 for no plan.
    fn plan_survival(&self, state: &mut ShieldState) -> usize {
        let Some(&last) = state.plan.back() else {
            return 0;
        };
        let mut p = Pose::default();
        for k in 0..self.params.horizon {
            let u = state.plan.get(k).copied().unwrap_or(last);
            p = self.robot.step(p, u);
            if self
                .cell(p.x, p.y)
                .is_none_or(|c| self.status(&mut state.grid, c) == NARROW)
            {
                return k;
            }
        }
        self.params.horizon
    }

    fn cell(&self, x: f64, y: f64) -> Option<usize> {
        grid_cell(x, y, self.params.cell, self.half)
    }

    /// Starts a new epoch of the grid with the hits of `scan`: their cells, each once where
    /// consecutive hits share one, sorted into the tiles.
    fn mark(&self, scan: &[f64], state: &mut ShieldState) {
        let g = &mut state.grid;
        if g.epoch >= u32::MAX / 4 - 1 {
            g.memo.fill(0);
            g.epoch = 0;
        }
        g.epoch += 1;
        let h = self.params.cell;
        g.unsorted.clear();
        let mut last = None;
        for (&r, &(c, s)) in scan.iter().zip(&self.ray_dirs) {
            if !r.is_finite() || r > self.reach || r >= self.lidar.params().max_range {
                continue;
            }
            let at = (
                (r * c / h).round() as i64 + self.half,
                (r * s / h).round() as i64 + self.half,
            );
            if last == Some(at) {
                continue;
            }
            last = Some(at);
            // Within `reach` of the robot, so on the grid.
            let b = (at.1 / self.tile) * self.tiles + at.0 / self.tile;
            g.unsorted.push((b as u32, at.0 as i32, at.1 as i32));
        }
        // A counting sort by tile.
        g.start.fill(0);
        for &(b, _, _) in &g.unsorted {
            g.start[b as usize + 1] += 1;
        }
        for i in 1..g.start.len() {
            g.start[i] += g.start[i - 1];
        }
        g.hits.clear();
        g.hits.resize(g.unsorted.len(), (0, 0));
        for &(b, x, y) in &g.unsorted {
            // `start[b]` is the next free place of tile `b` until every hit is placed, and
            // then the start of tile `b + 1`: shifted back below.
            let at = &mut g.start[b as usize];
            g.hits[*at as usize] = (x, y);
            *at += 1;
        }
        for i in (1..g.start.len()).rev() {
            g.start[i] = g.start[i - 1];
        }
        g.start[0] = 0;
    }

    /// What blocks cell `c` of the grid ([`CLEAR`], [`WIDE`] or [`NARROW`]): worked out from
    /// the hits of the tiles the wide disc about it reaches the first time it is asked in an
    /// epoch, remembered after.
    fn status(&self, g: &mut Grid, c: usize) -> u32 {
        let m = g.memo[c];
        if m >> 2 == g.epoch {
            return m & 3;
        }
        let side = 2 * self.half + 1;
        let (cx, cy) = ((c as i64 % side), (c as i64 / side));
        let ri = (self.strict.len() / 2) as i64;
        let rl = (self.lenient.len() / 2) as i64;
        let (bx0, bx1) = (
            (cx - ri).max(0) / self.tile,
            (cx + ri).min(side - 1) / self.tile,
        );
        let (by0, by1) = (
            (cy - ri).max(0) / self.tile,
            (cy + ri).min(side - 1) / self.tile,
        );
        let mut k = CLEAR;
        'search: for by in by0..=by1 {
            // The tiles of a row lie one after the other in `hits`.
            let row = by * self.tiles;
            let (from, to) = (
                g.start[(row + bx0) as usize],
                g.start[(row + bx1 + 1) as usize],
            );
            for &(x, y) in &g.hits[from as usize..to as usize] {
                let (dx, dy) = ((cx - i64::from(x)).abs(), cy - i64::from(y));
                if dy.abs() <= rl && dx <= self.lenient[(dy + rl) as usize] {
                    k = NARROW;
                    break 'search;
                }
                if dy.abs() <= ri && dx <= self.strict[(dy + ri) as usize] {
                    k = WIDE;
                }
            }
        }
        g.memo[c] = 4 * g.epoch + k;
        k
    }

    /// Steps the best manoeuvre starting with first-step level `level` stays clear (the
    /// first step included), capped at the horizon, and which manoeuvre that is (none when the
    /// first step is blocked).
    fn survival(
        &self,
        level: usize,
        state: &mut ShieldState,
        strict: bool,
        need: usize,
    ) -> (usize, Option<usize>) {
        let (grid, seen) = (&mut state.grid, &state.seen);
        let mut blocked = |c: u32| self.blocked(grid, seen, strict, c);
        let horizon = self.params.horizon;
        let m_count = self.rates.len();
        let path = |m: usize| {
            let at = (level * m_count + m) * horizon;
            &self.cells[at..at + horizon]
        };
        if blocked(path(0)[0]) {
            return (0, None);
        }
        let mut clear_from = |m: usize, from: usize| {
            path(m)[from..]
                .iter()
                .position(|&c| blocked(c))
                .map_or(horizon, |k| from + k)
        };
        if let Some(m) = state.hint {
            let k = clear_from(m, 1);
            if k >= need {
                return (k, Some(m));
            }
        }
        // Each candidate held throughout, then the switches after a prefix that is clear.
        let n = self.params.candidates;
        let mut held = [0usize; MAX_CANDIDATES];
        let mut best = (1, None);
        for (j, held) in held.iter_mut().enumerate().take(n) {
            let k = clear_from(j, 1);
            *held = k;
            if k > best.0 {
                best = (k, Some(j));
                if k >= need {
                    return best;
                }
            }
        }
        for m in n..m_count {
            let Manoeuvre { first: j, hold, .. } = self.rates[m];
            if held[j] <= hold {
                // Blocked before the switch: no better than holding on.
                continue;
            }
            let k = clear_from(m, hold + 1);
            if k > best.0 {
                best = (k, Some(m));
                if k >= need {
                    return best;
                }
            }
        }
        best
    }

    /// Whether grid cell `c` (`u32::MAX`: off the grid) is blocked for new manoeuvres
    /// (`strict`) or for the one under way.
    fn blocked(&self, grid: &mut Grid, seen: &[f64], strict: bool, c: u32) -> bool {
        c == u32::MAX || {
            let c = c as usize;
            (!self.params.unseen_is_free && {
                let (far, ray) = self.cell_rays[c];
                f64::from(far) > seen[usize::from(ray)]
            }) || {
                let k = self.status(grid, c);
                k == NARROW || (strict && k == WIDE)
            }
        }
    }
}
