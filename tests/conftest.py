"""Shared fixtures: the robots that several test files load.

Session-scoped: each robot is loaded once per test session (ur5 about 0.1 s, Talos about 2 s with
its meshes). A fixture of the same name in a test module overrides these (pytest's own rule), so a
module that changes its robot (limits, a payload) keeps a private copy that way.
"""

from __future__ import annotations

import numpy as np
import pytest

import wbc


@pytest.fixture(scope="session")
def ur5():
    """The UR5 arm (example-robot-data), fixed base, 6 joints."""
    return wbc.load_robot("ur5")


@pytest.fixture(scope="session")
def solo12():
    """The Solo-12 quadruped (robots/solo12.toml), floating base, 12 joints, 4 point feet."""
    return wbc.load_robot("solo12")


@pytest.fixture(scope="session")
def talos():
    """The Talos humanoid (robots/talos.toml), floating base, two flat soles."""
    return wbc.load_robot("talos")


@pytest.fixture(scope="module")
def go2():
    """The go2 quadruped (robots/go2.toml) updated at its standing configuration, at rest; one per
    test module (the MPC tests build controllers that move its state)."""
    r = wbc.load_robot("go2")
    r.update(r.standing_configuration(), np.zeros(r.nv))
    return r


def pytest_collection_modifyitems(config, items):
    """The tests marked slow first (a stable sort: the order within each group is kept), so that
    with ``-n 2`` the long runs start early and the short tests fill in at the end; in collection
    order the longest runs (test_sweep, test_walking) came last and one worker idled behind them."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
