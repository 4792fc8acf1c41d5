"""KNAF from Python: training (the same bytes as the CLI), policy files, act, evaluate,
compose, progress callbacks, errors."""

import math
import os
import shlex
import subprocess

import numpy as np
import pytest

import kernelnav
from kernelnav import KernelNavEnv, Policy

STEPS = 3000


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Two short runs in the paper's Maze and Round (from the repository root, as the CLI)."""
    root = tmp_path_factory.mktemp("runs")
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    old = os.getcwd()
    os.chdir(repo)
    try:
        maze = kernelnav.train("worlds/maze.toml", max_steps=STEPS, out=root / "maze")
        rnd = kernelnav.train("worlds/round.toml", max_steps=STEPS, seed=1, out=root / "round")
    finally:
        os.chdir(old)
    return root, maze, rnd


def test_python_training_writes_the_same_bytes_as_the_cli(trained, repo, tmp_path):
    root, _, _ = trained
    cli = shlex.split(os.environ.get("KERNELNAV_XTASK", "cargo run -q -p xtask --"))
    out = tmp_path / "cli"
    subprocess.run(
        cli + ["train", "--world", "worlds/maze.toml", "--max-steps", str(STEPS), "--out", str(out)],
        cwd=repo, check=True, stdout=subprocess.DEVNULL,
    )
    cli_bytes = (out / "policy.knaf").read_bytes()
    py_bytes = (root / "maze" / "policy.knaf").read_bytes()
    assert cli_bytes == py_bytes


def test_same_seed_same_bytes_other_seed_other_bytes(repo, tmp_path):
    world = repo / "worlds" / "round.toml"
    a = kernelnav.train(world, max_steps=1500, seed=7, out=tmp_path / "a")
    b = kernelnav.train(world, max_steps=1500, seed=7, out=tmp_path / "b")
    c = kernelnav.train(world, max_steps=1500, seed=8, out=tmp_path / "c")
    ab = [(tmp_path / d / "policy.knaf").read_bytes() for d in "abc"]
    assert ab[0] == ab[1] and ab[0] != ab[2]
    assert a.provenance["seed"] == 7 and c.provenance["seed"] == 8
    assert b.summary["steps"] == 1500 and b.summary["finish"] in ("solved", "step-cap")


def test_config_as_dict_and_as_toml_file_agree(repo, tmp_path):
    world = repo / "worlds" / "round.toml"
    cfg = {"alpha": 0.3, "eps": 2.0, "sim": {"range_noise": 0.01}}
    toml = tmp_path / "c.toml"
    toml.write_text('alpha = 0.3\neps = 2.0\n[sim]\nrange_noise = 0.01\n')
    kernelnav.train(world, cfg, max_steps=1000, out=tmp_path / "d")
    kernelnav.train(world, toml, max_steps=1000, out=tmp_path / "t")
    assert (tmp_path / "d" / "policy.knaf").read_bytes() == (tmp_path / "t" / "policy.knaf").read_bytes()
    p = Policy.load(tmp_path / "d" / "policy.knaf")
    assert "alpha = 0.3" in p.provenance["config"] and "range_noise = 0.01" in p.provenance["sim"]


def test_save_load_round_trip_keeps_the_bytes(trained, tmp_path):
    root, maze, _ = trained
    maze.save(tmp_path / "again.knaf")
    assert (tmp_path / "again.knaf").read_bytes() == (root / "maze" / "policy.knaf").read_bytes()
    back = Policy.load(tmp_path / "again.knaf")
    obs = np.random.default_rng(0).uniform(0, 5, size=(50, 5))
    np.testing.assert_array_equal(back.act(obs), maze.act(obs))


def test_act_one_and_a_batch(trained):
    _, maze, _ = trained
    env = KernelNavEnv("maze")
    obs, _ = env.reset(seed=0)
    a = maze.act(obs)
    assert a.shape == (1,) and env.action_space.contains(a)
    batch = np.random.default_rng(1).uniform(0, 20, size=(64, 5))
    acts = maze.act(batch)
    assert acts.shape == (64, 1)
    np.testing.assert_array_equal(acts, np.stack([maze.act(o) for o in batch]))
    assert np.all(np.abs(acts) <= 0.3)
    assert np.isscalar(maze.value(obs)) and maze.value(batch).shape == (64,)
    # float32 observations are accepted
    np.testing.assert_array_equal(maze.act(obs.astype(np.float32)), maze.act(obs.astype(np.float32).astype(np.float64)))


def test_evaluate_follows_the_protocol(trained, repo):
    _, maze, _ = trained
    r = maze.evaluate(repo / "worlds" / "maze.toml", steps=500, seed=0)
    assert set(r) == {"reward", "crashes", "steps", "coverage"} and r["steps"] == 500
    # the same drive by hand through the Gymnasium env; coverage counts the 0.5 m cells of
    # every position, resets included
    env = KernelNavEnv("maze")
    obs, _ = env.reset(seed=0)
    cell = lambda: tuple(math.floor(v / 0.5) for v in env.pose[:2])
    total, crashes, cells = 0.0, 0, {cell()}
    for _ in range(500):
        obs, rew, term, trunc, _ = env.step(maze.act(obs))
        total += rew
        cells.add(cell())
        if term or trunc:
            crashes += int(term)
            obs, _ = env.reset()
            cells.add(cell())
    assert (total, crashes, len(cells)) == (r["reward"], r["crashes"], r["coverage"])
    assert r["coverage"] > 1


def test_evaluate_behind_the_shield_takes_the_policys_shield_table(repo, tmp_path):
    # A config whose [shield] looks only 5 steps ahead: `shield=True` uses it, as `cargo xtask
    # eval --shield` does; a dict overrides it.
    config = {"max_steps": 2000, "shield": {"horizon": 5}}
    p = kernelnav.train(repo / "worlds" / "maze.toml", config, out=tmp_path / "p")
    assert "[shield]" in p.provenance["config"]
    world = repo / "worlds" / "maze.toml"
    own = p.evaluate(world, steps=300, shield=True)
    assert own == p.evaluate(world, steps=300, shield={"horizon": 5})
    assert own != p.evaluate(world, steps=300, shield={})


def test_evaluate_behind_the_shield_follows_the_protocol(trained, repo):
    _, maze, _ = trained
    sim = {"range_noise": 0.02}
    r = maze.evaluate(repo / "worlds" / "maze.toml", steps=300, seed=0, sim=sim, shield=True)
    assert set(r) == {
        "reward", "crashes", "steps", "coverage", "shield_replaced", "shield_replaced_share"
    }
    # the same drive by hand through the shielded Gymnasium env: the same noise streams (the
    # robot's and the shield's scan's), so the same commands replaced
    env = KernelNavEnv("maze", range_noise=0.02, shield=True)
    obs, _ = env.reset(seed=0)
    total, crashes, replaced = 0.0, 0, 0
    for _ in range(300):
        obs, rew, term, trunc, info = env.step(maze.act(obs))
        total += rew
        replaced += int(info["shield_replaced"])
        if term or trunc:
            crashes += int(term)
            obs, _ = env.reset()
    assert (total, crashes, replaced) == (r["reward"], r["crashes"], r["shield_replaced"])
    assert r["shield_replaced_share"] == replaced / 300
    assert replaced > 0


def test_compose(trained, tmp_path):
    root, maze, rnd = trained
    both = kernelnav.compose([maze, rnd])
    assert both.state_dim == 5 and both.model_order > 0
    assert "maze" in both.provenance["source"] and "round" in both.provenance["source"]
    both.save(tmp_path / "both.knaf")
    again = Policy.load(tmp_path / "both.knaf")
    assert again.model_order == both.model_order
    seq = kernelnav.compose([maze, rnd], "sequential", seed=3)
    assert seq.model_order > 0
    with pytest.raises(ValueError, match="unknown compose method"):
        kernelnav.compose([maze, rnd], "average")
    with pytest.raises(ValueError, match="at least one"):
        kernelnav.compose([])


def test_compose_reports_progress_merges_copies_and_can_stop(trained):
    root, maze, rnd = trained
    seen = []
    both = kernelnav.compose([maze, rnd], progress=seen.append)
    assert [p["stage"] for p in seen][0] == "targets" and seen[-1]["stage"] == "solve"
    assert all(p["done"] <= p["total"] for p in seen)
    assert seen[0]["atoms"] == maze.model_order + rnd.model_order
    assert both.model_order > 0
    # Copies of one policy are merged: 30 of them compose into the policy itself.
    copies = kernelnav.compose([maze] * 30, progress=seen.append)
    assert seen[-1]["atoms"] == maze.model_order
    one = kernelnav.compose([maze])
    obs = np.random.default_rng(0).uniform(0.2, 3.0, size=(50, 5))
    assert np.allclose(copies.act(obs), one.act(obs), atol=1e-9)
    with pytest.raises(RuntimeError, match="stopped"):
        kernelnav.compose([maze, rnd], progress=lambda p: False)


def test_progress_callback_sees_progress_and_can_stop(repo, tmp_path):
    world = repo / "worlds" / "round.toml"
    seen = []
    kernelnav.train(world, max_steps=6000, progress=seen.append, out=tmp_path / "p")
    assert seen and seen[-1]["max_steps"] == 6000
    assert all(a["step"] < b["step"] for a, b in zip(seen, seen[1:]))
    with pytest.raises(RuntimeError, match="stopped"):
        kernelnav.train(world, max_steps=6000, progress=lambda p: False)

    def boom(p):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        kernelnav.train(world, max_steps=6000, progress=boom)


def test_bad_inputs_raise(trained, repo, tmp_path):
    _, maze, _ = trained
    world = repo / "worlds" / "round.toml"
    with pytest.raises(FileNotFoundError, match="nowhere.toml"):
        kernelnav.train(tmp_path / "nowhere.toml", max_steps=10)
    with pytest.raises(FileNotFoundError, match="missing.toml"):
        kernelnav.train(world, tmp_path / "missing.toml", max_steps=10)
    with pytest.raises(ValueError, match="alpah"):
        kernelnav.train(world, {"alpah": 0.1}, max_steps=10)
    with pytest.raises(ValueError, match="gamma"):
        kernelnav.train(world, {"gamma": 2.0}, max_steps=10)
    with pytest.raises(TypeError, match="config"):
        kernelnav.train(world, 42, max_steps=10)
    with pytest.raises(FileNotFoundError):
        Policy.load(tmp_path / "none.knaf")
    junk = tmp_path / "junk.knaf"
    junk.write_bytes(b"\x00" * 64)
    with pytest.raises(ValueError, match="junk.knaf"):
        Policy.load(junk)
    with pytest.raises(ValueError, match="state dimension is 5"):
        maze.act(np.zeros(4))
    with pytest.raises(ValueError, match="not finite"):
        maze.act(np.full(5, np.nan))
    with pytest.raises(FileNotFoundError):
        maze.evaluate(tmp_path / "nowhere.toml")
