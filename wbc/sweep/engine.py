"""Running a sweep's runs on Ray: one Ray task per run, each with a wall-clock limit.

Workers build the robot, the controller and the MuJoCo plant from *names* (the robot profile, the
scenario as plain data, the flat parameter dict): a ``RobotModel`` pickles to ~180 MiB (its visual
geometry) and a ``MujocoPlant`` does not pickle at all, so neither ever crosses a process boundary.
What comes back is the flat summary row and, with ``record``, the per-tick log (numpy arrays).

Local and cluster runs differ only in :func:`ray_session`: ``workers=N`` starts a fresh local Ray
with N CPUs (``address="local"``: it never attaches to a cluster found on the machine);
``address="auto"`` or ``"HOST:PORT"`` joins a running cluster and uses all its CPUs.

Fault handling (:func:`run_all`):

* a run that raises is caught in the worker: status ``error``, the exception and the last traceback
  lines in ``error``;
* a run still going ``time_limit`` s after it was handed to a worker is cancelled with
  ``ray.cancel(force=True)`` (its worker process is killed, Ray starts a fresh one): status
  ``timeout``. At most as many tasks as the cluster has CPUs are in flight, so a task starts when
  it is submitted and the limit counts its wall time (building the robot included);
* a run whose worker process dies (killed, out of memory, node lost): status ``worker_died``;
  tasks are never retried (``max_retries=0``), so a run that kills its worker is recorded once;
* Ctrl-C (KeyboardInterrupt in the driver) cancels the runs in flight and returns; what has
  finished was already handed to ``on_outcome``.
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from ..errors import ConfigError
from ..scenario import Scenario
from .spec import Run, perturbations

#: how often (s) the driver wakes up to check the deadlines when nothing finishes
_POLL_S = 0.25


@dataclass
class Outcome:
    """What one run produced (in the driver)."""

    run: Run
    status: str
    error: str = ""
    wall_time_s: float = math.nan
    worker: str = ""
    summary: dict[str, Any] = field(default_factory=dict)
    log: dict[str, Any] | None = None
    feet: tuple[str, ...] = ()


def execute_run(sc: Scenario, params: dict[str, Any], record: bool) -> dict[str, Any]:
    """One run, in a Ray worker: build everything from names, simulate, flatten the summary.

    Never raises for a failing run: the exception is returned as ``status = "error"``.
    """
    from ..profiles import load_profile
    from ..run import simulate
    from .summary import flatten_summary

    t0 = time.perf_counter()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:
        gains = {k[len("gains."):]: v for k, v in params.items() if k.startswith("gains.")}
        s = simulate(sc, robot_name=params["robot"], duration=params["duration"],
                     command=(params["command_vx"], params["command_vy"], params["command_wz"]),
                     seed=params["seed"], progress=False, write_files=False, perturb=perturbations(params),
                     record=record, gains=gains or None)
        log = s.pop("log", None)
        feet = tuple(load_profile(params["robot"]).feet) if record else ()
        return {"status": "ok", "error": "", "summary": flatten_summary(s), "log": log, "feet": feet,
                "wall_time_s": time.perf_counter() - t0, "worker": worker}
    except Exception as exc:  # noqa: BLE001 - a failing run is a result, not a crash of the sweep
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        where = "".join(tb[-3:-1]).strip() if len(tb) > 2 else ""
        return {"status": "error", "error": f"{type(exc).__name__}: {exc}" + (f"\n{where}" if where else ""),
                "summary": {}, "log": None, "feet": (), "wall_time_s": time.perf_counter() - t0, "worker": worker}


def ray_available() -> bool:
    """True if Ray imports."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


@contextlib.contextmanager
def ray_session(workers: int | None = None, address: str | None = None) -> Iterator[int]:
    """Start a local Ray (``workers`` CPUs) or join the cluster at ``address``; yields the number of
    runs to keep in flight (the CPUs available) and shuts the connection down after."""
    import logging

    import ray

    if address is not None and workers is not None:
        raise ConfigError("--workers sizes a local Ray; with --address the cluster's CPUs are used")
    if ray.is_initialized():
        raise ConfigError("Ray is already initialised in this process; a sweep starts or joins its own")
    if address is None:
        n = (os.cpu_count() or 1) if workers is None else workers
        if n < 1:
            raise ConfigError(f"--workers must be at least 1, got {n}")
        ray.init(address="local", num_cpus=n, include_dashboard=False, log_to_driver=False,
                 logging_level=logging.WARNING)
    else:
        if address != "auto":
            _check_reachable(address)
        try:
            ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ConfigError(f"cannot join the Ray cluster at {address!r}: {exc}") from None
    try:
        slots = int(ray.cluster_resources().get("CPU", 0))
        if slots < 1:
            raise ConfigError(f"the Ray cluster{f' at {address}' if address else ''} has no CPUs")
        yield slots
    finally:
        ray.shutdown()


def _check_reachable(address: str, timeout: float = 10.0) -> None:
    """ConfigError unless ``HOST:PORT`` accepts a TCP connection (Ray itself retries a dead
    address for minutes)."""
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ConfigError(f"--address must be 'auto' or HOST:PORT, got {address!r}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ConfigError(f"cannot reach the Ray cluster at {address}: {exc.strerror or exc} "
                          "(is `ray start --head` running there?)") from None


def _outcome_from_exception(run: Run, exc: BaseException, wall: float) -> Outcome:
    import ray.exceptions as rex

    msg = str(exc).strip().splitlines()
    text = f"{type(exc).__name__}: {msg[0] if msg else ''}"
    if isinstance(exc, rex.RayTaskError):
        return Outcome(run, "error", text, wall)
    return Outcome(run, "worker_died", text, wall)


def run_all(sc: Scenario, runs: list[Run], *, slots: int, time_limit: float, record: bool,
            on_outcome: Callable[[Outcome], None]) -> bool:
    """Run ``runs`` on the connected Ray, at most ``slots`` at a time, calling ``on_outcome`` for
    each as it finishes. Returns True if every run was recorded, False after Ctrl-C (the runs in
    flight are cancelled and not recorded)."""
    import ray

    task = ray.remote(num_cpus=1, max_retries=0)(execute_run)
    sc_ref = ray.put(sc)
    todo = deque(runs)
    inflight: dict[Any, tuple[Run, float]] = {}
    try:
        while todo or inflight:
            while todo and len(inflight) < slots:
                r = todo.popleft()
                inflight[task.remote(sc_ref, r.params, record)] = (r, time.monotonic())
            now = time.monotonic()
            next_deadline = min(t0 + time_limit for _, t0 in inflight.values())
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=max(0.0, min(_POLL_S, next_deadline - now)))
            for ref in ready:
                r, t0 = inflight.pop(ref)
                try:
                    d = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    on_outcome(_outcome_from_exception(r, exc, time.monotonic() - t0))
                    continue
                on_outcome(Outcome(r, d["status"], d["error"], d["wall_time_s"], d["worker"], d["summary"],
                                   d["log"], tuple(d["feet"])))
            now = time.monotonic()
            for ref, (r, t0) in list(inflight.items()):
                if now - t0 > time_limit:
                    ray.cancel(ref, force=True)
                    del inflight[ref]
                    on_outcome(Outcome(r, "timeout", f"the run exceeded its time limit of {time_limit:g} s "
                                       "(wall); its worker was stopped", now - t0))
    except KeyboardInterrupt:
        for ref in inflight:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        return False
    return True
