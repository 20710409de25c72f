"""Command line: ``wbc run STACK``, ``wbc robots``, ``wbc stacks``, ``wbc info ROBOT``.

Every input error, from argument parsing included, is one ``wbc: error: ...`` line on stderr with
exit status 2 (a fall in a run: status 1); an internal error (a bug) is one such line with status 3
(``-v`` adds its traceback). Messages go through the ``wbc`` logger (``-v``: debug, ``-q``:
warnings only, no progress bar).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
from pathlib import Path

from .argtypes import int_arg
from .errors import WbcError

log = logging.getLogger("wbc")

RUN_HELP = """\
Simulate a locomotion scenario (tasks/*.toml) on a quadruped in MuJoCo at 1 kHz and write
OUT/playback.html (self-contained meshcat replay, opens offline in any browser), OUT/plots.png and
OUT/summary.json. Exit status 0: done, 1: the robot fell, 2: bad input. --duration is at most
600 s (ten minutes of simulated time: every tick is kept for the plots and the playback).

IK task stacks (kind = "ik" files in tasks/) run kinematically and write OUT/summary.json.

--live streams the run to a meshcat viewer while it simulates: the URL (http://127.0.0.1:PORT/static/)
is printed first; open it in a browser. The run does not wait for the browser, and the viewer
server stops when the run ends (playback.html replays it).

examples:
  wbc run trot                                    # solo12, 0.3 m/s, 10 s -> runs/trot-solo12/
  wbc run trot --robot go2 --duration 5 --command 0.5,0,0 --out runs/go2
  wbc run three_legs                              # lift one foot, balance on three, put it back
  wbc run attitude --live
"""


class _ArgError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse without its own error output: the message comes back as one ``wbc: error:`` line."""

    def error(self, message):  # no SystemExit from main(): return 2 with a clear line
        cmd = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        raise _ArgError(f"{message} (`wbc {cmd + ' ' if cmd else ''}--help` lists the options)")


def _command(s: str) -> tuple[float, float, float]:
    try:
        parts = [float(x) for x in s.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be vx,vy,wz numbers (m/s, m/s, rad/s), e.g. 0.3,0,0; got {s!r}") from None
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"must be 3 numbers vx,vy,wz (m/s, m/s, rad/s), e.g. 0.3,0,0; got {s!r}")
    if not all(math.isfinite(x) for x in parts):
        raise argparse.ArgumentTypeError(f"must be finite numbers, got {s!r}")
    return parts[0], parts[1], parts[2]


def _duration(s: str) -> float:
    from .dispatch import MAX_DURATION_S

    try:
        d = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {s!r}") from None
    if not (math.isfinite(d) and d > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {s!r}")
    if d < 1e-3:
        raise argparse.ArgumentTypeError(f"{s} s is shorter than one control step (0.001 s)")
    if d > MAX_DURATION_S:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_DURATION_S:g} s, got {s}")
    return d


_seed = int_arg(0, "the seed")


def _positive(what: str):
    """An argparse type: a finite number > 0 (else one clear error naming ``what``)."""
    def parse(s: str) -> float:
        try:
            x = float(s)
        except ValueError:
            x = math.nan
        if not (math.isfinite(x) and x > 0):
            raise argparse.ArgumentTypeError(f"{what} must be a number > 0, got {s!r}")
        return x
    return parse


def _fail(msg: str, code: int = 2) -> int:
    """One ``wbc: error: ...`` line on stderr (a message over several lines is joined)."""
    print(f"wbc: error: {' '.join(str(msg).split())}", file=sys.stderr)
    return code


def _check_out(out: Path, default: bool = False) -> str | None:
    """Why ``out`` cannot be the output folder (None if it can). The default runs/<name>/ is created
    with its parents; an explicit --out needs an existing parent (a typo must not create a tree)."""
    parent = out.parent if str(out.parent) else Path(".")
    if out.exists() and not out.is_dir():
        return f"output folder {out} exists and is not a folder"
    if default:
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
    if not parent.exists():
        return f"output folder's parent {parent} does not exist (create it first, or pick another --out)"
    if not parent.is_dir():
        return f"output folder's parent {parent} is not a folder"
    if not os.access(out if out.exists() else parent, os.W_OK):
        return f"output folder {out} is not writable"
    return None


def _print_ik(s: dict) -> None:
    print(f"  {'converged' if s['converged'] else 'NOT converged'}: max task error {s['max_error']:.2e} "
          f"(tolerance {s['tolerance']:g}), {s['steps']} steps, {s['failures']} failed, "
          f"{s['time_per_step_us']:.0f} us/step")


def _print_system(s: dict) -> None:
    for st in s.get("steps", []):
        print(f"  step {st['axis']}: {st['from']:g} -> {st['to']:g}, overshoot {100 * st['overshoot']:.1f}%, "
              f"settling {st['settling_time_s']:.2f} s, final error {st['final_error'] * 1e3:.1f} mm")
    if "final_position_error_m" in s:
        print(f"  final position error {s['final_position_error_m'] * 1e3:.1f} mm, "
              f"max tilt {s['max_tilt_deg']:.1f} deg, thrust clips {s['thrust_clips']}")
    if "max_lateral_velocity_m_s" in s:
        err = s.get("final_ee_error_m", s.get("final_base_error_m"))
        what = "end-effector" if "final_ee_error_m" in s else "base"
        print(f"  final {what} error {err * 1e3:.2f} mm, max sideways base velocity "
              f"{s['max_lateral_velocity_m_s']:.1e} m/s (no-slip rows hard)")
    if "turn_radius_m" in s:
        print(f"  turn radius {s['turn_radius_m']:.2f} m (closed form {s['turn_radius_closed_form_m']:.2f}), "
              f"rate {s['turn_rate_deg_s']:.3f} deg/s (closed form {s['turn_rate_closed_form_deg_s']:.3f}), "
              f"bank {s['bank_deg_steady']:.1f} deg")
    st = s.get("step_time_us")
    if st:
        print(f"  control step median {st['median']:.0f} us, p90 {st['p90']:.0f} us")


def _print_biped(s: dict) -> None:
    ms, cs, st = s["mean_speed"], s["commanded_speed"], s["step_time_us"]
    print(f"  {'FELL at %.2f s' % s['fell_at_s'] if s['fell'] else 'ok'}: {s['duration_s']:.2f} s, "
          f"{s['steps']} steps, distance {s['distance_m']:.2f} m, mean speed vx {ms['vx']:.3f} (cmd "
          f"{cs['vx']:.3f}) vy {ms['vy']:.3f} (cmd {cs['vy']:.3f}) wz {ms['wz']:.3f} (cmd {cs['wz']:.3f})")
    zm, slip = s["zmp_margin_single_support_min_m"], s["foot_slip_max_m"]
    zm = "n/a (no single support yet)" if zm is None else f"{zm * 100:.1f} cm"
    slip = "n/a" if slip is None else f"{slip * 100:.2f} cm"
    print(f"  smallest ZMP margin in single support {zm}, "
          f"foot slip max {slip}, solver failures {s['solver_failures']}, "
          f"max |tau|/limit {s['max_tau_over_limit']:.2f}")
    print(f"  control step median {st['median']:.0f} us, p99 {st.get('p99', float('nan')):.0f} us; "
          f"simulation wall {s['wall_time_s']:.1f} s")


def _print_legged(s: dict) -> None:
    if "steps" in s:  # a biped's walking summary (wbc.run_humanoid)
        return _print_biped(s)
    ms, cs, bh, st = s["mean_speed"], s["commanded_speed"], s["base_height"], s["step_time_us"]
    print(f"  {'FELL at %.2f s' % s['duration_s'] if s['fell'] else 'ok'}: {s['duration_s']:.2f} s, "
          f"distance {s['distance_m']:.2f} m, mean speed vx {ms['vx']:.3f} (cmd {cs['vx']:.3f}) "
          f"vy {ms['vy']:.3f} (cmd {cs['vy']:.3f}) wz {ms['wz']:.3f} (cmd {cs['wz']:.3f})")
    print(f"  base height {bh['min']:.3f}..{bh['max']:.3f} m, solver failures {s['solver_failures']}, "
          f"max |tau|/limit {s['max_tau_over_limit']:.2f}, friction cone violation "
          f"{s['max_friction_cone_violation_N']:.2g} N, contact switches {s['contact_switches']}")
    m, g = s.get("mpc"), s.get("gait_schedule")
    if g:
        print(f"  gait {s['gait']} (period {g['period_s']:.3f} s, duty {g['duty']:.2f}), planner {s.get('planner')}"
              + (f"; MPC {m['solves']} solves, median {m['solve_ms_median']:.2f} ms, p99 {m['solve_ms_p99']:.2f} ms, "
                 f"CPU median {m['solve_cpu_ms_median']:.2f} ms, p99 {m['solve_cpu_ms_p99']:.2f} ms, "
                 f"{m['failures']} failed"
                 if m and m.get("solves") else ""))
    if s["pushes"]:
        print(f"  {len(s['pushes'])} pushes (seed {s['seed']}): "
              + ", ".join(f"{p['time']:.2f} s {math.hypot(*p['velocity'][:2]):.2f} m/s" for p in s["pushes"][:4])
              + (" ..." if len(s["pushes"]) > 4 else ""))
    m = s.get("motion")
    if m and m.get("kind") == "three_legs":
        print(f"  three legs: {m['foot']} held {m['held_s']:.1f} s at {m['clearance_min_m'] * 100:.1f}.."
              f"{m['clearance_max_m'] * 100:.1f} cm (max plant force on it {m['lifted_force_max_N']:.2g} N), "
              f"{'put back' if m['completed'] else 'NOT put back'}")
    print(f"  control step median {st['median']:.0f} us, p90 {st['p90']:.0f} us, max {st['max']:.0f} us; "
          f"simulation wall {s['wall_time_s']:.1f} s")


def _run(args) -> int:
    from .dispatch import check_legged_options, check_robot_for_scenario, run_stack, stack_kind

    kind = stack_kind(args.stack, args.robot)
    check_legged_options(args.stack, kind, command=args.command, live=args.live)
    if kind == "ik":
        name, what = Path(args.stack).stem, "IK task stack"
    else:
        from .scenario import load_scenario

        sc = load_scenario(args.stack)
        robot = args.robot or sc.robot
        if kind == "legged":
            msg = check_robot_for_scenario(robot, sc.name)
            if msg:
                return _fail(msg)
        name, what = f"{sc.name}-{Path(robot).stem}", f"{'system' if kind == 'system' else 'robot'} {robot}"
    out = args.out if args.out is not None else Path("runs") / name
    msg = _check_out(out, default=args.out is None)
    if msg:
        return _fail(msg)
    if not args.quiet:
        dur = f", {args.duration:g} s" if args.duration is not None else ""
        print(f"wbc run {Path(args.stack).stem}: {what}{dur} -> {out}/", flush=True)
    gait = {"planner": args.planner, "name": args.gait, "period": args.period, "duty": args.duty}
    kind, s = run_stack(args.stack, robot=args.robot, duration=args.duration, command=args.command, out_dir=out,
                        seed=args.seed, live=args.live, progress=not args.quiet, gait=gait)
    {"ik": _print_ik, "system": _print_system, "legged": _print_legged}[kind](s)
    print(f"  wrote {out}/" + ("summary.json" if kind == "ik" else "playback.html, plots.png, summary.json"))
    if args.json:
        from .viewer.output import summary_json

        print(summary_json(s, indent=None))
    if kind == "ik":
        return 0 if s["converged"] else 1
    return 1 if s.get("fell") else 0


class _Formatter(logging.Formatter):
    """Info messages as they are; warnings and errors as ``wbc: warning: ...``."""

    def format(self, record: logging.LogRecord) -> str:
        msg = super().format(record)
        return msg if record.levelno == logging.INFO else f"wbc: {record.levelname.lower()}: {msg}"


class _StderrHandler(logging.StreamHandler):
    """Writes to the current ``sys.stderr`` (which tests and notebooks may replace)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


def _configure_logging(verbose: int, quiet: bool) -> None:
    """The ``wbc`` logger of the command line: warnings always (``wbc: warning: ...``), progress
    messages unless ``-q``, debug messages with ``-v``."""
    logger = logging.getLogger("wbc")
    for h in [h for h in logger.handlers if isinstance(h, _StderrHandler)]:
        logger.removeHandler(h)
    h = _StderrHandler()
    h.setFormatter(_Formatter())
    logger.addHandler(h)
    logger.propagate = False
    logger.setLevel(logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO)


def _parser() -> _Parser:
    from .dispatch import MAX_DURATION_S

    ap = _Parser(prog="wbc", description="Whole-body control for legged robots and arms")
    _verbosity(ap, None)
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="simulate a stack (tasks/*.toml) on a robot in MuJoCo",
                       description=RUN_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("stack", help="stack name (`wbc stacks` lists them) or a .toml path")
    r.add_argument("--robot", help="robot profile name or path to a profile .toml (default: the stack's; "
                                   "`wbc robots` lists them)")
    r.add_argument("--duration", type=_duration,
                   help=f"simulated seconds, at most {MAX_DURATION_S:g} (default: the stack's)")
    r.add_argument("--command", type=_command, metavar="VX,VY,WZ",
                   help="body velocity command in m/s, m/s, rad/s (default: the stack's), e.g. 0.3,0,0")
    r.add_argument("--out", type=Path, help="output folder (default runs/<stack>-<robot>/); its parent must exist")
    r.add_argument("--seed", type=_seed, default=0,
                   help="seed of the run's random parts (default 0): the time, direction and size of the "
                        "stack's random pushes ([[push]] random = true, e.g. trot_push); one seed gives the "
                        "same summary.json, its wall-clock fields (step_time_us, wall_time_s, "
                        "realtime_factor) aside")
    r.add_argument("--planner", choices=("mpc", "raibert"),
                   help="quadruped planner: the convex MPC over the whole-body QP, or Raibert footholds over "
                        "the integrated base reference (default: mpc for flying_trot, pace, bound, pronk, "
                        "gallop, else raibert)")
    r.add_argument("--gait", help="quadruped gait of wbc/gaits/gaits.toml (default: the stack's): trot, "
                                  "flying_trot, pace, bound, pronk, gallop, walk, stand")
    r.add_argument("--period", type=_positive("the gait period (s)"), help="gait period in s (default: the gait's)")
    r.add_argument("--duty", type=_positive("the duty factor"),
                   help="fraction of the period a foot is down, in (0, 1] (default: the gait's)")
    r.add_argument("--live", action="store_true",
                   help="also stream the run to a live meshcat viewer (prints its URL; does not wait for a browser)")
    r.add_argument("--json", action="store_true", help="also print the summary as one JSON line")
    _verbosity(r, argparse.SUPPRESS)
    for name, text in (("robots", "list robot profiles"), ("stacks", "list stacks")):
        _verbosity(sub.add_parser(name, help=text), argparse.SUPPRESS)
    i = sub.add_parser("info", help="print a robot's model summary")
    i.add_argument("robot")
    _verbosity(i, argparse.SUPPRESS)
    from .sweep.cli import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    return ap


def _verbosity(p: argparse.ArgumentParser, default) -> None:
    """``-v`` / ``-q`` on the main parser and on each command (``wbc -q run ...`` or ``wbc run ... -q``)."""
    p.add_argument("-v", "--verbose", action="count", default=0 if default is None else default,
                   help="more messages (debug; tracebacks of internal errors)")
    p.add_argument("-q", "--quiet", action="store_true", default=False if default is None else default,
                   help="warnings and results only: no progress bar, no progress messages")


def main(argv: list[str] | None = None) -> int:
    ap = _parser()
    try:
        args = ap.parse_args(argv)
    except _ArgError as exc:
        return _fail(str(exc))
    except SystemExit as exc:  # --help
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    _configure_logging(args.verbose, args.quiet)
    try:
        if args.cmd == "robots":
            from .profiles import list_profiles, load_profile

            for n in list_profiles():
                p = load_profile(n)
                print(f"{n:10s} {p.description}")
            return 0
        if args.cmd == "stacks":
            from .scenario import list_ik_stacks, list_scenarios, load_scenario, scenario_path, tomllib

            for n in list_scenarios():
                print(f"{n:14s} {load_scenario(n).description}")
            for n in list_ik_stacks():
                desc = tomllib.loads(scenario_path(n).read_text()).get("description", "")
                print(f"{n:14s} [ik] {desc}")
            return 0
        if args.cmd == "sweep":
            from .sweep.cli import run as run_sweep

            return run_sweep(args)
        if args.cmd == "info":
            from .dispatch import resolve_robot

            print(resolve_robot(args.robot).summary())
            return 0
        return _run(args)
    except KeyboardInterrupt:
        print("", file=sys.stderr)
        return _fail("interrupted", 130)
    except (WbcError, ValueError) as exc:
        return _fail(str(exc))
    except MemoryError as exc:
        return _fail(f"out of memory ({exc}); try a shorter --duration")
    except OSError as exc:
        return _fail(f"{exc.strerror or exc}: {exc.filename}" if exc.filename else str(exc))
    except Exception as exc:  # noqa: BLE001 - a bug: say so (the traceback with -v)
        log.debug("internal error", exc_info=True)
        hint = "" if args.verbose else " (run with -v for the traceback)"
        return _fail(f"internal error, please report it: {type(exc).__name__}: {exc}{hint}", 3)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
