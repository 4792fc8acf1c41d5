//! sim2d throughput: environment steps per second in the paper's Maze with 5 and 100 beams and
//! the gym-gazebo profile, and a world of 10 walls against one of 1,000 (the BVH should make
//! them cost about the same), plus the two primitive queries and the shield's filter.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use sim2d::world::{BoxSpec, CircleSpec, PoseSpec};
use sim2d::{Env, EnvParams, LidarParams, SensorProfile, Shield, ShieldParams, World, WorldSpec};

/// Steps per timed iteration: one criterion "element" is one env step.
const STEPS: u64 = 1_000;

fn world_file(name: &str) -> World {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../worlds/{name}.toml"));
    World::load(path).expect("world loads")
}

/// A 6 x 6 m room of 4 walls and 6 pillars (10 obstacles), plus `extra` walls scattered on a
/// grid outside it: they change nothing the robot can see, only the size of the BVH.
fn walled_world(extra: usize) -> World {
    let mut spec = WorldSpec {
        name: format!("walls={}", 10 + extra),
        spawn: Some(PoseSpec {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        }),
        ..WorldSpec::default()
    };
    for (cx, cy, yaw) in [
        (0.0, 3.0, 0.0),
        (0.0, -3.0, 0.0),
        (3.0, 0.0, std::f64::consts::FRAC_PI_2),
        (-3.0, 0.0, std::f64::consts::FRAC_PI_2),
    ] {
        spec.boxes.push(BoxSpec {
            name: None,
            cx,
            cy,
            length: 6.2,
            thickness: 0.15,
            yaw,
        });
    }
    for (cx, cy) in [
        (1.5, 1.5),
        (-1.5, 1.5),
        (1.5, -1.5),
        (-1.5, -1.5),
        (0.0, 2.0),
        (0.0, -2.0),
    ] {
        spec.circles.push(CircleSpec {
            name: None,
            cx,
            cy,
            r: 0.3,
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let side = (extra as f64).sqrt().ceil() as usize;
    for k in 0..extra {
        let (i, j) = (k % side, k / side);
        spec.boxes.push(BoxSpec {
            name: None,
            cx: 5.0 + 1.5 * i as f64,
            cy: -20.0 + 1.5 * j as f64,
            length: 1.0,
            thickness: 0.15,
            yaw: rng.random_range(0.0..std::f64::consts::PI),
        });
    }
    World::from_spec(spec, "bench").expect("bench world is valid")
}

/// Runs `STEPS` steps of a fixed, seeded wall-avoiding controller, resetting after a crash.
fn drive(env: &mut Env, obs: &mut [f64], k: &mut u64) -> f64 {
    let mut total = 0.0;
    let n = obs.len();
    for _ in 0..STEPS {
        *k += 1;
        // Turn away from the nearer side, with a deterministic wobble.
        let a = if obs[0] < obs[n - 1] { 0.3 } else { -0.3 }
            * if k.is_multiple_of(13) { -1.0 } else { 1.0 };
        let out = env.step_into(a, obs);
        total += out.reward;
        if out.done() {
            env.reset_into(None, obs);
        }
    }
    total
}

fn bench_env(c: &mut Criterion, id: &str, world: World, params: EnvParams) {
    let mut env = Env::new(world, params).expect("env");
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset_into(Some(0), &mut obs);
    let mut k = 0;
    let mut g = c.benchmark_group("env_step");
    g.throughput(Throughput::Elements(STEPS));
    g.bench_function(id, |b| {
        b.iter(|| black_box(drive(&mut env, &mut obs, &mut k)))
    });
    g.finish();
}

fn env_steps(c: &mut Criterion) {
    let maze = world_file("maze");
    bench_env(c, "maze/beams=5", maze.clone(), EnvParams::default());
    let p100 = EnvParams::builder()
        .lidar(LidarParams::uniform(100, 270f64.to_radians()))
        .build()
        .unwrap();
    bench_env(c, "maze/beams=100", maze.clone(), p100);
    let gg = EnvParams::builder()
        .profile(SensorProfile::GymGazebo)
        .build()
        .unwrap();
    bench_env(c, "maze/gym-gazebo/rays=40", maze.clone(), gg);
    let noisy = EnvParams::builder().range_noise(0.01, 7).build().unwrap();
    bench_env(c, "maze/beams=5/noise", maze, noisy);
    bench_env(c, "walls=10/beams=5", walled_world(0), EnvParams::default());
    bench_env(
        c,
        "walls=1000/beams=5",
        walled_world(990),
        EnvParams::default(),
    );
}

fn queries(c: &mut Criterion) {
    let mut g = c.benchmark_group("query");
    for (name, world) in [
        ("maze", world_file("maze")),
        ("walls=10", walled_world(0)),
        ("walls=1000", walled_world(990)),
    ] {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let [x0, y0, x1, y1] = world.bounds();
        let pts: Vec<(f64, f64, f64)> = (0..1024)
            .map(|_| {
                (
                    rng.random_range(x0..x1),
                    rng.random_range(y0..y1),
                    rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                )
            })
            .collect();
        // The 1000-wall world's bounds include the far field; keep its points in the room.
        let pts: Vec<_> = if name == "walls=1000" {
            pts.iter()
                .map(|&(x, y, a)| (x.rem_euclid(5.6) - 2.8, y.rem_euclid(5.6) - 2.8, a))
                .collect()
        } else {
            pts
        };
        g.throughput(Throughput::Elements(pts.len() as u64));
        g.bench_function(format!("cast_ray/{name}"), |b| {
            b.iter(|| {
                pts.iter()
                    .map(|&(x, y, a)| world.cast_ray(x, y, a.cos(), a.sin(), 20.0).unwrap_or(20.0))
                    .sum::<f64>()
            })
        });
        // The reference: parry's `Compound::cast_local_ray` (dynamic dispatch per part).
        g.bench_function(format!("cast_ray_compound/{name}"), |b| {
            b.iter(|| {
                pts.iter()
                    .map(|&(x, y, a)| {
                        world
                            .cast_ray_compound(x, y, a.cos(), a.sin(), 20.0)
                            .unwrap_or(20.0)
                    })
                    .sum::<f64>()
            })
        });
        g.bench_function(format!("is_within_0.2/{name}"), |b| {
            b.iter(|| {
                pts.iter()
                    .filter(|&&(x, y, _)| world.is_within(x, y, 0.2))
                    .count()
            })
        });
    }
    g.finish();
}

/// `Shield::filter` of the default shield (360 rays, a 200-step horizon, 9 candidates) on the
/// scans of a fixed drive through the paper's Maze: `SCANS` scans taken outside the timed loop
/// along the shielded path of a controller that commands straight ahead except for a seeded
/// wobble, so the timed loop sees passes, replacements and the manoeuvre under way as a run
/// does. One element is one filter call.
fn filter(c: &mut Criterion) {
    const SCANS: usize = 500;
    let world = world_file("maze");
    let env = EnvParams::default();
    let shield = Shield::for_env(&ShieldParams::default(), &env).expect("default shield");
    let robot = *env.robot();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut state = shield.state();
    let mut pose = world.spawn();
    let mut inputs = Vec::with_capacity(SCANS);
    for _ in 0..SCANS {
        let scan = shield.lidar().scan(&world, pose);
        let command = if rng.random_bool(0.2) {
            rng.random_range(-0.3..0.3)
        } else {
            0.0
        };
        let v = shield.filter(&scan, command, &mut state);
        inputs.push((scan, command));
        pose = robot.step(pose, v.action);
    }
    let mut g = c.benchmark_group("shield");
    g.throughput(Throughput::Elements(SCANS as u64));
    let p = shield.params();
    g.bench_function(
        format!(
            "filter/maze/rays={}/horizon={}/candidates={}",
            p.rays, p.horizon, p.candidates
        ),
        |b| {
            b.iter(|| {
                state.reset();
                inputs
                    .iter()
                    .map(|(scan, command)| shield.filter(scan, *command, &mut state).survival)
                    .sum::<usize>()
            })
        },
    );
    g.finish();
}

criterion_group!(benches, env_steps, queries, filter);
criterion_main!(benches);
