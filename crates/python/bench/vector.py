"""Env-steps per second of the Rust vector env against Gymnasium's sync mode, per copy count
(a benchmark, not a test; not run by CI):

    python crates/python/bench/vector.py [COPIES...]   # default 1 2 4 ... 256

Build the package in release mode first (`pip install ./crates/python`). Prints a Markdown
table; each figure is one second of `envs.step` with actions drawn beforehand.
"""

import sys, time
import gymnasium as gym
import numpy as np
import kernelnav

def rate(envs, seconds=1.0):
    n = envs.num_envs
    envs.reset(seed=0)
    acts = [np.random.default_rng(i).uniform(-0.3, 0.3, size=(n, 1)) for i in range(8)]
    k = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(20):
            envs.step(acts[k % 8]); k += 1
    return k * n / (time.perf_counter() - t0)

counts = [int(a) for a in sys.argv[1:]] or [1, 2, 4, 8, 16, 32, 64, 128, 256]
print("| copies | vector env (steps/s) | sync mode (steps/s) |")
print("|---|---|---|")
for n in counts:
    v = gym.make_vec("kernelnav/Maze-v0", num_envs=n, vectorization_mode="vector_entry_point")
    s = gym.make_vec("kernelnav/Maze-v0", num_envs=n, vectorization_mode="sync")
    print(f"| {n} | {rate(v):,.0f} | {rate(s, 0.5):,.0f} |", flush=True)
