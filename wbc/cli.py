"""Command line: ``wbc run STACK``, ``wbc robots``, ``wbc stacks``, ``wbc info ROBOT``.

Every input error ends with one ``wbc: error: ...`` line on stderr and exit status 2 (a fall in a
run: status 1); no traceback unless the error is a bug (then status 3, with the traceback).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import traceback
from pathlib import Path

from .errors import WbcError

RUN_HELP = """\
Simulate a locomotion scenario (tasks/*.toml) on a quadruped in MuJoCo at 1 kHz and write
OUT/playback.html (self-contained meshcat replay, opens offline in any browser), OUT/plots.png and
OUT/summary.json. Exit status 0: done, 1: the robot fell, 2: bad input.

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
    def error(self, message):  # no SystemExit from main(): return 2 with a clear line
        raise _ArgError(f"{self.format_usage()}{self.prog}: error: {message}")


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
    try:
        d = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {s!r}") from None
    if not (math.isfinite(d) and d > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {s!r}")
    return d


def _fail(msg: str, code: int = 2) -> int:
    print(f"wbc: error: {msg}", file=sys.stderr)
    return code


def _check_robot_for_scenario(name: str, stack: str) -> str | None:
    """None if ``name`` can run a legged scenario, else the message why not."""
    from .profiles import list_profiles, load_profile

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
    if len(prof.feet) != 4 or not getattr(prof, "floating_base", True):
        what = prof.description or name
        return (f"stack {stack!r} is a legged (quadruped) stack but robot {name!r} ({what}) has "
                f"{len(prof.feet)} feet; use a quadruped: {', '.join(quads)}")
    return None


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


def _run_ik(args) -> int:
    from .config import run_ik_stack

    if args.command is not None or args.live:
        return _fail(f"{args.stack!r} is an IK task stack: --command and --live apply to locomotion scenarios")
    out = args.out if args.out is not None else Path("runs") / f"{Path(args.stack).stem}"
    msg = _check_out(out, default=args.out is None)
    if msg:
        return _fail(msg)
    print(f"wbc run {args.stack}: IK task stack" + (f", {args.duration:g} s" if args.duration else "")
          + f" -> {out}/")
    s = run_ik_stack(args.stack, duration=args.duration, robot=args.robot)
    s = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in s.items()}
    print(f"  {'converged' if s['converged'] else 'NOT converged'}: max task error {s['max_error']:.2e} "
          f"(tolerance {s['tolerance']:g}), {s['steps']} steps, {s['failures']} failed, "
          f"{s['time_per_step_us']:.0f} us/step")
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(s, indent=2))
    print(f"  wrote {out}/summary.json")
    if args.json:
        print(json.dumps(s))
    return 0 if s["converged"] else 1


def _run_system(args, sc, robot: str) -> int:
    """Multirotors and mobile manipulators (wbc.systems.runner), same outputs as legged runs."""
    import sys as _sys

    from .scenario import scenario_path
    from .systems.runner import simulate_system

    if args.command is not None:
        return _fail(f"--command applies to legged stacks; {robot!r} runs the {sc.name!r} system scenario")
    if args.duration is not None and not args.duration >= 1e-3:
        return _fail(f"--duration {args.duration:g} s is shorter than one control step (0.001 s)")
    out = args.out if args.out is not None else Path("runs") / f"{sc.name}-{Path(robot).stem}"
    msg = _check_out(out, default=args.out is None)
    if msg:
        return _fail(msg)
    if _sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    raw = tomllib.loads(scenario_path(args.stack).read_text())
    if not args.quiet:
        print(f"wbc run {sc.name}: system {robot} -> {out}/", flush=True)
    s = simulate_system(raw, robot, args.duration, out, progress=not args.quiet)
    for st in s.get("steps", []):
        print(f"  step {st['axis']}: {st['from']:g} -> {st['to']:g}, overshoot {100 * st['overshoot']:.1f}%, "
              f"settling {st['settling_time_s']:.2f} s, final error {st['final_error'] * 1e3:.1f} mm")
    if "final_position_error_m" in s:
        print(f"  final position error {s['final_position_error_m'] * 1e3:.1f} mm, "
              f"max tilt {s.get('max_tilt_deg', float('nan')):.1f} deg, thrust clips {s.get('thrust_clips', 0)}")
    if "max_lateral_velocity_m_s" in s:
        err = s.get("final_ee_error_m", s.get("final_base_error_m"))
        what = "end-effector" if "final_ee_error_m" in s else "base"
        print(f"  final {what} error {err * 1e3:.2f} mm, max sideways base velocity "
              f"{s['max_lateral_velocity_m_s']:.1e} m/s (no-slip rows hard)")
    if "turn_radius_m" in s:
        print(f"  turn radius {s['turn_radius_m']:.2f} m (closed form {s['turn_radius_closed_form_m']:.2f}), "
              f"rate {s['turn_rate_deg_s']:.3f} deg/s (closed form {s['turn_rate_closed_form_deg_s']:.3f}), "
              f"bank {s['bank_deg_steady']:.1f} deg")
    st = s.get("step_time_us", {})
    if st:
        print(f"  control step median {st['median']:.0f} us, p90 {st['p90']:.0f} us")
    print(f"  wrote {out}/playback.html, plots.png, summary.json")
    if args.json:
        print(json.dumps(s, default=float))
    return 1 if s.get("fell") else 0


def _run(args) -> int:
    from .scenario import is_ik_stack, load_scenario

    if is_ik_stack(args.stack):
        return _run_ik(args)
    sc = load_scenario(args.stack)
    robot = args.robot or sc.robot
    from .systems.runner import is_system_robot

    if is_system_robot(robot):
        return _run_system(args, sc, robot)
    msg = _check_robot_for_scenario(robot, sc.name)
    if msg:
        return _fail(msg)
    duration = args.duration if args.duration is not None else sc.duration
    if duration < 1e-3:
        return _fail(f"--duration {duration:g} s is shorter than one control step (0.001 s)")
    out = args.out if args.out is not None else Path("runs") / f"{sc.name}-{Path(robot).stem}"
    msg = _check_out(out, default=args.out is None)
    if msg:
        return _fail(msg)
    from .run import simulate

    if not args.quiet:
        print(f"wbc run {sc.name}: robot {robot}, {duration:g} s -> {out}/", flush=True)
    s = simulate(sc, robot_name=robot, duration=duration, command=args.command, out_dir=out,
                 seed=args.seed, live=args.live, progress=not args.quiet)
    ms, cs, bh, st = s["mean_speed"], s["commanded_speed"], s["base_height"], s["step_time_us"]
    print(f"  {'FELL at %.2f s' % s['duration_s'] if s['fell'] else 'ok'}: {s['duration_s']:.2f} s, "
          f"distance {s['distance_m']:.2f} m, mean speed vx {ms['vx']:.3f} (cmd {cs['vx']:.3f}) "
          f"vy {ms['vy']:.3f} (cmd {cs['vy']:.3f}) wz {ms['wz']:.3f} (cmd {cs['wz']:.3f})")
    print(f"  base height {bh['min']:.3f}..{bh['max']:.3f} m, solver failures {s['solver_failures']}, "
          f"max |tau|/limit {s['max_tau_over_limit']:.2f}, friction cone violation "
          f"{s['max_friction_cone_violation_N']:.2g} N, contact switches {s['contact_switches']}")
    m = s.get("motion")
    if m and m.get("kind") == "three_legs":
        print(f"  three legs: {m['foot']} held {m['held_s']:.1f} s at {m['clearance_min_m'] * 100:.1f}.."
              f"{m['clearance_max_m'] * 100:.1f} cm (max plant force on it {m['lifted_force_max_N']:.2g} N), "
              f"{'put back' if m['completed'] else 'NOT put back'}")
    print(f"  control step median {st['median']:.0f} us, p90 {st['p90']:.0f} us, max {st['max']:.0f} us; "
          f"simulation wall {s['wall_time_s']:.1f} s")
    print(f"  wrote {out}/playback.html, plots.png, summary.json")
    if args.json:
        print(json.dumps(s))
    return 1 if s["fell"] else 0


def main(argv: list[str] | None = None) -> int:
    ap = _Parser(prog="wbc", description="Whole-body control for legged robots and arms")
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="simulate a stack (tasks/*.toml) on a robot in MuJoCo",
                       description=RUN_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("stack", help="stack name (`wbc stacks` lists them) or a .toml path")
    r.add_argument("--robot", help="robot profile (default: the stack's; `wbc robots` lists them)")
    r.add_argument("--duration", type=_duration, help="simulated seconds (default: the stack's)")
    r.add_argument("--command", type=_command, metavar="VX,VY,WZ",
                   help="body velocity command in m/s, m/s, rad/s (default: the stack's), e.g. 0.3,0,0")
    r.add_argument("--out", type=Path, help="output folder (default runs/<stack>-<robot>/); its parent must exist")
    r.add_argument("--seed", type=int, default=0,
                   help="seed of the run's random parts (default 0): the time, direction and size of the "
                        "stack's random pushes ([[push]] random = true, e.g. trot_push); one seed gives the "
                        "same summary.json, its wall-clock fields (step_time_us, wall_time_s, realtime_factor) aside")
    r.add_argument("--live", action="store_true",
                   help="also stream the run to a live meshcat viewer (prints its URL; does not wait for a browser)")
    r.add_argument("--quiet", action="store_true", help="no progress bar (the summary is still printed)")
    r.add_argument("--json", action="store_true", help="also print the summary as one JSON line")
    sub.add_parser("robots", help="list robot profiles")
    sub.add_parser("stacks", help="list stacks")
    i = sub.add_parser("info", help="print a robot's model summary")
    i.add_argument("robot")
    try:
        args = ap.parse_args(argv)
    except _ArgError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    try:
        if args.cmd == "robots":
            from .profiles import list_profiles, load_profile

            for n in list_profiles():
                p = load_profile(n)
                print(f"{n:10s} {p.description}")
            return 0
        if args.cmd == "stacks":
            from .scenario import list_ik_stacks, list_scenarios, load_scenario

            for n in list_scenarios():
                print(f"{n:14s} {load_scenario(n).description}")
            for n in list_ik_stacks():
                from .scenario import scenario_path, tomllib

                desc = tomllib.loads(scenario_path(n).read_text()).get("description", "")
                print(f"{n:14s} [ik] {desc}")
            return 0
        if args.cmd == "info":
            from .model.loader import load_robot

            print(load_robot(args.robot).summary())
            return 0
        return _run(args)
    except KeyboardInterrupt:
        print("\nwbc: interrupted", file=sys.stderr)
        return 130
    except (WbcError, ValueError) as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"{exc.strerror or exc}: {exc.filename}" if getattr(exc, "filename", None) else str(exc))
    except Exception as exc:  # noqa: BLE001 - a bug: say so, with the traceback
        traceback.print_exc()
        return _fail(f"internal error (please report): {type(exc).__name__}: {exc}", 3)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
