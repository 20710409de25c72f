"""``wbc sweep SPEC.toml`` (also ``python -m wbc.sweep SPEC.toml``).

Exit status: 0 every run recorded, 1 some runs failed (error, timeout, worker died; a fall is a
result, not a failure), 2 bad input (or Ray / pyarrow missing), 130 interrupted (Ctrl-C; what
finished is kept, ``--resume`` continues).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from ..argtypes import int_arg
from ..errors import WbcError
from ..progress import Progress

INSTALL_HINT = ('wbc sweep needs Ray and pyarrow, the "sweep" extra: pip install ".[sweep]" '
                '(from a wbc checkout), or pip install "ray[default]>=2.9" "pyarrow>=14"')

HELP = """\
Run many closed-loop simulations of one scenario on Ray, varying robots, commands, gains, pushes,
model errors and seeds (see sweeps/*.toml and wbc.sweep.spec for the spec format), and write
OUT/runs.parquet (one row per run, written as runs finish), OUT/plots.png (push-recovery polar map,
survival per axis value, speed error distribution) and, with --record, OUT/records/run-NNNNN.parquet.

Local by default: --workers N (default: the machine's cores) starts a local Ray. --address auto or
--address HOST:PORT joins a running Ray cluster instead (wbc must be installed on its nodes).

exit status: 0 done, 1 some runs failed (error / timeout / worker died), 2 bad input,
130 interrupted (finished runs are kept; rerun with --resume)

examples:
  wbc sweep sweeps/push_recovery.toml --workers 2
  wbc sweep sweeps/model_variation.toml --address 127.0.0.1:6379 --out runs/mv
  wbc sweep sweeps/push_recovery.toml --resume          # after Ctrl-C: skip the finished runs
"""


def _address(s: str) -> str:
    host, sep, port = s.rpartition(":")
    if s != "auto" and not (sep and host and port.isdigit()):
        raise argparse.ArgumentTypeError(f"must be 'auto' or HOST:PORT (e.g. 127.0.0.1:6379), got {s!r}")
    return s


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The sweep's arguments on ``p`` (shared by ``wbc sweep`` and ``python -m wbc.sweep``)."""
    p.add_argument("spec", type=Path, help="sweep spec (.toml; see sweeps/)")
    p.add_argument("--out", type=Path, help="output folder (default runs/sweep-<spec name>/)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int_arg(1, "the number of workers"), help=f"local Ray with N worker CPUs (default: {os.cpu_count()})")
    g.add_argument("--address", type=_address, help="join a running Ray cluster: 'auto' or HOST:PORT")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out, skipping finished runs")
    p.add_argument("--retry-failed", action="store_true",
                   help="with --resume: also run again the runs that errored, timed out or lost their worker")
    p.add_argument("--record", action="store_true",
                   help="also store each run's per-tick state, command, torque and contacts (records/*.parquet)")
    p.add_argument("--dry-run", action="store_true", help="print the runs the spec expands to and exit")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``sweep`` to ``wbc``'s subcommands; ``run(args)`` executes it."""
    p = subparsers.add_parser("sweep", help="run many simulations on Ray (push maps, model variation, datasets)",
                              description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return p


def _fail(msg: str, code: int = 2) -> int:
    print(f"wbc: error: {msg}", file=sys.stderr)
    return code


class _Progress:
    """The sweep's :class:`wbc.progress.Progress` over the runs, with the counts of done, failed and
    fallen after the count."""

    def __init__(self, total: int, enabled: bool):
        self.done = self.failed = self.fallen = 0
        self.bar = Progress(total, enabled, desc="sweep", unit="run")
        self._post()

    def _post(self) -> None:
        self.bar.postfix(f"done {self.done}, failed {self.failed}, fallen {self.fallen}")

    def update(self, status: str, fell: bool | None) -> None:
        self.done += 1
        self.failed += status != "ok"
        self.fallen += bool(fell)
        self._post()
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def run(args: argparse.Namespace) -> int:
    """Execute ``wbc sweep`` (see :data:`HELP`)."""
    try:
        import pyarrow  # noqa: F401
        import ray  # noqa: F401
    except ImportError as exc:
        return _fail(f"{exc.name or exc} is not installed. {INSTALL_HINT}")
    try:
        return _sweep(args)
    except KeyboardInterrupt:
        print("\nwbc: interrupted", file=sys.stderr)
        return 130
    except WbcError as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"{exc.strerror or exc}: {exc.filename}" if exc.filename else str(exc))


def _sweep(args: argparse.Namespace) -> int:
    from .engine import Outcome, ray_session, run_all
    from .report import write_report
    from .results import RUNS_FILE, ResultStore
    from .spec import axis_value, load_spec

    spec = load_spec(args.spec)
    if args.retry_failed and not args.resume:
        return _fail("--retry-failed goes with --resume")
    axes = ", ".join(f"{a.name} ({len(a.values)} {a.kind})" for a in spec.axes) or "none"
    if args.dry_run:
        print(f"{spec.path}: {len(spec.runs)} runs of {spec.scenario.name!r}, axes: {axes}; "
              f"time limit {spec.time_limit:g} s per run")
        for r in spec.runs:
            print(f"  run {r.index:5d}: " + ", ".join(f"{k}={axis_value(r.params, k)}" for k in spec.axis_names))
        return 0
    out = args.out if args.out is not None else Path("runs") / f"sweep-{spec.name}"
    store = ResultStore(out, spec, resume=args.resume, retry_failed=args.retry_failed)
    try:
        done = store.finished
        todo = [r for r in spec.runs if r.index not in done]
        where = f"Ray cluster at {args.address}" if args.address else \
            f"local Ray, {args.workers or os.cpu_count()} workers"
        print(f"wbc sweep {spec.name}: {len(spec.runs)} runs of {spec.scenario.name!r} ({axes}) on {where} "
              f"-> {out}/" + (f"; {len(done)} finished runs skipped (--resume)" if done else ""), flush=True)
        interrupted = False
        t0 = time.perf_counter()
        if todo:
            with ray_session(args.workers, args.address) as slots:
                bar = _Progress(len(todo), not args.quiet)

                def on_outcome(o: Outcome) -> None:
                    store.add(o)
                    bar.update(o.status, o.summary.get("fell"))
                    if o.status != "ok":
                        bar.bar.write(f"  run {o.run.index}: {o.status}: {o.error.splitlines()[0] if o.error else ''}")

                try:
                    interrupted = not run_all(spec.scenario, todo, slots=slots, time_limit=spec.time_limit,
                                              record=args.record, on_outcome=on_outcome)
                finally:
                    bar.close()
        wall = time.perf_counter() - t0
        rows = store.rows
        failed = sum(r["status"] != "ok" for r in rows)
        fell = sum(bool(r["fell"]) for r in rows)
        if interrupted:
            print(f"wbc: interrupted: {len(rows)} of {len(spec.runs)} runs kept in {out}/{RUNS_FILE}; "
                  f"rerun with --resume to finish", file=sys.stderr)
        else:
            print(f"  {len(rows)} runs recorded ({len(todo)} this session in {wall:.1f} s wall): "
                  f"{len(rows) - failed - fell} survived, {fell} fell, {failed} failed")
        if rows:
            stats = write_report(out / RUNS_FILE, out / "plots.png")
            if "push_map" in stats:
                pm = ", ".join(f"{d:g} deg: {s:g}" for d, s in stats["push_map"].items())
                print(f"  largest push survived per direction (m/s): {pm}")
            print(f"  wrote {out}/{RUNS_FILE}, {out}/plots.png" + (f", {out}/records/" if args.record else ""))
        if interrupted:
            return 130
        return 1 if failed else 0
    finally:
        store.close()
