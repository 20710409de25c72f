"""Task stacks from TOML files (``tasks/*.toml`` with ``kind = "ik"``).

A task-stack file describes levels of tasks (level 0 first, the highest priority)::

    name = "reach"
    description = "ur5 end effector to a target, posture below"
    robot = "ur5"
    kind = "ik"            # marks a task-stack file (the other tasks/*.toml are locomotion scenarios)
    duration = 3.0         # optional, defaults for run_ik_stack
    dt = 0.01
    tolerance = 1e-3       # optional: the error below which a checked task counts as converged

    [[level]]
      [[level.task]]
      kind = "frame_pose"
      frame = "tool0"
      gain = 2.0           # velocity level (IK) gain, 1/s
      kp = 400             # acceleration level (OSC / ID) gains; kd defaults to 2 sqrt(kp)
      weight = 1.0
      mask = [true, true, true, true, true, true]
      target = { position = [0.4, 0.1, 0.4], rpy = [3.14, 0, 0] }

    [[level]]
      [[level.task]]
      kind = "posture"
      gain = 1.0
      check = false        # not counted by run_ik_stack's ``converged`` (a regulariser)

Kinds and their keys (besides ``kind``, ``name``, ``check`` and, for tasks, ``gain``, ``kp``,
``kd``, ``weight``, ``mask``, ``target``):

=========================  ==================================  ==========================================
kind                       class (wbc.tasks)                   own keys / target
=========================  ==================================  ==========================================
frame_pose                 FramePoseTask                       frame; target {position|offset, rpy|rpy_offset}; trajectory
frame_position             FramePositionTask                   frame; target {position|offset}; trajectory
frame_orientation          FrameOrientationTask                frame; target {rpy|rpy_offset}
relative_frame             RelativeFrameTask                   frame_a, frame_b; target {position|offset, rpy|rpy_offset}
com                        ComTask                             target {position|offset}; trajectory
posture                    PostureTask                         joints = [...]; target = [...] or {joint = value}
momentum                   MomentumTask                        target = [6 values]
joint_limits               JointLimits (constraint)            gain, velocity, a_max, margin
joint_velocity_limits      JointVelocityLimits (constraint)    v_max
=========================  ==================================  ==========================================

Targets default to the task's value at the robot's nominal configuration ``robot.q0``. ``offset``
is added (world axes) to that value; ``rpy_offset`` rotates it (``R = R_offset R_q0``, world
axes); ``position`` / ``rpy`` are absolute (for ``relative_frame``: the offset r_B - r_A and the
rotation C_A^T C_B). ``trajectory = {kind = "circle", center = [...] | center_offset = [...],
radius, period, rpy = [...], phase = 0.0, start = 0.0}`` moves a position target on a circle at
constant speed (``wbc.trajectories.CircularPath``) in the plane rotated by ``rpy`` (default the
horizontal xy plane), with the reference velocity and acceleration as feed-forward.

Every error names the file, the level and the task: unknown kinds and keys and wrong-size targets
raise :class:`~wbc.errors.ConfigError`, unknown frames :class:`~wbc.errors.UnknownFrameError`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ._toml import STACK_KIND, find_data_file, is_stack_file, list_data_files, read_toml
from ._validate import boolean, check_keys, did_you_mean, finite, real, scalar, string, vector
from .errors import ConfigError, InputError, ModelError, UnknownFrameError
from .model.robot import RobotModel
from .scenario import profile_frame
from .spatial.rotations import rpy_to_matrix
from .stack import Stack
from .tasks import (
    ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, JointLimits, JointVelocityLimits,
    MomentumTask, PostureTask, RelativeFrameTask,
)
from .trajectories import CircularPath

__all__ = ["load_stack", "read_stack_file", "list_stacks", "is_stack_file", "run_ik_stack",
           "StackConfig", "Reference", "CircleTrajectory", "STACK_KIND"]


_TOP_KEYS = {"name", "description", "robot", "kind", "duration", "dt", "tolerance", "level"}
_LEVEL_KEYS = {"name", "task"}
_COMMON = {"kind", "name", "check"}
_TASK_COMMON = _COMMON | {"gain", "kp", "kd", "weight", "mask", "target"}
_KINDS: dict[str, set[str]] = {
    "frame_pose": _TASK_COMMON | {"frame", "trajectory"},
    "frame_position": _TASK_COMMON | {"frame", "trajectory"},
    "frame_orientation": _TASK_COMMON | {"frame"},
    "relative_frame": _TASK_COMMON | {"frame_a", "frame_b"},
    "com": _TASK_COMMON | {"trajectory"},
    "posture": _TASK_COMMON | {"joints"},
    "momentum": _TASK_COMMON,
    "joint_limits": _COMMON | {"gain", "velocity", "a_max", "margin"},
    "joint_velocity_limits": _COMMON | {"v_max"},
}
_TARGET_KEYS = {
    "frame_pose": {"position", "offset", "rpy", "rpy_offset"},
    "frame_position": {"position", "offset"},
    "frame_orientation": {"rpy", "rpy_offset"},
    "relative_frame": {"position", "offset", "rpy", "rpy_offset"},
    "com": {"position", "offset"},
}
_TRAJ_KEYS = {"kind", "center", "center_offset", "radius", "period", "rpy", "phase", "start"}


# ---------------------------------------------------------------------------------- trajectories
class _ConstantRate:
    """Timing law s(t) = s0 + rate (t - t0): constant speed along a path (no end)."""

    def __init__(self, rate: float, s0: float = 0.0, t0: float = 0.0):
        self.rate, self.s0, self.t0 = float(rate), float(s0), float(t0)

    def sample(self, t):
        t = np.asarray(t, float)
        s = self.s0 + self.rate * (t - self.t0)
        return s, np.full_like(s, self.rate), np.zeros_like(s)


class CircleTrajectory:
    """A full circle per ``period`` seconds, forever: ``sample(t) -> (p, pdot, pddot)``."""

    def __init__(self, center, radius: float, period: float, rotation=None, phase: float = 0.0,
                 start: float = 0.0):
        period = scalar(period, "circle period (s)", positive=True)
        radius = scalar(radius, "circle radius (m)", positive=True)
        rate = 2.0 * np.pi * radius / period
        timing = _ConstantRate(rate, s0=float(phase) * float(radius), t0=float(start))
        self.path = CircularPath(center, radius, rotation, timing)
        self.center, self.radius, self.period = self.path.center, self.path.radius, float(period)

    def sample(self, t: float):
        return self.path.sample(float(t))


@dataclass
class Reference:
    """A time-varying target of one task (``trajectory`` key)."""

    task: Any
    trajectory: CircleTrajectory

    def update(self, t: float) -> None:
        p, v, a = self.trajectory.sample(t)
        task = self.task
        if isinstance(task, FramePoseTask):
            task.set_target(pin.SE3(task.target.rotation, p), velocity=np.r_[v, 0.0, 0.0, 0.0],
                            acceleration=np.r_[a, 0.0, 0.0, 0.0])
        else:  # FramePositionTask, ComTask
            task.set_target(p, velocity=v, acceleration=a)


@dataclass
class StackConfig:
    """A parsed task-stack file: the stack plus what ``run_ik_stack`` needs."""

    name: str
    path: Path
    robot: RobotModel
    stack: Stack
    description: str = ""
    robot_name: str | None = None
    duration: float = 3.0
    dt: float = 0.01
    tolerance: float = 1e-3
    references: list[Reference] = field(default_factory=list)
    checked: list[str] = field(default_factory=list)  # task names counted by ``converged``

    def update_references(self, t: float) -> None:
        """Move the trajectory targets to time ``t`` (call before each solve)."""
        for r in self.references:
            r.update(t)


# ---------------------------------------------------------------------------------- file lookup
def _resolve(path_or_name) -> Path:
    p = find_data_file(path_or_name, "tasks")
    if p is None:
        raise ConfigError(f"unknown task stack {str(path_or_name)!r}{did_you_mean(str(path_or_name), list_stacks())}; "
                          f"known stacks: {', '.join(list_stacks())}")
    return p


def list_stacks() -> list[str]:
    """Names of the shipped task-stack files (``tasks/*.toml`` with ``kind = "ik"``)."""
    return [p.stem for p in list_data_files("tasks") if is_stack_file(p)]


# ---------------------------------------------------------------------------------- parsing helpers
# (the checks themselves live in wbc._validate; here ``where`` names the file, the level and the task)
def _frame(robot: RobotModel, name, key: str, where: str) -> str:
    if not isinstance(name, str):
        raise ConfigError(f"{where}: {key} must be a frame name (string), got {name!r}")
    name = profile_frame(robot, name, f"{where}: {key}")  # ("@end_effector": the profile's frame)
    try:
        robot.frame_id(name)
    except UnknownFrameError as exc:
        err = UnknownFrameError(name, robot.name, robot.frame_names)
        err.args = (f"{where}: {key}: {exc}",)
        raise err from None
    return name


def _placement_q0(robot: RobotModel, frame: str) -> pin.SE3:
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, robot.q0)
    return d.oMf[robot.frame_id(frame)].copy()


def _position_target(tg: dict, p0: np.ndarray, where: str) -> np.ndarray | None:
    if "position" in tg and "offset" in tg:
        raise ConfigError(f"{where}: target has both position and offset; give one")
    if "position" in tg:
        return vector(tg["position"], 3, f"{where}: target.position", error=ConfigError)
    if "offset" in tg:
        return p0 + vector(tg["offset"], 3, f"{where}: target.offset", error=ConfigError)
    return None


def _rotation_target(tg: dict, R0: np.ndarray, where: str) -> np.ndarray | None:
    if "rpy" in tg and "rpy_offset" in tg:
        raise ConfigError(f"{where}: target has both rpy and rpy_offset; give one")
    if "rpy" in tg:
        return rpy_to_matrix(vector(tg["rpy"], 3, f"{where}: target.rpy", error=ConfigError))
    if "rpy_offset" in tg:
        return rpy_to_matrix(vector(tg["rpy_offset"], 3, f"{where}: target.rpy_offset", error=ConfigError)) @ R0
    return None


def _trajectory(spec, p0: np.ndarray, where: str) -> CircleTrajectory:
    check_keys(spec, _TRAJ_KEYS, f"{where}: trajectory")
    kind = spec.get("kind")
    if kind != "circle":
        raise ConfigError(f"{where}: unknown trajectory kind {kind!r}; known: ['circle']")
    for k in ("radius", "period"):
        if k not in spec:
            raise ConfigError(f"{where}: trajectory needs {k}")
    if ("center" in spec) == ("center_offset" in spec):
        raise ConfigError(f"{where}: trajectory needs exactly one of center or center_offset")
    c = vector(spec["center"], 3, f"{where}: trajectory.center", error=ConfigError) if "center" in spec \
        else p0 + vector(spec["center_offset"], 3, f"{where}: trajectory.center_offset", error=ConfigError)
    R = rpy_to_matrix(vector(spec["rpy"], 3, f"{where}: trajectory.rpy", error=ConfigError)) if "rpy" in spec else np.eye(3)
    return CircleTrajectory(
        c, scalar(spec["radius"], f"{where}: trajectory.radius", positive=True, error=ConfigError),
        scalar(spec["period"], f"{where}: trajectory.period", positive=True, error=ConfigError), R,
        phase=scalar(spec.get("phase", 0.0), f"{where}: trajectory.phase", error=ConfigError),
        start=scalar(spec.get("start", 0.0), f"{where}: trajectory.start", error=ConfigError),
    )


# ---------------------------------------------------------------------------------- one task
def _frame_task(t: dict, robot: RobotModel, kw: dict, kind: str, where: str):
    """A frame_pose / frame_position / frame_orientation task and its trajectory reference (or None)."""
    tg, traj, ref = t.get("target"), t.get("trajectory"), None
    if "frame" not in t:
        raise ConfigError(f"{where}: {kind} needs frame = NAME")
    frame = _frame(robot, t["frame"], "frame", where)
    T0 = _placement_q0(robot, frame)
    if tg is not None:
        check_keys(tg, _TARGET_KEYS[kind], f"{where}: target")
        p = _position_target(tg, T0.translation, where) if kind != "frame_orientation" else None
        R = _rotation_target(tg, T0.rotation, where) if kind != "frame_position" else None
        if kind == "frame_pose":
            kw["target"] = pin.SE3(T0.rotation if R is None else R, T0.translation if p is None else p)
        elif kind == "frame_position" and p is not None:
            kw["target"] = p
        elif kind == "frame_orientation" and R is not None:
            kw["target"] = R
    cls = {"frame_pose": FramePoseTask, "frame_position": FramePositionTask,
           "frame_orientation": FrameOrientationTask}[kind]
    item = _construct(cls, (frame, robot), kw, where)
    if traj is not None:
        ref = Reference(item, _trajectory(traj, T0.translation, where))
    return item, ref


def _relative_frame_task(t: dict, robot: RobotModel, kw: dict, kind: str, where: str):
    """A relative_frame task (frame_b's pose in frame_a), no reference."""
    tg = t.get("target")
    for k in ("frame_a", "frame_b"):
        if k not in t:
            raise ConfigError(f"{where}: relative_frame needs frame_a and frame_b")
    fa = _frame(robot, t["frame_a"], "frame_a", where)
    fb = _frame(robot, t["frame_b"], "frame_b", where)
    item = _construct(RelativeFrameTask, (fa, fb, robot), kw, where)
    if tg is not None:
        check_keys(tg, _TARGET_KEYS[kind], f"{where}: target")
        p = _position_target(tg, item.offset.copy(), where)
        R = _rotation_target(tg, item.rotation.copy(), where)
        item.set_target(item.offset if p is None else p, item.rotation if R is None else R)
    return item, None


def _com_task(t: dict, robot: RobotModel, kw: dict, kind: str, where: str):
    """A com task (target relative to the CoM at q0) and its trajectory reference (or None)."""
    tg, traj, ref = t.get("target"), t.get("trajectory"), None
    d = robot.model.createData()
    c0 = pin.centerOfMass(robot.model, d, robot.q0).copy()
    if tg is not None:
        check_keys(tg, _TARGET_KEYS[kind], f"{where}: target")
        p = _position_target(tg, c0, where)
        if p is not None:
            kw["target"] = p
    item = _construct(ComTask, (robot,), kw, where)
    if traj is not None:
        ref = Reference(item, _trajectory(traj, c0, where))
    return item, ref


def _posture_task(t: dict, robot: RobotModel, kw: dict, kind: str, where: str):
    """A posture task on ``joints`` (default all), the target a table by joint name or one value each."""
    tg = t.get("target")
    joints = t.get("joints")
    if joints is not None:
        if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints):
            raise ConfigError(f"{where}: joints must be a non-empty list of joint names, got {joints!r}")
        for j in joints:
            if j not in robot.joint_names:
                raise ConfigError(f"{where}: robot {robot.name!r} has no joint {j!r}"
                                  f"{did_you_mean(j, robot.joint_names)}")
        kw["joints"] = joints
    names = joints if joints is not None else robot.joint_names
    if tg is not None:
        if isinstance(tg, dict):
            bad = set(tg) - set(names)
            if bad:
                raise ConfigError(f"{where}: target names joints {sorted(bad)} that the task does not "
                                  f"control; its joints: {names}")
            q0 = robot.joint_positions(robot.q0)
            vals = np.array([q0[robot.joint_index(j)] for j in names])
            for j, v in tg.items():
                vals[names.index(j)] = scalar(v, f"{where}: target.{j}", error=ConfigError)
            kw["target"] = vals
        else:
            kw["target"] = vector(tg, len(names), f"{where}: target (one value per joint)", error=ConfigError)
    return _construct(PostureTask, (robot,), kw, where), None


def _momentum_task(t: dict, robot: RobotModel, kw: dict, kind: str, where: str):
    """A momentum task, the target ``[linear; angular]`` (6)."""
    tg = t.get("target")
    if tg is not None:
        mom = vector(tg, 6, f"{where}: target (momentum [linear; angular])", error=ConfigError)
    item = _construct(MomentumTask, (robot,), kw, where)
    if tg is not None:
        item.set_target(mom)
    return item, None


def _build_item(t: dict, robot: RobotModel, where: str):
    """(item, reference or None, checked) for one [[level.task]] table."""
    if not isinstance(t, dict):
        raise ConfigError(f"{where}: a task must be a table, got {t!r}")
    kind = t.get("kind")
    if kind is None:
        raise ConfigError(f"{where}: task has no kind; known kinds: {sorted(_KINDS)}")
    if kind not in _KINDS:
        raise ConfigError(f"{where}: unknown task kind {kind!r}; known kinds: {sorted(_KINDS)}")
    where = f"{where} ({kind}{', ' + repr(t['name']) if 'name' in t else ''})"
    check_keys(t, _KINDS[kind], f"{where}: a {kind} task")
    check = boolean(t.get("check", True), f"{where}: check")

    kw: dict[str, Any] = {}
    if "name" in t:
        kw["name"] = string(t["name"], f"{where}: name")

    # ---- constraints
    if kind == "joint_limits":
        for k in ("gain", "a_max", "margin"):
            if k in t:
                kw[k] = scalar(t[k], f"{where}: {k}", error=ConfigError)
        if "velocity" in t:
            kw["velocity"] = boolean(t["velocity"], f"{where}: velocity")
        return _construct(JointLimits, (robot,), kw, where), None, False
    if kind == "joint_velocity_limits":
        if "v_max" in t:  # a number or one per joint, > 0 (inf: no limit): the constraint checks the rest
            kw["v_max"] = real(t["v_max"], f"{where}: v_max", error=ConfigError)
        return _construct(JointVelocityLimits, (robot,), kw, where), None, False

    # ---- tasks
    # numbers here; the task checks the sizes, the signs and the mask (its InputError becomes a ConfigError)
    for k in ("gain", "kp", "kd", "weight"):
        if k in t:
            kw[k] = finite(t[k], f"{where}: {k}", error=ConfigError)
    if "mask" in t:
        kw["mask"] = t["mask"]
    build = {"frame_pose": _frame_task, "frame_position": _frame_task, "frame_orientation": _frame_task,
             "relative_frame": _relative_frame_task, "com": _com_task, "posture": _posture_task,
             "momentum": _momentum_task}.get(kind)
    if build is None:  # pragma: no cover - _KINDS and this table agree
        raise ConfigError(f"{where}: kind {kind!r} not implemented")
    item, ref = build(t, robot, kw, kind, where)
    return item, ref, check


def _construct(cls, args, kw, where):
    try:
        return cls(*args, **kw)
    except UnknownFrameError as exc:
        exc.args = (f"{where}: {exc}",)
        raise
    except (InputError, ModelError, ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc


# ---------------------------------------------------------------------------------- public API
def read_stack_file(path_or_name, robot: RobotModel | str | None = None) -> StackConfig:
    """Parse a task-stack file (a path, or the name of a shipped ``tasks/NAME.toml``).

    ``robot``: a :class:`RobotModel`, a robot name, or None for the file's ``robot`` key.
    """
    p = _resolve(path_or_name)
    d = read_toml(p)
    f = p.name
    if d.get("kind") != STACK_KIND:
        if "kind" not in d:
            raise ConfigError(f"{f}: not a task-stack file (no kind = {STACK_KIND!r}; the other tasks/*.toml "
                              f"are locomotion scenarios, see wbc.scenario)")
        raise ConfigError(f"{f}: unknown stack kind {d['kind']!r}; task-stack files have kind = {STACK_KIND!r}")
    check_keys(d, _TOP_KEYS, f"{f}: top level")
    robot_name = d.get("robot")
    if robot is None:
        if not isinstance(robot_name, str):
            raise ConfigError(f"{f}: no robot given and the file has no robot = NAME")
        robot = robot_name
    if isinstance(robot, str):
        from .model import load_robot

        robot = load_robot(robot)
    levels = d.get("level")
    if not isinstance(levels, list) or not levels:
        raise ConfigError(f"{f}: no [[level]] tables; a task stack needs at least one level")
    cfg = StackConfig(
        name=str(d.get("name", p.stem)), path=p, robot=robot, stack=Stack(),
        description=str(d.get("description", "")), robot_name=robot_name,
        duration=scalar(d.get("duration", 3.0), f"{f}: duration", positive=True, error=ConfigError),
        dt=scalar(d.get("dt", 0.01), f"{f}: dt", positive=True, error=ConfigError),
        tolerance=scalar(d.get("tolerance", 1e-3), f"{f}: tolerance", positive=True, error=ConfigError),
    )
    for i, lv in enumerate(levels):
        wl = f"{f}: level {i}"
        check_keys(lv, _LEVEL_KEYS, f"{wl}: [[level]]")
        tasks = lv.get("task")
        if not isinstance(tasks, list) or not tasks:
            raise ConfigError(f"{wl}: no [[level.task]] tables")
        level = cfg.stack._level(i)
        if "name" in lv:
            level.name = str(lv["name"])
        for j, t in enumerate(tasks):
            wt = f"{wl}, task {j}"
            item, ref, check = _build_item(t, robot, wt)
            try:
                cfg.stack.add(item, level=i)
            except ConfigError as exc:
                raise ConfigError(f"{wt}: {exc}") from None
            if ref is not None:
                cfg.references.append(ref)
            if check and hasattr(item, "compute_error"):
                cfg.checked.append(item.name)
    cfg.update_references(0.0)
    cfg.stack.config = cfg  # the parsed file travels with the stack
    return cfg


def load_stack(path_or_name, robot: RobotModel | str | None = None) -> Stack:
    """The :class:`~wbc.stack.Stack` of a task-stack file; ``stack.config`` is its :class:`StackConfig`
    (trajectory references: call ``stack.config.update_references(t)`` before each solve)."""
    return read_stack_file(path_or_name, robot).stack


def task_errors(stack: Stack, robot: RobotModel) -> dict[str, float]:
    """Norm of the masked error of every task of ``stack`` at the robot's updated state."""
    out = {}
    for lv in stack.levels:
        for t in lv.tasks:
            if isinstance(t, MomentumTask):
                e = (robot.centroidal_matrix @ robot.v - t.target)[t._rows]
            else:
                e = t.compute_error(robot)[t._rows]
            out[t.name] = float(np.linalg.norm(e))
    return out


def run_ik_stack(name, duration: float | None = None, dt: float | None = None, *,
                 robot: RobotModel | str | None = None, backend: str = "daqp", damping: float = 1e-3,
                 limits: bool = True) -> dict[str, Any]:
    """Run a task-stack file kinematically: q <- q (+) IK(q) dt from ``robot.q0`` for ``duration``.

    Returns a summary: ``errors`` (final masked task error norms), ``checked`` (the tasks counted),
    ``max_error`` (over the checked tasks), ``converged`` (max_error < the file's tolerance),
    ``q`` (final configuration), ``steps``, ``failures`` (steps whose QP did not solve),
    ``status`` (last HQP status), ``time_per_step_us``.
    """
    from .formulations.idk import IKSolver

    cfg = read_stack_file(name, robot)
    r = cfg.robot
    T = cfg.duration if duration is None else scalar(duration, "run_ik_stack: duration", positive=True)
    h = cfg.dt if dt is None else scalar(dt, "run_ik_stack: dt", positive=True)
    n = max(1, int(round(T / h)))
    ik = IKSolver(r, cfg.stack, backend=backend, damping=damping, limits=limits)
    q = r.q0.copy()
    zero = np.zeros(r.nv)
    failures, status = 0, "solved"
    t0 = time.perf_counter()
    for k in range(n):
        cfg.update_references(k * h)
        r.update(q, zero)
        res = ik.solve(h)
        status = res.status
        if not res.ok or not np.all(np.isfinite(res.qdot)):
            failures += 1
            continue
        q = r.integrate(q, res.qdot * h)
    elapsed = time.perf_counter() - t0
    cfg.update_references(n * h)
    r.update(q, zero)
    errors = task_errors(cfg.stack, r)
    checked = {k: errors[k] for k in cfg.checked}
    max_err = max(checked.values()) if checked else 0.0
    return {
        "name": cfg.name, "robot": r.name, "duration": n * h, "dt": h, "steps": n,
        "errors": errors, "checked": sorted(checked), "max_error": max_err,
        "tolerance": cfg.tolerance, "converged": bool(max_err < cfg.tolerance and failures == 0),
        "failures": failures, "status": status, "q": q, "time_per_step_us": 1e6 * elapsed / n,
    }
