//! Drivability: a state-lattice viability kernel (the poses from which the robot can drive
//! forever without crashing) and the enclosure check of a world.

use std::f64::consts::TAU;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

use crate::error::{ParamProblem, Result, positive};
use crate::pose::{Pose, wrap_angle};
use crate::robot::RobotParams;
use crate::world::{DEFAULT_CRASH_DISTANCE, World};

/// The lattice of [`Drivability::check`]: the robot, the crash distance and the resolution.
///
/// The check discretises poses into cells of `cell` metres and `yaw_bins` headings. A
/// transition drives `steps` steps of the robot's `dt` at one of five turn rates,
/// `{-1, -1/2, 0, 1/2, 1} x max_turn_rate`, each rounded toward zero to a whole number of yaw
/// bins per transition (so every lattice transition is one the robot can drive, and a
/// transition ends exactly on a yaw bin). Defaults: the paper's robot, a 0.2 m crash distance,
/// 0.05 m cells, 64 yaw bins, 10 steps (1 s), no extra margin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatticeParams {
    /// Speed, turn-rate limit and step length (its `radius` is not used: the crash distance is).
    pub robot: RobotParams,
    /// A pose crashes when its clearance is below this, metres (default 0.2).
    pub crash_distance: f64,
    /// Cell side, metres (default 0.05; 0.02 to 0.2 allowed).
    pub cell: f64,
    /// Heading bins (default 64; 8 to 256 allowed).
    pub yaw_bins: usize,
    /// Simulator steps per transition (default 10, i.e. 1 s at dt = 0.1; 1 to 100 allowed).
    pub steps: usize,
    /// Clearance added to the discretisation margin, metres (default 0).
    pub extra_margin: f64,
}

impl Default for LatticeParams {
    fn default() -> Self {
        Self {
            robot: RobotParams::default(),
            crash_distance: DEFAULT_CRASH_DISTANCE,
            cell: 0.05,
            yaw_bins: 64,
            steps: 10,
            extra_margin: 0.0,
        }
    }
}

impl LatticeParams {
    fn validate(&self) -> Result<(), ParamProblem> {
        positive("robot.speed", self.robot.speed)?;
        positive("robot.max_turn_rate", self.robot.max_turn_rate)?;
        positive("robot.dt", self.robot.dt)?;
        positive("crash_distance", self.crash_distance)?;
        let range = |name, value: f64, min: f64, max: f64| {
            if value.is_finite() && (min..=max).contains(&value) {
                Ok(())
            } else {
                Err(ParamProblem::OutOfRange {
                    name,
                    value,
                    min,
                    max,
                })
            }
        };
        range("cell", self.cell, 0.02, 0.2)?;
        range("yaw_bins", self.yaw_bins as f64, 8.0, 256.0)?;
        range("steps", self.steps as f64, 1.0, 100.0)?;
        range("extra_margin", self.extra_margin, 0.0, 1.0)?;
        Ok(())
    }

    /// The lattice's turn rate for `fraction` (one of `RATES`) of the turn limit, rounded
    /// toward zero to a whole number `dk` of yaw bins per transition: `(dk, rate)`.
    fn lattice_rate(&self, fraction: f64) -> (i32, f64) {
        let duration = self.steps as f64 * self.robot.dt;
        let bin = TAU / self.yaw_bins as f64;
        let dk = (fraction * self.robot.max_turn_rate * duration / bin).trunc();
        (dk as i32, dk * bin / duration)
    }

    /// The clearance margin added to the crash distance on every lattice arc, metres:
    /// the offset of a real pose from its cell centre (`cell / sqrt 2`), the clearance grid's
    /// spacing (`cell / 2 / sqrt 2`, the grid holds clearance at half-cell spacing and
    /// clearance is 1-Lipschitz), the heading's offset from its bin centre swept over one
    /// transition (`speed x duration x bin / 2`), plus `extra_margin`.
    #[must_use]
    pub fn margin(&self) -> f64 {
        let duration = self.steps as f64 * self.robot.dt;
        let bin = TAU / self.yaw_bins as f64;
        self.cell * std::f64::consts::FRAC_1_SQRT_2 * 1.5
            + self.robot.speed * duration * 0.5 * bin
            + self.extra_margin
    }
}

/// What [`Drivability::check`] found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report {
    /// Lattice states (cells x yaw bins) over the world's bounds.
    pub states: usize,
    /// States of the spawn's free region (see [`Drivability`]) whose cell centre is at least
    /// the crash distance from every obstacle.
    pub free_states: usize,
    /// States in the viability kernel.
    pub viable_states: usize,
    /// `viable_states / free_states` (0 when nothing is free).
    pub viable_fraction: f64,
    /// Whether the spawn pose's lattice state is in the kernel.
    pub spawn_viable: bool,
    /// Whether the free cells reachable from the spawn (8-connected, counting a cell free
    /// when it may hold a point at the crash distance) stay off the lattice's border, i.e. the
    /// robot cannot leave the world.
    pub enclosed: bool,
    /// The margin added to the crash distance ([`LatticeParams::margin`]).
    pub margin: f64,
}

/// The viability kernel of a world on a state lattice.
///
/// Poses are discretised ([`LatticeParams`]). A transition from a state is *safe* when every
/// point of its arc (the exact unicycle arc of `Pose::advance` at every simulator step,
/// including the start, from the state's cell centre and bin heading) has clearance at least
/// `crash_distance + margin`, and every cell its end may fall in is on the lattice: a start
/// anywhere in the state's cell and yaw bin shifts the end by up to half a cell plus the
/// heading's sweep, so the end's nearest cell is one of a small set (1 to 9 cells). The kernel
/// is what remains after repeatedly removing every state that has no safe transition all of
/// whose end states remain. It is robust: a robot that, at each transition, looks up the state
/// nearest its true pose and holds one of that state's [`Drivability::viable_turn_rates`] never
/// leaves the kernel and never crashes (up to `f32` rounding). The computation is a work list
/// (each state removed once), linear in the number of free states; clearance comes from a grid
/// at half-cell spacing filled once with [`World::clearance_capped`].
///
/// The kernel covers the spawn's free region only: the cells connected to the spawn's cell
/// (8-connected, see [`Report::enclosed`]), so free space outside a world's outer walls does
/// not count.
#[derive(Clone, Debug)]
pub struct Drivability {
    params: LatticeParams,
    origin: [f64; 2],
    nx: usize,
    ny: usize,
    /// Bit 7: in the kernel; bits 0..5: which transitions are safe into the kernel.
    state: Vec<u8>,
    report: Report,
}

/// One precomputed transition from a cell centre at one yaw bin.
#[derive(Clone, Debug)]
struct Transition {
    /// Fine-grid offsets of the arc points.
    points: Vec<(i32, i32)>,
    /// Coarse-grid offsets of every cell the end may fall in (nearest cell centre), for a
    /// start anywhere in the start state's cell and yaw bin.
    ends: Vec<(i32, i32)>,
    /// Yaw-bin offset of the end.
    dk: i32,
}

const ALIVE: u8 = 0x80;
const RATES: [f64; 5] = [-1.0, -0.5, 0.0, 0.5, 1.0];

impl Drivability {
    /// Computes the kernel of `world` on the lattice `params` over the world's bounds (padded
    /// by two cells), and the [`Report`].
    ///
    /// # Errors
    /// [`crate::Error::InvalidParam`] when a lattice parameter is out of range.
    pub fn check(world: &World, params: &LatticeParams) -> Result<Self> {
        params.validate()?;
        let h = params.cell;
        let hf = 0.5 * h;
        let k_bins = params.yaw_bins;
        let bin = TAU / k_bins as f64;
        let margin = params.margin();
        let threshold = params.crash_distance + margin;
        let [bx0, by0, bx1, by1] = world.bounds();
        let pad = 2.0 * h;
        let origin = [bx0 - pad, by0 - pad];
        let nx = ((bx1 - bx0 + 2.0 * pad) / h).ceil() as usize + 1;
        let ny = ((by1 - by0 + 2.0 * pad) / h).ceil() as usize + 1;
        let (fx, fy) = (2 * nx - 1, 2 * ny - 1);

        // Clearance on the fine grid (coarse cell centres at even indices).
        let cap = threshold.max(params.crash_distance) + 0.01;
        let mut fine = vec![0.0_f32; fx * fy];
        for j in 0..fy {
            let y = origin[1] + j as f64 * hf;
            for i in 0..fx {
                let x = origin[0] + i as f64 * hf;
                fine[j * fx + i] = world.clearance_capped(x, y, cap) as f32;
            }
        }
        let safe = |i: i64, j: i64| {
            i >= 0
                && j >= 0
                && (i as usize) < fx
                && (j as usize) < fy
                && f64::from(fine[j as usize * fx + i as usize]) >= threshold
        };

        // Transitions from a cell centre, per yaw bin and rate.
        let robot = params.robot;
        let duration = params.steps as f64 * robot.dt;
        let sweep = robot.speed * duration * 0.5 * bin;
        let transitions: Vec<[Transition; 5]> = (0..k_bins)
            .map(|k| {
                let yaw = wrap_angle(k as f64 * bin);
                RATES.map(|r| {
                    let (dk, w) = params.lattice_rate(r);
                    let mut p = Pose::new(0.0, 0.0, yaw);
                    let mut points = vec![(0, 0)];
                    for _ in 0..params.steps {
                        p = robot.step(p, w);
                        points.push(((p.x / hf).round() as i32, (p.y / hf).round() as i32));
                    }
                    points.dedup();
                    // A start offset within the cell moves the end by the same offset; a yaw
                    // offset within the bin swings it by at most `sweep`.
                    let spread = 0.5 + sweep / h;
                    let cells = |u: f64| {
                        let lo = ((u - spread) + 0.5).floor() as i32;
                        let hi = ((u + spread) - 0.5).ceil() as i32;
                        lo..=hi
                    };
                    let mut ends = Vec::new();
                    for dj in cells(p.y / h) {
                        for di in cells(p.x / h) {
                            ends.push((di, dj));
                        }
                    }
                    Transition { points, ends, dk }
                })
            })
            .collect();

        // The free cells connected to the spawn; the kernel is computed on them only (the
        // space outside a world's outer walls is not the robot's).
        let (component, enclosed) = flood(&fine, fx, nx, ny, origin, params, world.spawn());

        // Safe transitions of every state whose cell centre is safe.
        let n = nx * ny * k_bins;
        let mut state = vec![0_u8; n];
        let index = |i: usize, j: usize, k: usize| (j * nx + i) * k_bins + k;
        let mut free_states = 0;
        let mut queue = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let (fi, fj) = (2 * i as i64, 2 * j as i64);
                if !component[j * nx + i] {
                    continue;
                }
                if f64::from(fine[fj as usize * fx + fi as usize]) >= params.crash_distance {
                    free_states += k_bins;
                }
                if !safe(fi, fj) {
                    continue;
                }
                for (k, row) in transitions.iter().enumerate() {
                    let mut mask = 0_u8;
                    for (a, t) in row.iter().enumerate() {
                        let ok = t.ends.iter().all(|&(di, dj)| {
                            let (ei, ej) = (i as i64 + i64::from(di), j as i64 + i64::from(dj));
                            ei >= 0
                                && ej >= 0
                                && (ei as usize) < nx
                                && (ej as usize) < ny
                                && component[ej as usize * nx + ei as usize]
                                && safe(2 * ei, 2 * ej)
                        }) && t
                            .points
                            .iter()
                            .all(|&(di, dj)| safe(fi + i64::from(di), fj + i64::from(dj)));
                        if ok {
                            mask |= 1 << a;
                        }
                    }
                    let s = index(i, j, k);
                    if mask == 0 {
                        queue.push(s);
                    } else {
                        state[s] = ALIVE | mask;
                    }
                }
            }
        }

        // Remove states without a safe successor in the kernel, propagating backwards.
        while let Some(t) = queue.pop() {
            let k = t % k_bins;
            let cell = t / k_bins;
            let (i, j) = ((cell % nx) as i64, (cell / nx) as i64);
            for (a, first) in transitions[0].iter().enumerate() {
                // The predecessor's yaw bin: its transition `a` adds `dk`, which depends only
                // on `a` (the same for every bin).
                let dk = first.dk;
                let kp = (k as i64 - i64::from(dk)).rem_euclid(k_bins as i64) as usize;
                for &(di, dj) in &transitions[kp][a].ends {
                    let (pi, pj) = (i - i64::from(di), j - i64::from(dj));
                    if pi < 0 || pj < 0 || pi as usize >= nx || pj as usize >= ny {
                        continue;
                    }
                    let p = index(pi as usize, pj as usize, kp);
                    if state[p] & ALIVE != 0 && state[p] & (1 << a) != 0 {
                        state[p] &= !(1 << a);
                        if state[p] & !ALIVE == 0 {
                            state[p] = 0;
                            queue.push(p);
                        }
                    }
                }
            }
        }

        let viable_states = state.iter().filter(|&&s| s & ALIVE != 0).count();
        let mut me = Self {
            params: *params,
            origin,
            nx,
            ny,
            state,
            report: Report {
                states: n,
                free_states,
                viable_states,
                viable_fraction: if free_states == 0 {
                    0.0
                } else {
                    viable_states as f64 / free_states as f64
                },
                spawn_viable: false,
                enclosed: false,
                margin,
            },
        };
        me.report.spawn_viable = me.is_viable(world.spawn());
        me.report.enclosed = enclosed;
        Ok(me)
    }

    fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let h = self.params.cell;
        let i = ((x - self.origin[0]) / h).round();
        let j = ((y - self.origin[1]) / h).round();
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.nx && (j as usize) < self.ny)
            .then_some((i as usize, j as usize))
    }

    fn yaw_bin(&self, yaw: f64) -> usize {
        let k_bins = self.params.yaw_bins;
        let bin = TAU / k_bins as f64;
        ((yaw.rem_euclid(TAU) / bin).round() as usize) % k_bins
    }

    /// What the check found.
    #[must_use]
    pub fn report(&self) -> &Report {
        &self.report
    }

    /// The lattice the kernel was computed on.
    #[must_use]
    pub fn params(&self) -> &LatticeParams {
        &self.params
    }

    /// Whether the lattice state nearest to `pose` (nearest cell centre, nearest yaw bin) is
    /// in the kernel; `false` off the lattice or for a non-finite pose.
    #[must_use]
    pub fn is_viable(&self, pose: Pose) -> bool {
        if !pose.is_finite() {
            return false;
        }
        self.cell_of(pose.x, pose.y).is_some_and(|(i, j)| {
            let s = (j * self.nx + i) * self.params.yaw_bins + self.yaw_bin(pose.yaw);
            self.state[s] & ALIVE != 0
        })
    }

    /// The turn rates (rad/s, rounded toward zero to whole yaw bins per transition, as the
    /// lattice drives them) of the safe transitions from the lattice state nearest to `pose`
    /// into the kernel, from the hardest right turn to the hardest left; empty when that state
    /// is not in the kernel. Holding one of them for a transition (`steps` simulator steps)
    /// is the lattice's way to keep driving forever.
    #[must_use]
    pub fn viable_turn_rates(&self, pose: Pose) -> Vec<f64> {
        if !pose.is_finite() {
            return Vec::new();
        }
        let Some((i, j)) = self.cell_of(pose.x, pose.y) else {
            return Vec::new();
        };
        let s = self.state[(j * self.nx + i) * self.params.yaw_bins + self.yaw_bin(pose.yaw)];
        if s & ALIVE == 0 {
            return Vec::new();
        }
        RATES
            .iter()
            .enumerate()
            .filter(|&(a, _)| s & (1 << a) != 0)
            .map(|(_, &r)| self.params.lattice_rate(r).1)
            .collect()
    }

    /// `n` distinct kernel states drawn uniformly (ChaCha8 seeded by `seed`), as poses at their
    /// cell centres and bin headings (wrapped into `(-pi, pi]`), in draw order. Fewer when the
    /// kernel has fewer than `n` states.
    #[must_use]
    pub fn viable_poses(&self, n: usize, seed: u64) -> Vec<Pose> {
        let sampler = self.sampler();
        let mut kernel: Vec<u32> = sampler.states.to_vec();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let take = n.min(kernel.len());
        for t in 0..take {
            let u = rng.random_range(t..kernel.len());
            kernel.swap(t, u);
        }
        kernel[..take].iter().map(|&s| sampler.pose(s)).collect()
    }

    /// A sampler of the kernel's states, for random resets: cheap to clone (the states are
    /// shared), and it draws uniformly among them.
    #[must_use]
    pub fn sampler(&self) -> ViableSampler {
        ViableSampler {
            states: (0..self.state.len())
                .filter(|&s| self.state[s] & ALIVE != 0)
                .map(|s| u32::try_from(s).expect("lattices have fewer than 2^32 states"))
                .collect(),
            origin: self.origin,
            cell: self.params.cell,
            nx: self.nx,
            yaw_bins: self.params.yaw_bins,
        }
    }
}

/// Draws poses uniformly from a viability kernel (see [`Drivability::sampler`]): cell centres
/// at bin headings from which the robot can drive forever.
#[derive(Clone, Debug)]
pub struct ViableSampler {
    states: std::sync::Arc<[u32]>,
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    yaw_bins: usize,
}

impl ViableSampler {
    /// The number of states to draw from.
    #[must_use]
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether the kernel is empty.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// A uniformly drawn kernel pose, `None` if the kernel is empty.
    pub fn sample(&self, rng: &mut impl Rng) -> Option<Pose> {
        (!self.states.is_empty())
            .then(|| self.pose(self.states[rng.random_range(0..self.states.len())]))
    }

    fn pose(&self, s: u32) -> Pose {
        let s = s as usize;
        let k = s % self.yaw_bins;
        let cell = s / self.yaw_bins;
        let (i, j) = (cell % self.nx, cell / self.nx);
        Pose::new(
            self.origin[0] + i as f64 * self.cell,
            self.origin[1] + j as f64 * self.cell,
            wrap_angle(k as f64 * TAU / self.yaw_bins as f64),
        )
    }
}

/// Flood fill from the spawn's cell over the cells that may hold a point at the crash distance
/// (centre clearance at least `crash_distance - cell / sqrt 2`), 8-connected: the cells of the
/// spawn's free region, and `false` when the region touches the lattice's border (open).
fn flood(
    fine: &[f32],
    fx: usize,
    nx: usize,
    ny: usize,
    origin: [f64; 2],
    params: &LatticeParams,
    spawn: Pose,
) -> (Vec<bool>, bool) {
    let mut seen = vec![false; nx * ny];
    let h = params.cell;
    let (i, j) = (
        ((spawn.x - origin[0]) / h).round(),
        ((spawn.y - origin[1]) / h).round(),
    );
    if !(i >= 0.0 && j >= 0.0 && (i as usize) < nx && (j as usize) < ny) {
        return (seen, false);
    }
    let open = params.crash_distance - h * std::f64::consts::FRAC_1_SQRT_2;
    let free = |i: usize, j: usize| f64::from(fine[2 * j * fx + 2 * i]) >= open;
    let (si, sj) = (i as usize, j as usize);
    let mut enclosed = true;
    let mut stack = vec![(si, sj)];
    seen[sj * nx + si] = true;
    while let Some((i, j)) = stack.pop() {
        if i == 0 || j == 0 || i + 1 == nx || j + 1 == ny {
            enclosed = false;
            continue;
        }
        for b in j - 1..=j + 1 {
            for a in i - 1..=i + 1 {
                if !seen[b * nx + a] && free(a, b) {
                    seen[b * nx + a] = true;
                    stack.push((a, b));
                }
            }
        }
    }
    (seen, enclosed)
}
