"""The one closed loop (wbc.closed_loop) as the humanoid runner now meets it: the duration limit, the
latency of wbc.perturb, and seeded random pushes, none of which the humanoid's own loop had (it
parsed pushes by hand, applying a ``random = true`` push as its nominal push, and accepted any
duration). The plant's input is observed by wrapping ``MujocoPlant.step``, independently of what
the runner records.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc.closed_loop import MAX_DURATION_S
from wbc.errors import ConfigError
from wbc.perturb import Perturbations
from wbc.plants.mujoco_plant import MujocoPlant
from wbc.run_humanoid import simulate_humanoid
from wbc.scenario import load_scenario


def test_humanoid_duration_limit():
    with pytest.raises(ConfigError, match="600"):
        simulate_humanoid(load_scenario("stand_push"), duration=MAX_DURATION_S + 1, progress=False,
                          write_files=False)


def test_humanoid_latency_delays_the_torque(monkeypatch):
    applied = []
    step = MujocoPlant.step

    def spy(self, tau, *a, **kw):
        applied.append(np.array(tau, dtype=float))
        return step(self, tau, *a, **kw)

    monkeypatch.setattr(MujocoPlant, "step", spy)
    lat = 3
    s = simulate_humanoid(load_scenario("stand_push"), duration=0.02, progress=False, write_files=False,
                          record=True, perturb=Perturbations(latency_ticks=lat))
    tau = s["log"]["tau"]
    assert len(applied) == len(tau) == 20
    assert all(np.all(a == 0.0) for a in applied[:lat])
    for k in range(lat, 20):  # the plant gets, bit for bit, the command of `lat` ticks before
        assert np.array_equal(applied[k], tau[k - lat]), k
    assert s["perturbations"] == {"latency_ticks": lat}


@pytest.mark.slow
def test_humanoid_random_push_is_drawn_from_the_seed(tmp_path):
    toml = tmp_path / "stand_rpush.toml"
    toml.write_text('name = "stand_rpush"\nrobot = "talos"\nduration = 0.6\nmode = "priority"\n'
                    '[gait]\nname = "stand"\n[[push]]\nstart = 0.3\nvelocity = [0.2, 0.0, 0.0]\nrandom = true\n')
    sc = load_scenario(str(toml))
    pushes = {}
    for seed in (1, 2):
        s = simulate_humanoid(sc, duration=0.6, seed=seed, progress=False, write_files=False)
        assert len(s["pushes"]) == 1 and s["seed"] == seed
        pushes[seed] = p = s["pushes"][0]
        # wbc.perturb.scenario_pushes' rule for one random push: time U(start - 0.25, start + 0.25),
        # horizontal size 0.2 U(0.75, 1.25) in a uniform direction, the vertical part kept
        assert 0.05 <= p["time"] <= 0.55
        assert 0.15 <= math.hypot(*p["velocity"][:2]) <= 0.25 and p["velocity"][2] == 0.0
    assert pushes[1] != pushes[2]
    assert pushes[1]["velocity"] != [0.2, 0.0, 0.0]  # not the nominal push


@pytest.mark.slow
def test_humanoid_unknown_gain_is_named(tmp_path):
    """A misspelt ``[gains]`` key was dropped silently by the humanoid runner; now a ConfigError with
    the close match, as for the quadrupeds; an override by field name reaches the controller."""
    toml = tmp_path / "stand_gains.toml"
    toml.write_text('name = "stand_gains"\nrobot = "talos"\nduration = 0.01\nmode = "priority"\n'
                    '[gains]\ndcm_kk = 2.0\n[gait]\nname = "stand"\n')
    with pytest.raises(ConfigError, match="unknown walking gain 'dcm_kk'; did you mean 'dcm_k'"):
        simulate_humanoid(load_scenario(str(toml)), progress=False, write_files=False)
    with pytest.raises(ConfigError, match="walking gain dcm_k must be a finite number"):
        simulate_humanoid(load_scenario("stand_push"), duration=0.01, progress=False, write_files=False,
                          gains={"dcm_k": float("nan")})
