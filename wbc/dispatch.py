"""Which runner runs a stack: the one dispatch of ``wbc run`` (and the robot checks of ``wbc sweep``).

:func:`stack_kind` tells a stack's kind, :func:`run_stack` sends it to its runner:

* ``"ik"``: a task stack (``kind = "ik"``), run kinematically by :func:`wbc.config.run_ik_stack`;
* ``"system"``: a multirotor, fixed-wing or mobile-manipulator robot
  (:func:`wbc.systems.runner.simulate_system`);
* ``"legged"``: a legged scenario in MuJoCo through the one closed loop of
  :mod:`wbc.closed_loop`: :func:`wbc.run.simulate` for a quadruped,
  :func:`wbc.run_humanoid.simulate_humanoid` for a biped (two soles).

Imports run one way: the command line and the sweep import this module, this module imports the
runners, the runners import :mod:`wbc.closed_loop` (``check_duration``, ``resolve_robot``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._toml import read_toml
from .closed_loop import MAX_DURATION_S, check_duration, check_seed, resolve_robot  # noqa: F401
from .config import run_ik_stack
from .errors import ConfigError
from .profiles import list_profiles, load_profile
from .run import simulate
from .run_humanoid import is_humanoid, simulate_humanoid
from .scenario import is_ik_stack, load_scenario, scenario_path
from .systems.runner import is_system_robot, simulate_system
from .viewer.output import write_run


def stack_kind(stack: str, robot: str | None = None) -> str:
    """What runs ``stack`` (a ``tasks/*.toml`` name or path) on ``robot`` (default: the stack's):
    ``"ik"`` (a task stack, ``kind = "ik"``), ``"system"`` (a multirotor, fixed-wing or mobile
    manipulator robot) or ``"legged"`` (a legged scenario)."""
    if is_ik_stack(stack):
        return "ik"
    return "system" if is_system_robot(robot or load_scenario(stack).robot) else "legged"


def run_stack(stack: str, *, robot: str | None = None, duration: float | None = None,
              command: tuple[float, float, float] | None = None, out_dir: Path | None = None, seed: int = 0,
              live: bool = False, progress: bool = True, gait: dict | None = None) -> tuple[str, dict]:
    """Run a stack (a ``tasks/*.toml`` name or path) by its kind (see the module docstring).

    Every kind writes its files with :func:`wbc.viewer.output.write_run` (an IK stack only
    ``summary.json``) and accepts durations up to :data:`MAX_DURATION_S`. ``command`` and ``live``
    apply to legged scenarios only (a ConfigError elsewhere, so neither is silently ignored); the
    other kinds have no random parts to seed. ``gait``: the planner and gait options of a quadruped
    scenario (:func:`wbc.run.gait_options`: planner, name, period, duty).

    Returns:
        ``(kind, summary)``.

    Raises:
        ConfigError: a bad duration, seed or robot, or a legged-only option for another kind."""
    if duration is not None:
        duration = check_duration(duration, 1e-3)
    seed = check_seed(seed)
    kind = stack_kind(stack, robot)
    check_legged_options(stack, kind, command=command, live=live)
    if kind == "ik":
        s = run_ik_stack(stack, duration=duration, robot=None if robot is None else resolve_robot(robot))
        s = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in s.items()}
        if out_dir is not None:
            write_run(out_dir, s)
        return "ik", s
    sc = load_scenario(stack)
    robot = robot or sc.robot
    if kind == "system":
        return "system", simulate_system(read_toml(scenario_path(stack)), robot, duration, out_dir,
                                         progress=progress)
    run = simulate_humanoid if is_humanoid(robot) else simulate  # a biped walks, a quadruped trots
    kw = {"gait": gait} if gait and any(v is not None for v in gait.values()) else {}
    if kw and run is not simulate:
        raise ConfigError("--planner, --gait, --period and --duty apply to quadruped scenarios")
    return "legged", run(sc, robot_name=robot, duration=duration, command=command, out_dir=out_dir,
                         seed=seed, live=live, progress=progress, **kw)


def check_legged_options(stack: str, kind: str, *, command=None, live: bool = False) -> None:
    """ConfigError when a legged-only option (``command``, ``live``) is set for a stack of another
    ``kind`` (see :func:`stack_kind`), so that no option is silently ignored."""
    if kind == "legged":
        return
    given = [name for name, v in (("--command", command), ("--live", live)) if v is not None and v is not False]
    if given:
        raise ConfigError(f"{' and '.join(given)} {'apply' if len(given) > 1 else 'applies'} to legged "
                          f"(quadruped) scenarios; {stack!r} is {'an IK task stack' if kind == 'ik' else 'a system stack'}")


def check_robot_for_scenario(name: str, stack: str) -> str | None:
    """None if ``name`` (a profile name or a profile .toml path) can run a legged scenario, else the
    message why not."""
    profiles = list_profiles()
    quads = [n for n in profiles if len(load_profile(n).feet) == 4]
    p = Path(name)
    if p.suffix == ".toml" and p.is_file():
        prof = load_profile(p)
    elif name in profiles:
        prof = load_profile(name)
    else:
        return (f"unknown robot {name!r}: `wbc run` needs a robot profile; quadruped profiles: "
                f"{', '.join(quads)} (all profiles: {', '.join(profiles)}; `wbc robots` describes them)")
    if len(prof.feet) == 2 and prof.floating_base:
        return None  # a biped: wbc.run_humanoid checks its soles and the scenario's gait
    if len(prof.feet) != 4 or prof.floating_base is False:
        what = prof.description or name
        return (f"stack {stack!r} is a legged stack but robot {name!r} ({what}) has "
                f"{len(prof.feet)} feet; use a quadruped ({', '.join(quads)}) or a biped (talos, g1)")
    return None
