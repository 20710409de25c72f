"""A sweep's results: ``runs.parquet`` (one row per run, written as runs finish) and the records.

``runs.parquet`` columns:

* ``run`` (index in the spec's expansion), the run's parameters (:class:`wbc.sweep.spec.Run`:
  ``robot, command_vx ... duration, gains.NAME``; every parameter, varied or not);
* the summary of :func:`wbc.run.simulate` (:data:`SUMMARY_COLUMNS`: ``fell``, mean speeds,
  ``speed_error`` = ``|(mean vx, vy) - (command vx, vy)|`` m/s, the base height band, solver
  failures, control step times ...), null for a run that did not finish;
* ``status`` (``ok``, ``error``, ``timeout``, ``worker_died``), ``error`` (text), ``wall_time_s``
  (the run's wall time in its worker, or until it was given up), ``worker`` (host:pid),
  ``session`` (1 for the first sweep, 2 for the first ``--resume`` ...), ``finished_at`` (UTC ISO
  time) and ``record_file`` (``records/run-NNNNN.parquet`` with ``--record``).

The file's metadata (key ``wbc.sweep``) holds the spec's name, fingerprint and axes; ``--resume``
refuses a folder written by another spec. Each finished run rewrites the file atomically (write a
temporary file, then rename), so a sweep killed at any point leaves a readable table of what
finished. A lock (``flock`` on ``.sweep.lock``, released by the kernel when the process ends,
even killed) refuses a second sweep into the same folder.

Records (``--record``): one Parquet file per run, one row per control tick: ``t`` (s), ``q0..``
(the Pinocchio configuration: base position, base quaternion x y z w, joints in model order),
``v0..`` (base linear and angular velocity in the base frame, joint velocities), ``tau0..`` (the
commanded joint torques, N m), ``command_vx, command_vy, command_wz`` and ``contact_FOOT`` (bool,
the plant's contact flags) and ``status`` (the controller's).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import socket
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .engine import Outcome
from .spec import SweepSpec
from .summary import SUMMARY_COLUMNS, flatten_summary  # noqa: F401 (flatten_summary: the row's summary part)

RUNS_FILE = "runs.parquet"
LOCK_FILE = ".sweep.lock"
RECORDS_DIR = "records"
META_KEY = b"wbc.sweep"

#: bookkeeping columns (after the parameters and the summary)
RUN_COLUMNS: tuple[tuple[str, str], ...] = (
    ("status", "string"), ("error", "string"), ("wall_time_s", "float64"), ("worker", "string"),
    ("session", "int64"), ("finished_at", "string"), ("record_file", "string"),
)


def _param_type(name: str) -> str:
    if name == "robot":
        return "string"
    if name in ("latency_ticks", "seed"):
        return "int64"
    return "float64"


def schema(spec: SweepSpec):
    """The pyarrow schema of the spec's ``runs.parquet`` (with its metadata)."""
    import pyarrow as pa

    types = {"bool": pa.bool_(), "float64": pa.float64(), "int64": pa.int64(), "string": pa.string()}
    params = list(spec.runs[0].params) if spec.runs else []
    fields = [pa.field("run", pa.int64())]
    fields += [pa.field(p, types[_param_type(p)]) for p in params]
    fields += [pa.field(c, types[t]) for c, t in SUMMARY_COLUMNS + RUN_COLUMNS]
    meta = {"name": spec.name, "spec": str(spec.path), "scenario": spec.scenario.name,
            "fingerprint": spec.fingerprint(), "axes": spec.axis_names, "runs": len(spec.runs),
            "time_limit_s": spec.time_limit}
    return pa.schema(fields, metadata={META_KEY: json.dumps(meta).encode()})


def read_meta(path: Path) -> dict[str, Any]:
    """The ``wbc.sweep`` metadata of a ``runs.parquet``."""
    import pyarrow.parquet as pq

    md = pq.read_schema(path).metadata or {}
    if META_KEY not in md:
        raise ConfigError(f"{path} was not written by wbc sweep (no {META_KEY.decode()} metadata)")
    return json.loads(md[META_KEY])


def write_record(path: Path, log: dict[str, Any], feet: tuple[str, ...]) -> None:
    """One run's per-tick log (see the module docstring) as a Parquet file, atomically."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols: dict[str, Any] = {"t": np.asarray(log["t"], float)}
    for key in ("q", "v", "tau"):
        a = np.asarray(log[key], float)
        for j in range(a.shape[1]):
            cols[f"{key}{j}"] = a[:, j]
    cmd = np.asarray(log["command"], float)
    for j, c in enumerate(("vx", "vy", "wz")):
        cols[f"command_{c}"] = cmd[:, j]
    contact = np.asarray(log["contact"], bool)
    names = list(feet) if len(feet) == contact.shape[1] else [str(j) for j in range(contact.shape[1])]
    for j, f in enumerate(names):
        cols[f"contact_{f}"] = contact[:, j]
    cols["status"] = pa.array([str(x) for x in log["status"]], pa.string())
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(pa.table(cols), tmp)
    os.replace(tmp, path)


class ResultStore:
    """The output folder of one sweep: the lock, ``runs.parquet`` and the records.

    ``resume=False`` refuses a folder that already holds a ``runs.parquet``; ``resume=True``
    continues it (same spec fingerprint required) and :attr:`finished` lists the runs not to run
    again (with ``retry_failed``, the runs whose status is not ``ok`` are dropped and run again).
    """

    def __init__(self, out: Path, spec: SweepSpec, *, resume: bool, retry_failed: bool = False):
        import fcntl

        import pyarrow.parquet as pq

        if out.exists() and not out.is_dir():
            raise ConfigError(f"output folder {out} exists and is not a folder")
        out.mkdir(parents=True, exist_ok=True)
        self.out, self.spec = out, spec
        self._lock_fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self._lock_fd, 512, 0).decode(errors="replace").strip() or "another process"
            os.close(self._lock_fd)
            raise ConfigError(f"{out} is in use by another sweep ({holder}); wait for it to end or pick "
                              "another --out") from None
        os.ftruncate(self._lock_fd, 0)
        os.pwrite(self._lock_fd, f"pid {os.getpid()} on {socket.gethostname()}, since "
                                 f"{_now()}\n".encode(), 0)
        try:
            self.schema = schema(spec)
            self.rows: list[dict[str, Any]] = []
            self.session = 1
            path = out / RUNS_FILE
            if path.exists():
                if not resume:
                    n = pq.read_metadata(path).num_rows
                    raise ConfigError(f"{out} already holds a sweep ({RUNS_FILE}, {n} runs); add --resume to "
                                      "continue it, or pick another --out")
                meta = read_meta(path)
                if meta.get("fingerprint") != spec.fingerprint():
                    raise ConfigError(f"{out} holds the sweep {meta.get('name')!r} of {meta.get('spec')} with "
                                      f"other runs than {spec.path}; --resume continues the same spec only "
                                      "(pick another --out)")
                self.rows = pq.read_table(path).to_pylist()
                if retry_failed:
                    self.rows = [r for r in self.rows if r["status"] == "ok"]
                self.session = max((r["session"] for r in self.rows), default=0) + 1
        except BaseException:
            self.close()
            raise

    @property
    def finished(self) -> set[int]:
        return {r["run"] for r in self.rows}

    def add(self, o: Outcome) -> dict[str, Any]:
        """Record one outcome (its record file first, then the row) and rewrite ``runs.parquet``."""
        record_file = None
        if o.log is not None:
            (self.out / RECORDS_DIR).mkdir(exist_ok=True)
            rel = f"{RECORDS_DIR}/run-{o.run.index:05d}.parquet"
            write_record(self.out / rel, o.log, o.feet)
            record_file = rel
        row: dict[str, Any] = {"run": o.run.index, **o.run.params}
        row.update({c: o.summary.get(c) for c, _ in SUMMARY_COLUMNS})
        row.update(status=o.status, error=o.error, wall_time_s=o.wall_time_s, worker=o.worker,
                   session=self.session, finished_at=_now(), record_file=record_file)
        self.rows.append(row)
        self._write()
        return row

    def _write(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = sorted(self.rows, key=lambda r: r["run"])
        table = pa.Table.from_pylist(rows, schema=self.schema)
        tmp = self.out / (RUNS_FILE + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, self.out / RUNS_FILE)

    def close(self) -> None:
        """Release the lock (idempotent)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # closing the descriptor releases the flock
            self._lock_fd = None


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
