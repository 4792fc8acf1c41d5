"""Steps per second of the Python step loops (a benchmark, not a test; not run by CI).

    python crates/python/bench/steps.py [--seconds 3]

Measures, in one run and one process:
- CartPole-v1 through gymnasium.make (default wrappers): the reference for per-call overhead;
- kernelnav/Maze-v0 through gymnasium.make (default wrappers: TimeLimit, OrderEnforcing,
  PassiveEnvChecker);
- the raw KernelNavEnv (no wrappers);
- the Rust vector env with 64 copies (gymnasium.make_vec, vector_entry_point), env-steps/s.

Actions are drawn once, outside the timed loop; episodes are reset when they end. Build the
package in release mode (`pip install ./crates/python`, or `maturin develop --release`).
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import kernelnav


def loop(env, seconds: float, actions) -> float:
    env.reset(seed=0)
    n, k = 0, len(actions)
    step, reset = env.step, env.reset
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(1000):
            _, _, term, trunc, _ = step(actions[n % k])
            n += 1
            if term or trunc:
                reset()
        if time.perf_counter() > deadline:
            break
    return n / (time.perf_counter() - t0)


def vector_loop(envs, seconds: float, actions) -> float:
    envs.reset(seed=0)
    n, k = 0, len(actions)
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while time.perf_counter() < deadline:
        for _ in range(100):
            envs.step(actions[n % k])
            n += 1
    return n * envs.num_envs / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--num-envs", type=int, default=64)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    turn = [np.array([a]) for a in rng.uniform(-0.3, 0.3, size=4096)]
    rows = []
    cart = gym.make("CartPole-v1")
    rows.append(("CartPole-v1, gymnasium.make", loop(cart, args.seconds, [int(a) for a in rng.integers(0, 2, 4096)]), "steps/s"))
    rows.append(("kernelnav/Maze-v0, gymnasium.make", loop(gym.make("kernelnav/Maze-v0"), args.seconds, turn), "steps/s"))
    rows.append(("KernelNavEnv('maze'), raw", loop(kernelnav.KernelNavEnv("maze"), args.seconds, turn), "steps/s"))
    envs = gym.make_vec("kernelnav/Maze-v0", num_envs=args.num_envs, vectorization_mode="vector_entry_point")
    batch = [rng.uniform(-0.3, 0.3, size=(args.num_envs, 1)) for _ in range(64)]
    rows.append((f"kernelnav/Maze-v0, make_vec, {args.num_envs} copies", vector_loop(envs, args.seconds, batch), "env-steps/s"))
    print(f"kernelnav {kernelnav.__version__}, gymnasium {gym.__version__}, numpy {np.__version__}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    for name, rate, unit in rows:
        print(f"| {name} | {rate:,.0f} {unit} |")


if __name__ == "__main__":
    main()
