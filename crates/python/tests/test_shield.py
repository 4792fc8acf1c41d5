"""The scan shield from Python: kernelnav.Shield on any scan, and KernelNavEnv(shield=...)."""

import math

import numpy as np
import pytest

import kernelnav
from kernelnav import KernelNavEnv, Shield, World

# A 6 x 6 m box (walls 0.2 m thick, inner faces 2.9 m from the centre).
BOX = """
name = "box"
spawn = { x = 1.9, y = 0.0, yaw = 0.0 }
[[box]]
cx = 0.0
cy = 3.0
length = 6.2
thickness = 0.2
[[box]]
cx = 0.0
cy = -3.0
length = 6.2
thickness = 0.2
[[box]]
cx = 3.0
cy = 0.0
length = 0.2
thickness = 6.2
[[box]]
cx = -3.0
cy = 0.0
length = 0.2
thickness = 6.2
"""


def test_defaults_and_settings():
    s = Shield()
    assert len(s.angles) == 360 and s.angles[0] == pytest.approx(-math.pi)
    assert s.settings["horizon"] == 200 and s.settings["rays"] == 360
    assert s.settings["corners"] is False
    t = Shield({"horizon": 150, "rays": 180, "corners": True})
    assert len(t.angles) == 180 and t.settings["horizon"] == 150
    assert t.settings["corners"] is True
    assert Shield(t.settings).settings == t.settings
    assert "horizon=150" in repr(t)


def test_open_space_passes_and_a_near_wall_is_turned_from():
    world = World.from_toml(BOX)
    s = Shield()
    # 4.9 m from the wall ahead: a gentle turn passes as it is.
    action, replaced, survival = s.filter(s.scan(world, (-2.0, 0.0, 0.0)), 0.1)
    assert (action, replaced, survival) == (0.1, False, 200)
    # 1 m from the east wall and facing it, straight ahead: the shield turns away in time.
    s.reset()
    x, y, yaw = world.spawn
    first = None
    for k in range(200):
        action, replaced, _ = s.filter(s.scan(world, (x, y, yaw)), 0.0)
        if replaced and first is None:
            first = (k, action)
        # the unicycle step of sim2d's Pose::advance (0.15 m/s, 0.1 s)
        h = 0.5 * action * 0.1
        chord = 0.15 * 0.1 * (math.sin(h) / h if h else 1.0)
        x += chord * math.cos(yaw + h)
        y += chord * math.sin(yaw + h)
        yaw += action * 0.1
        assert world.clearance(x, y) > 0.2, f"crashed at step {k}"
    assert first is not None and abs(first[1]) > 0.05


def test_straight_ahead_behind_the_env_shield_never_crashes():
    def drive(shield):
        env = KernelNavEnv("round", shield=shield, range_noise=0.02)
        env.reset(seed=0)
        crashes, replaced = 0, 0
        for _ in range(600):
            _, _, term, _, info = env.step(np.zeros(1))
            replaced += int(info.get("shield_replaced", False))
            if term:
                crashes += 1
                env.reset()
        return crashes, replaced

    crashes, replaced = drive(True)
    assert crashes == 0 and replaced > 0
    crashes, replaced = drive(None)
    assert crashes > 0 and replaced == 0


def test_env_info_and_settings_dict():
    env = KernelNavEnv("maze", shield={"horizon": 150})
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.3]))
    assert set(info) == {"shield_replaced", "shield_action"}
    assert info["shield_action"] == 0.3 or info["shield_replaced"]
    plain = KernelNavEnv("maze")
    plain.reset(seed=0)
    assert plain.step(np.array([0.3]))[4] == {}


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match='unknown shield setting "horizn"'):
        Shield({"horizn": 10})
    with pytest.raises(ValueError, match="shield horizon"):
        Shield({"horizon": 1})
    with pytest.raises(ValueError, match="shield margin"):
        Shield({"margin": -0.1})
    with pytest.raises(ValueError, match="shield setting rays"):
        Shield({"rays": -3})
    with pytest.raises(TypeError, match="shield: expected True"):
        KernelNavEnv("maze", shield="yes")
    with pytest.raises(ValueError, match="vector env has no scan shield"):
        kernelnav.KernelNavVectorEnv(2, "maze", shield=True)
    s = Shield()
    with pytest.raises(ValueError, match="scan has 5 ranges, expected 360"):
        s.filter([1.0] * 5, 0.0)
    with pytest.raises(ValueError, match="scan range 3 is -1"):
        s.filter([1.0] * 3 + [-1.0] + [1.0] * 356, 0.0)
    with pytest.raises(ValueError, match="action is NaN"):
        s.filter([1.0] * 360, float("nan"))
    # no return on some rays is fine
    s.filter([math.inf] * 180 + [math.nan] * 180, 0.0)


def test_settings_too_large_for_memory_are_refused_not_allocated():
    for settings, message in [
        ({"cell": 1e-300}, "obstacle grid"),
        ({"margin": 1e300}, "obstacle grid"),
        ({"rays": 10**9}, "shield rays"),
        ({"horizon": 10**7}, "shield horizon"),
        ({"horizon": 5000, "candidates": 64, "cell": 0.5}, "manoeuvre table"),
    ]:
        with pytest.raises(ValueError, match=message):
            Shield(settings)


def test_an_empty_settings_dict_is_the_defaults_and_the_vector_env_refuses_it():
    env = KernelNavEnv("maze", shield={})
    env.reset(seed=0)
    assert set(env.step(np.zeros(1))[4]) == {"shield_replaced", "shield_action"}
    with pytest.raises(ValueError, match="vector env has no scan shield"):
        kernelnav.KernelNavVectorEnv(2, "maze", shield={})
    kernelnav.KernelNavVectorEnv(2, "maze", shield=False)


def test_a_pose_that_is_not_finite_is_refused():
    s = Shield()
    world = World.from_toml(BOX)
    for pose in [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, math.nan)]:
        with pytest.raises(ValueError, match="must be finite"):
            s.scan(world, pose)
