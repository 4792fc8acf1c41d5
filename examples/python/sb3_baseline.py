"""A deep-RL baseline on the paper's worlds: Stable-Baselines3's SAC or PPO with its default
hyper-parameters, trained on the kernelnav envs and tested with KNAF's protocol.

Every ``--test-interval`` training steps the policy's deterministic action drives a separate
env for 1,000 steps from the world's spawn; after a crash (a terminal step) the test env
resets and the test goes on, and the test reward is the sum over the 1,000 steps (+1 per step,
-200 per crash: 1000 - 201 crashes). This is ``knaf::evaluate`` (crates/knaf/src/train.rs), the
test ``cargo xtask train`` runs every ``test_interval`` steps; ``sb3_check.py`` checks that this
file's loop gives ``kernelnav.Policy.evaluate``'s numbers. A test is perfect when it has no
crash. A run stops at the first perfect test (``--tests-to-pass 1``; KNAF's Table I stops at 3
in a row) or at ``--budget`` steps, and writes one CSV row per (algo, world, seed): the step of
the first perfect test, the wall time to it, and every test's reward and crashes.

Training uses the registered env (``gym.make("kernelnav/Maze-v0")``: the paper's reward,
resets to the spawn, Gymnasium's 1,000-step ``TimeLimit``); ``--time-limit 0`` drops the
limit, as KNAF trains (its episodes end only at a crash). Torch runs on one CPU thread.

    python examples/python/sb3_baseline.py --algo sac --world all --budget 100000 --out sac.csv
"""

from __future__ import annotations

import os

# One thread, set before torch loads (the machine is shared; see examples/python/README.md).
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Callable  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

import kernelnav  # noqa: E402

WORLDS = {"Round": "round", "Maze": "maze", "Circuit2": "circuit2", "Circuit1": "circuit1"}
ALGOS = {"sac": SAC, "ppo": PPO}
TEST_STEPS = 1000  # the paper's test length
CSV_FIELDS = [
    "algo", "world", "seed", "budget", "test_interval", "tests_to_pass", "time_limit",
    "solved", "steps_to_first_perfect", "wall_s_to_first_perfect", "steps_to_solve",
    "wall_s_to_solve", "steps_run", "wall_s", "test_wall_s", "train_steps_per_s",
    "best_test_reward", "tests", "sb3", "torch", "python",
]


@dataclass
class TestResult:
    """One deterministic test, as knaf's ``TestResult``: reward and crashes over ``steps``."""

    reward: float
    crashes: int
    steps: int


def deterministic_test(
    act: Callable[[np.ndarray], np.ndarray], env: gym.Env, steps: int = TEST_STEPS, seed: int = 0
) -> TestResult:
    """knaf::evaluate: ``steps`` steps of ``act`` from ``env.reset(seed=seed)``; a terminal
    step counts a crash, a terminal or truncated step resets the env (no seed) and the test
    goes on; the reward is summed over all ``steps``."""
    obs, _ = env.reset(seed=seed)
    reward, crashes = 0.0, 0
    for _ in range(steps):
        obs, r, terminated, truncated, _ = env.step(act(obs))
        reward += float(r)
        if terminated or truncated:
            if terminated:
                crashes += 1
            obs, _ = env.reset()
    return TestResult(reward=reward, crashes=crashes, steps=steps)


def make_train_env(world: str, time_limit: int) -> gym.Env:
    """The training env: the registered id with a ``time_limit``-step TimeLimit (0: none)."""
    env_id = kernelnav.PAPER_ENV_IDS[WORLDS[world]]
    if time_limit == 0:
        return gym.make(env_id).unwrapped
    return gym.make(env_id, max_episode_steps=time_limit)


@dataclass
class RunLog:
    """What the test callback records during one run."""

    tests: list[tuple[int, float, int]] = field(default_factory=list)  # step, reward, crashes
    first_perfect: tuple[int, float] | None = None  # step, wall s
    solved: tuple[int, float] | None = None  # step, wall s (tests_to_pass in a row)
    test_wall_s: float = 0.0


class TestEvery(BaseCallback):
    """Runs the deterministic test every ``interval`` env steps; stops learning after
    ``tests_to_pass`` perfect tests in a row or at ``budget`` steps."""

    def __init__(self, label: str, world: str, interval: int, budget: int, tests_to_pass: int,
                 seed: int, t0: float, log: RunLog) -> None:
        super().__init__()
        self.label, self.interval, self.budget = label, interval, budget
        self.tests_to_pass, self.seed, self.t0, self.log = tests_to_pass, seed, t0, log
        # The raw env, as knaf's test env: never truncated, reset to the spawn after a crash.
        self.test_env = gym.make(kernelnav.PAPER_ENV_IDS[WORLDS[world]]).unwrapped
        self.passes = 0

    def _act(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=True)
        return action

    def _on_step(self) -> bool:
        step = self.num_timesteps
        if step % self.interval == 0:
            t = time.perf_counter()
            r = deterministic_test(self._act, self.test_env, TEST_STEPS, self.seed)
            now = time.perf_counter()
            self.log.test_wall_s += now - t
            wall = now - self.t0
            self.log.tests.append((step, r.reward, r.crashes))
            perfect = r.crashes == 0 and r.reward >= TEST_STEPS
            self.passes = self.passes + 1 if perfect else 0
            if perfect and self.log.first_perfect is None:
                self.log.first_perfect = (step, wall)
            train_s = wall - self.log.test_wall_s
            # SB3's Monitor: the last (up to) 100 training episodes.
            eps = list(self.model.ep_info_buffer or [])
            train = (f"train episodes: mean reward {np.mean([e['r'] for e in eps]):6.0f}, "
                     f"length {np.mean([e['l'] for e in eps]):5.0f}" if eps else "")
            print(f"[{self.label}] step {step:>7}: test reward {r.reward:7.0f}, "
                  f"{r.crashes:3d} crashes{' (perfect)' if perfect else ''} | {train} | "
                  f"{step / max(train_s, 1e-9):6.0f} train steps/s, {wall:7.1f} s", flush=True)
            if self.passes >= self.tests_to_pass:
                self.log.solved = (step, wall)
                return False
        return step < self.budget


def run_one(algo: str, world: str, args: argparse.Namespace) -> dict:
    """Trains one (algo, world, seed) and returns its CSV row."""
    label = f"{algo} {world} seed {args.seed}"
    env = make_train_env(world, args.time_limit)
    t0 = time.perf_counter()
    # SB3's defaults for everything but the seed and the device.
    model = ALGOS[algo]("MlpPolicy", env, seed=args.seed, device="cpu", verbose=0)
    log = RunLog()
    callback = TestEvery(label, world, args.test_interval, args.budget, args.tests_to_pass,
                         args.seed, t0, log)
    model.learn(total_timesteps=args.budget, callback=callback)
    wall = time.perf_counter() - t0
    steps = model.num_timesteps
    env.close()
    train_s = wall - log.test_wall_s
    fp, sv = log.first_perfect, log.solved
    print(f"[{label}] " + (f"first perfect test at {fp[0]} steps, {fp[1]:.1f} s" if fp
                           else f"no perfect test within {args.budget} steps")
          + (f"; {args.tests_to_pass} in a row at {sv[0]} steps, {sv[1]:.1f} s"
             if sv and args.tests_to_pass > 1 else "")
          + f"; ran {steps} steps in {wall:.1f} s", flush=True)
    return {
        "algo": algo, "world": world, "seed": args.seed, "budget": args.budget,
        "test_interval": args.test_interval, "tests_to_pass": args.tests_to_pass,
        "time_limit": args.time_limit,
        "solved": sv is not None,
        "steps_to_first_perfect": fp[0] if fp else "",
        "wall_s_to_first_perfect": f"{fp[1]:.1f}" if fp else "",
        "steps_to_solve": sv[0] if sv else "",
        "wall_s_to_solve": f"{sv[1]:.1f}" if sv else "",
        "steps_run": steps, "wall_s": f"{wall:.1f}", "test_wall_s": f"{log.test_wall_s:.1f}",
        "train_steps_per_s": f"{steps / max(train_s, 1e-9):.0f}",
        "best_test_reward": f"{max(t[1] for t in log.tests):.0f}" if log.tests else "",
        "tests": " ".join(f"{s}:{r:.0f}:{c}" for s, r, c in log.tests),
        "sb3": sys.modules["stable_baselines3"].__version__, "torch": torch.__version__,
        "python": platform.python_version(),
    }


def write_rows(out: Path, rows: list[dict]) -> None:
    """Merges ``rows`` into the CSV at ``out`` (a row with the same algo, world, seed,
    budget and tests_to_pass is replaced) and writes it atomically (a temporary file in the
    same folder, then rename)."""
    key = lambda r: tuple(str(r[k]) for k in ("algo", "world", "seed", "budget",  # noqa: E731
                                                "tests_to_pass"))
    merged: dict = {}
    if out.exists():
        with out.open(newline="") as f:
            for r in csv.DictReader(f):
                merged[key(r)] = r
    for r in rows:
        merged[key(r)] = r
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CSV_FIELDS, extrasaction="ignore")
            w.writeheader()
            for r in merged.values():
                w.writerow(r)
        os.replace(tmp, out)
    except BaseException:
        os.unlink(tmp)
        raise


def positive(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def main() -> None:
    p = argparse.ArgumentParser(
        description="SB3 SAC/PPO (default hyper-parameters) on the paper's worlds, tested as "
                    "KNAF is: steps and wall time to the first perfect 1,000-step test.")
    p.add_argument("--algo", choices=[*ALGOS, "all"], default="sac")
    p.add_argument("--world", choices=[*WORLDS, "all"], default="all")
    p.add_argument("--budget", type=positive, default=100_000,
                   help="training step cap per run (default 100,000)")
    p.add_argument("--test-interval", type=positive, default=10_000,
                   help="steps between tests (default 10,000, KNAF's test_interval)")
    p.add_argument("--tests-to-pass", type=positive, default=1,
                   help="stop after this many perfect tests in a row (default 1; KNAF's "
                        "Table I uses 3)")
    p.add_argument("--time-limit", type=int, default=1000,
                   help="training episode TimeLimit (default 1000, the registered ids'; 0: "
                        "none, as KNAF trains)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("results.csv"),
                   help="CSV to merge the rows into (default results.csv)")
    args = p.parse_args()
    if args.time_limit < 0:
        p.error("--time-limit must be >= 0")
    torch.set_num_threads(1)
    algos = list(ALGOS) if args.algo == "all" else [args.algo]
    worlds = list(WORLDS) if args.world == "all" else [args.world]
    for algo in algos:
        for world in worlds:
            row = run_one(algo, world, args)
            write_rows(args.out, [row])  # after every run, so a stopped sweep keeps its rows
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
