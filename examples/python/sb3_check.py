"""Stable-Baselines3's env checker on every registered kernelnav env.

Runs ``stable_baselines3.common.env_checker.check_env`` (with its render check) on the raw env
of each registered id (``gym.make(id).unwrapped``, as SB3's docs check a custom env) and on
the ``TimeLimit``-wrapped env ``gym.make`` returns, records every warning, and prints one line
per env. Then checks that ``sb3_baseline.deterministic_test`` (the test loop the baseline
scores SB3 policies with) gives exactly ``kernelnav.Policy.evaluate``'s reward and crashes
(knaf::evaluate, the test of ``cargo xtask train``) on short KNAF runs that crash and on ones
that do not. Exits 1 if a check raised (a real API problem) or the test loops disagree, 0
otherwise: SB3's warnings are recommendations (a ``[-1, 1]`` float32 action space), printed
but not failures.

    python examples/python/sb3_check.py
"""

from __future__ import annotations

import argparse
import sys
import traceback
import warnings
from pathlib import Path

import gymnasium as gym
from stable_baselines3.common.env_checker import check_env

import kernelnav

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sb3_baseline import WORLDS, deterministic_test  # noqa: E402

# kernelnav/World-v0 needs a world file; this one is in the checkout.
ROOM = Path(__file__).resolve().parents[2] / "worlds" / "examples" / "room.toml"


def env_cases() -> list[tuple[str, dict]]:
    """(id, make kwargs) for every registered kernelnav id."""
    cases = [(env_id, {}) for env_id in kernelnav.PAPER_ENV_IDS.values()]
    cases.append(("kernelnav/World-v0", {"world": str(ROOM)}))
    registered = sorted(k for k in gym.registry if k.startswith("kernelnav/"))
    missing = set(registered) - {c[0] for c in cases}
    if missing:
        raise SystemExit(f"registered ids this script does not know how to make: {missing}")
    return cases


def check_one(env: gym.Env) -> tuple[str | None, list[str]]:
    """Runs check_env; returns (the error, if it raised; the distinct warning messages)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            check_env(env, warn=True, skip_render_check=False)
            error = None
        except Exception as e:  # noqa: BLE001 - any failure of the checker is the result
            error = f"{type(e).__name__}: {e}\n{traceback.format_exc()}"
    seen: list[str] = []
    for w in caught:
        msg = f"{w.category.__name__}: {w.message}"
        if msg not in seen:
            seen.append(msg)
    return error, seen


def main() -> int:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    import stable_baselines3

    print(f"stable-baselines3 {stable_baselines3.__version__}, gymnasium {gym.__version__}, "
          f"kernelnav {kernelnav.__version__}")
    failed = 0
    warned: dict[str, int] = {}  # warning -> how many checks gave it
    checks = 0
    for env_id, kwargs in env_cases():
        for render_mode in ("rgb_array", "svg"):
            for layer in ("unwrapped", "gym.make"):
                env = gym.make(env_id, render_mode=render_mode, **kwargs)
                target = env.unwrapped if layer == "unwrapped" else env
                error, warns = check_one(target)
                env.close()
                checks += 1
                for w in warns:
                    warned[w] = warned.get(w, 0) + 1
                status = "FAIL" if error else "pass"
                print(f"{status} {env_id} render_mode={render_mode} ({layer}): "
                      f"{len(warns)} warning(s)")
                if error:
                    failed += 1
                    print("    " + error.replace("\n", "\n    "))
    print(f"check_env: {checks} checks, {failed} failed; warnings:")
    for w, n in warned.items():
        print(f"    {n} of {checks}: {w}")
    mismatches = check_test_loop()
    print(f"test loop: {mismatches} mismatch(es) with kernelnav.Policy.evaluate")
    return 1 if failed or mismatches else 0


def check_test_loop() -> int:
    """Compares deterministic_test(policy.act) with policy.evaluate for KNAF policies."""
    import tempfile

    mismatches = 0
    with tempfile.TemporaryDirectory() as tmp:
        for world, name in WORLDS.items():
            path = Path(tmp) / f"{name}.toml"
            path.write_text(kernelnav.paper_world_toml(name))
            for steps in (2_000, 10_000, 40_000):
                policy = kernelnav.train(str(path), max_steps=steps)
                ours = deterministic_test(
                    policy.act, gym.make(kernelnav.PAPER_ENV_IDS[name]).unwrapped, 1000, 0)
                ref = policy.evaluate(str(path), steps=1000, seed=0)
                same = ours.reward == ref["reward"] and ours.crashes == ref["crashes"]
                mismatches += not same
                print(f"{'same' if same else 'DIFFERENT'} {world} KNAF after {steps} steps: "
                      f"ours reward {ours.reward:.0f} crashes {ours.crashes}, "
                      f"Policy.evaluate reward {ref['reward']:.0f} crashes {ref['crashes']}")
    return mismatches


if __name__ == "__main__":
    sys.exit(main())
