"""Reactive dual-arm self-collision avoidance (VP-APF, Zhang et al. 2021) in one Drake simulation.

Usage:
  python run_sim.py [run] [SCENARIO] [--scenario-file PATH] [--method M] [--duration S] [--seed N]
                    [--json PATH] [--format text|json] [--plots DIR] [--meshcat] [--record PATH.html]
  python run_sim.py compare [SCENARIO] [--scenario-file PATH] [--duration S] [--seed N] [--json PATH]
                    [--plots DIR] [--record DIR]
  python run_sim.py bench [--n N] [--seed S] [--workers K] [--methods ...] [--set BLOCK.FIELD=VALUE]
                          [--families F ...] [--realtime]
                          [--grid BLOCK.FIELD=V1,V2,...] [--dask local|ADDRESS] [--duration S]
                          [--json PATH] [--plots DIR] [--resume]
  python run_sim.py perf [--repeat R] [--robot R] [--plans N] [--ompl] [--json PATH]
  python run_sim.py list

`run` (also what `python run_sim.py` alone does) simulates one built-in SCENARIO (default: paper) or,
with --scenario-file, a YAML file of your own with the same keys (see README), and prints a short
summary (--format json: its metrics as JSON, for scripts); --json writes the metrics to a file. The
run is headless unless --meshcat (serve on localhost, replay in the browser, wait for Ctrl-C) or
--record (write a self-contained HTML replay: the arms in two colours, the goals, the closest pair
coloured by clearance) is given. `compare` runs hold, quintic, t_apf, vp_apf, vp_apf_plus and
diffik_qp on the scenario, prints the paper's Table 2 in our terms, writes Figures 7, 9, 10, 11 and
14 into --plots (default out/) and, with --record DIR, one replay per method. `bench` is the
randomized safety benchmark (--grid sweeps parameters on the same tasks, --dask runs it on a Dask
cluster), `perf` the speed one, `list` names the scenarios and methods. The old
spellings `python run_sim.py SCENARIO --compare` and `--list` still work.

Exit codes: 0 success, 2 bad input, 1 a run that Drake could not finish or a file that could not be
written, 130 interrupted (each error one line on stderr naming the problem).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from diagrams.scenario import METHODS, ScenarioError, SimulationError, builtin_scenarios, load_scenario, validate


COMMANDS = ("run", "compare", "bench", "perf", "driver", "control", "list")


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as one line (a ScenarioError: exit 2), never usage and a SystemExit."""

    def error(self, message):
        raise ScenarioError(f"{message} (see {self.prog} --help)")


def _scenario_options(p, method: bool = True) -> None:
    p.add_argument("scenario", nargs="?", default="paper", help="built-in scenario name (default: paper)")
    p.add_argument("--scenario-file", type=Path, help="load a scenario YAML file instead")
    if method:
        p.add_argument("--method", help=f"one of {', '.join(METHODS)} (default: the scenario's)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument("--seed", type=int, help="random seed (default: the scenario's)")
    p.add_argument("--realtime", action="store_true",
                   help="pace the simulation by the wall clock (real-time rate 1.0) and report the control "
                        "periods that started late (missed_control_periods)")


def _parser() -> argparse.ArgumentParser:
    from diagrams.bench import BENCH_METHODS
    head, rest = __doc__.split("\n\n", 1)
    p = _Parser(prog="run_sim.py", description=head, epilog=rest, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser("run", help="one scenario with one method, a summary (the default command)",
                         description="Simulate one scenario with one method and print a summary.")
    _scenario_options(run)
    run.add_argument("--json", type=Path, help="write the metrics to this file")
    run.add_argument("--format", choices=("text", "json"), default="text",
                     help="what a run prints: a summary for people (default) or its metrics as JSON")
    run.add_argument("--plots", type=Path, help="write plots into this folder")
    run.add_argument("--meshcat", action="store_true", help="visualise in Meshcat on localhost, wait for Ctrl-C")
    run.add_argument("--record", type=Path, help="save a self-contained HTML replay of the run")
    run.add_argument("--compare", action="store_true", help=argparse.SUPPRESS)  # the old spelling of `compare`
    run.add_argument("--list", action="store_true", help=argparse.SUPPRESS)  # the old spelling of `list`

    compare = sub.add_parser("compare", help="every method on one scenario: Table 2 and the figures",
                             description="Run every method on one scenario: Table 2 and Figures 7, 9, 10, 11, 14.")
    _scenario_options(compare, method=False)
    compare.add_argument("--json", type=Path, help="write every method's metrics to this file")
    compare.add_argument("--plots", type=Path, help="write the figures into this folder (default out/)")
    compare.add_argument("--record", type=Path, metavar="DIR", help="save one HTML replay per method into DIR")

    bench = sub.add_parser("bench", help="the randomized dual-arm safety benchmark",
                           description="The randomized dual-arm safety benchmark (docs/benchmark.md).")
    bench.add_argument("--n", type=int, default=20, help="tasks per family (default 20)")
    bench.add_argument("--robot", metavar="NAME|FILE", help="a built-in robot (run_sim.py list), a robot file, or model "
                       "directives / URDF of both arms; tasks are sampled from its own workspace (default: the paper's pair)")
    bench.add_argument("--seed", type=int, default=0, help="seed of the task sampler (default 0): the same seed, the same tasks")
    bench.add_argument("--workers", type=int, help="worker processes (default: cores; 1 with --realtime)")
    bench.add_argument("--methods", nargs="+", default=list(BENCH_METHODS), choices=list(BENCH_METHODS),
                       help="the methods run on every task (default: all of them)")
    bench.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    bench.add_argument("--set", action="append", metavar="BLOCK.FIELD=VALUE", default=[],
                       help="a law parameter for every run, e.g. vp_apf_plus.plan=false, or one of the "
                            "scenario's command_filter, state_delay_s, state_prediction, e.g. "
                            "command_filter=ruckig (repeatable)")
    bench.add_argument("--json", type=Path, help="write the summary and every run's record here")
    bench.add_argument("--plots", type=Path, help="write the benchmark's box plots (and the grid's) into this folder")
    bench.add_argument("--grid", action="append", metavar="BLOCK.FIELD=V1,V2,...", default=[],
                       help="sweep a law parameter: every combination of the --grid values runs on the same tasks "
                            "(repeatable, e.g. --grid vp_apf.zeta=3,6,12 --grid vp_apf.p1=0.05,0.1)")
    bench.add_argument("--dask", metavar="ADDRESS",
                       help="run the tasks on a Dask cluster: a scheduler address (tcp://HOST:8786) or `local` "
                            "(a LocalCluster of --workers processes)")
    bench.add_argument("--realtime", action="store_true",
                       help="pace every run at real-time rate 1 (vp_apf_plus plans in its worker process) and count "
                            "the control periods that start late")
    bench.add_argument("--families", nargs="+", choices=("free", "crossing", "conflicting"),
                       default=["free", "crossing", "conflicting"], help="the task families to run (default: all)")
    bench.add_argument("--resume", action="store_true",
                       help="skip the tasks already in the tasks file (next to --json, or out/bench.tasks.jsonl)")

    perf = sub.add_parser("perf", help="the speed benchmark", description="The per-step speed benchmark.")
    perf.add_argument("--repeat", type=int, default=5, help="timed runs of each method (default 5)")
    perf.add_argument("--robot", metavar="NAME|FILE", help="time a robot's crossing task (the benchmark's crossing "
                      "task 0 of seed 0 on it) instead of the paper scenario")
    perf.add_argument("--plans", type=int, default=10, help="vp_apf_plus's first plan is timed on this many "
                      "benchmark tasks of each of crossing and conflicting, seeds 0 and 1 (default 10; 0: none)")
    perf.add_argument("--ompl", action="store_true", help="also time our RRT-Connect against OMPL's on the same "
                      "postures (needs `pip install ompl`)")
    perf.add_argument("--json", type=Path, help="write the result (every repeat, the targets) to this file")

    for role, text in (("driver", "the robot over LCM: the simulated station, publishing each arm's status and "
                                  "following the commands it receives, at real-time rate"),
                       ("control", "the law over LCM: the statuses in, the scenario's law, the commands out, at "
                                   "real-time rate; a summary and --json from the statuses received")):
        lcm = sub.add_parser(role, help=text, description=text[0].upper() + text[1:] + " (diagrams/lcm_robot.py).")
        lcm.add_argument("scenario", nargs="?", default="crossing", help="built-in scenario name (default: crossing)")
        lcm.add_argument("--scenario-file", type=Path, help="load a scenario YAML file instead")
        lcm.add_argument("--duration", type=float, help="seconds to run (default: the scenario's; Ctrl-C stops)")
        lcm.add_argument("--lcm-url", help="the LCM bus (default: the scenario's lcm.url)")
        if role == "control":
            lcm.add_argument("--method", help="t_apf, vp_apf or vp_apf_plus (default: the scenario's)")
        lcm.add_argument("--json", type=Path, help="write the metrics to this file")

    sub.add_parser("list", help="list the built-in scenarios and methods", description="List the scenarios and methods.")
    return p


def _fail(message: str, code: int = 2) -> int:
    print(f"error: {message}", file=sys.stderr)
    return code


def _scenario(args):
    sc = load_scenario(args.scenario, path=args.scenario_file)  # the file, where one is given
    if getattr(args, "method", None) is not None:  # `compare` has none
        sc.method = args.method
    if args.duration is not None:
        sc.duration = args.duration
    if args.seed is not None:
        sc.seed = args.seed
    if getattr(args, "realtime", False):
        sc.simulator_config.target_realtime_rate = 1.0
    validate(sc)
    return sc


def pid_note(m: dict) -> str | None:
    """One line for a run whose joint PIDs went unstable (`pid_unstable`), None otherwise."""
    if not m.get("pid_unstable"):
        return None
    from diagrams.station import PID_POSE_SAMPLES
    arms = [(s, t) for s, t in m["pid_unstable_from_s"].items() if t is not None]
    which = " and ".join(f"the {s} arm's from {t:.2f} s" for s, t in arms)
    bound = min(m["pid_step_bound_s"][s] for s, _ in arms)
    return (f"UNSTABLE, {which}: at the poses reached they are stable only below a {bound * 1e3:.2f} ms step "
            f"(gains checked at {PID_POSE_SAMPLES} sampled poses only), so the torques chattered at the effort limits; lower pid.bandwidth")


def summary(m: dict, json_path: Path | None = None) -> str:
    """A run's metrics for people: a few aligned lines."""
    d, dmin = m["safety_distance_m"], m["min_distance_m"]
    verdict = "COLLIDED" if m["collided"] else ("VIOLATED" if m["safety_violated"] else "kept")
    lines = [("scenario", f"{m['scenario']}, method {m['method']}"
              + (f" ({m['backend']} geometry)" if m.get("backend") else "") + f", seed {m['seed']}"),
             ("min distance", f"{dmin:.4f} m against d = {d:.3f} m: {verdict}"
              + (f" (started inside d, at {m['start_distance_m']:.4f} m)"
                 if m.get("start_distance_m") is not None and m["start_distance_m"] < d else ""))]
    for side in ("left", "right"):
        if m["reached"][side]:
            lines.append((f"{side} arm", f"reached its goal at {m['time_to_goal_s'][side]:.2f} s"))
        else:
            lines.append((f"{side} arm", f"not reached: {m['goal_error_m'][side]:.3f} m from its goal"))
    if m.get("yielded"):
        lines.append(("yielded", f"the {m['yielded']} arm gave way"))
    if m.get("qp_failure_steps"):
        lines.append(("QP failed", f"at {m['qp_failure_steps']} of {m['iterations']} updates (Drake's QP did not "
                                   "solve; it commanded zero velocity)"))
    step = m.get("controller_step_us")
    simulated = f"{m['sim_time_s']:.1f}" if m["sim_time_s"] >= 1.0 else f"{m['sim_time_s']:.3g}"  # 0.05 s, not 0.1
    lines.append(("iterations", f"{m['iterations']} ({simulated} s simulated in {m['wall_time_s']:.2f} s"
                  + (f", update {step['median']:.0f} µs median" if step else "")
                  + (" with the kernels interpreted" if m.get("kernels") == "python" else "")
                  + (f", planning {m['planning_time_s']:.2f} s" if m.get("planning_time_s") is not None else "") + ")"))
    if m.get("realtime_rate"):
        lines.append(("real time", f"{m['missed_control_periods']} control periods started late "
                                   f"(worst {m['worst_lateness_s'] * 1e3:.1f} ms) at real-time rate {m['realtime_rate']:g}"))
    broken = {k: n for k, n in (m.get("command_limit_violations") or {}).items() if n}
    command_filter = m.get("command_filter", "none")
    if command_filter != "none" or broken:
        lines.append(("commands", (", ".join(f"{n} samples past the {k} limit" for k, n in broken.items()) or
                                   "within every joint limit")
                      + (f" ({command_filter} filter)" if command_filter != "none" else "")))
    note = pid_note(m)
    if note:
        lines.append(("joint PIDs", note))
    if json_path:
        lines.append(("metrics", str(json_path)))
    width = max(len(k) for k, _ in lines)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in lines)


def _writable(path: Path | None, option: str, folder: bool = False) -> None:
    """Raise ScenarioError unless `path` (a file, or a folder with folder=True) can be written; checked
    before any simulation starts, so that a long run is not lost at its end."""
    if path is None:
        return
    if str(path) == "-":  # not stdout: it would be a file named "-" in the current folder
        raise ScenarioError(f"{option} '-': give a path (only `run --format json` prints to stdout)")
    target = path if folder else path.parent
    if not folder and path.is_dir():
        raise ScenarioError(f"{option} {str(path)!r} is a folder, not a file")
    for above in (target, *target.parents):
        if above.exists():
            if not above.is_dir():
                raise ScenarioError(f"{option} {str(path)!r}: {str(above)!r} is a file, not a folder")
            break
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ScenarioError(f"{option} {str(path)!r}: cannot create folder {str(target)!r} ({e.strerror})") from None
    try:  # a real file: os.access says yes to root on a read-only or pseudo file system (/proc)
        with tempfile.NamedTemporaryFile(dir=target, prefix=".write-check-"):
            pass
    except OSError as e:
        raise ScenarioError(f"{option} {str(path)!r}: cannot write into folder {str(target)!r} ({e.strerror})") from None


def _write_json(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(path)  # an earlier file survives a failed write


def _replay_meshcat(live: bool = False):
    """A Meshcat on localhost only: --meshcat takes the first free port of 7000–7099, a recording any free port."""
    from pydrake.geometry import Meshcat, MeshcatParams
    from diagrams.drake_log import drake_info_hidden
    with drake_info_hidden():  # Drake's "Meshcat listening ..." line: --meshcat prints the URL itself
        return Meshcat(MeshcatParams(host="localhost", port=None if live else 0))


def run_single(args) -> int:
    sc = _scenario(args)
    _writable(args.json, "--json")
    _writable(args.plots, "--plots", folder=True)
    _writable(args.record, "--record")
    from diagrams.simulation import run
    meshcat = None
    if args.meshcat or args.record:
        meshcat = _replay_meshcat(live=args.meshcat)
        if args.meshcat:
            print(f"Meshcat: {meshcat.web_url()}", flush=True)
    plots = []

    def plot(sim, metrics):
        if args.plots:
            from diagrams.plots import plot_single
            plots.extend(plot_single(sim, args.plots))
        return metrics
    metrics = run(sc, meshcat=meshcat, then=plot)
    if any(metrics["distance_fallbacks"].values()):
        counts = ", ".join(f"{n} in the {k.replace('_', ' ')}" for k, n in metrics["distance_fallbacks"].items() if n)
        print(f"note: SceneGraph's signed distance failed ({counts}: touching capsules in one plane); Section "
              "3.1's exact capsule distance stood in there", file=sys.stderr)
    if args.json:
        _write_json(args.json, metrics)
    print(json.dumps(metrics, indent=2) if args.format == "json" else summary(metrics, args.json))
    for f in plots:
        print(f"wrote {f}")
    if args.record:
        args.record.parent.mkdir(parents=True, exist_ok=True)
        args.record.write_text(meshcat.StaticHtml())
        print(f"wrote {args.record}")
    if args.meshcat:
        print(f"replay at {meshcat.web_url()} (Ctrl-C to exit)", flush=True)
        try:
            import time
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    return 0


COMPARE_METHODS = ("hold", "quintic", "t_apf", "vp_apf", "vp_apf_plus", "diffik_qp")
COLUMNS = ("method", "wall_time_s", "iterations", "min_distance_m", "final_distance_m", "goal_error_m",
           "collided", "safety_violated", "reached")


def _cell(v):
    if isinstance(v, dict):
        return "/".join(_cell(x) for x in v.values())
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4f}"
    return str(v)


def markdown_table(rows, columns=COLUMNS) -> str:
    head = "| " + " | ".join(columns) + " |\n|" + "---|" * len(columns) + "\n"
    return head + "".join("| " + " | ".join(_cell(r[c]) for c in columns) + " |\n" for r in rows)


def run_compare(args) -> int:
    """Every method on one scenario: Table 2 in our terms and Figures 7, 9, 10, 11, 14."""
    from diagrams.plots import plot_compare, trace
    from diagrams.simulation import run
    base = _scenario(args)
    _writable(args.json, "--json")
    _writable(args.plots or Path("out"), "--plots", folder=True)
    _writable(args.record, "--record", folder=True)
    replays = []
    name = base.description or "custom"
    from diagrams.progress import progress
    rows, traces = [], {}
    with progress(len(COMPARE_METHODS), "method", desc="compare") as shown:
        for method in COMPARE_METHODS:
            shown.set_postfix_str(method)
            sc = _scenario(args)
            sc.method = method
            meshcat = _replay_meshcat() if args.record else None

            def keep_trace(sim, metrics, method=method):
                traces[method] = trace(sim)
                return metrics
            rows.append(run(sc, meshcat=meshcat, then=keep_trace))
            if meshcat is not None:
                replays.append(args.record / f"{method}.html")
                replays[-1].write_text(meshcat.StaticHtml())
                del meshcat  # its server thread ends with it
            shown.update(1)
    print(f"scenario {name}: goal error and reached are left/right; distances in m, wall time in s")
    print(markdown_table(rows))
    for m, note in ((m, pid_note(m)) for m in rows):
        if note:
            print(f"note: {m['method']}: joint PIDs {note}")
    if any(m.get("kernels") == "python" for m in rows):
        print("note: the laws' kernels ran interpreted (they compile in the background on a first run): "
              "their wall times are Python's, their results the same")
    if args.json:
        _write_json(args.json, {"scenario": name, "runs": rows})
    for f in [*plot_compare(traces, args.plots or Path("out"), name), *replays]:
        print(f"wrote {f}")
    return 0


def _robot_option(ref: str | None) -> str | None:
    """--robot: a built-in robot's name or a robot file (absolute, for the workers), checked here so
    that a bad one is one line before any work starts."""
    if ref is None:
        return None
    from models.robot import RobotError, builtin_robots, is_robot_file, load_robot
    if ref in builtin_robots():
        return ref
    path = Path(ref).expanduser().absolute()
    if not path.is_file():
        raise ScenarioError(f"--robot {ref!r}: neither a built-in robot ({', '.join(builtin_robots())}) nor a file")
    if is_robot_file(ref):
        try:
            load_robot(str(path))
        except RobotError as e:
            raise ScenarioError(f"--robot: {e}") from None
    return str(path)  # a robot file, or model directives / URDF / SDFormat of both arms


def run_bench_cli(args) -> int:
    from diagrams import bench
    if args.workers is None:  # a paced run and its planner worker take a core each
        args.workers = 1 if args.realtime else (os.cpu_count() or 1)
    if args.n < 1 or args.workers < 1:
        raise ScenarioError("--n and --workers must be at least 1")
    if args.seed < 0:
        raise ScenarioError(f"--seed must be non-negative, got {args.seed}")
    twice = sorted({m for m in args.methods if args.methods.count(m) > 1})
    if twice:
        raise ScenarioError(f"--methods names {', '.join(twice)} more than once")
    from diagrams.scenario import Scenario
    validate(Scenario(duration=args.duration))  # a finite, positive --duration within the update limit
    robot = _robot_option(args.robot)
    try:
        settings = bench.parse_settings(args.set)
        grid = bench.parse_grid(args.grid, settings)
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    if args.dask is not None and not (args.dask == "local" or "://" in args.dask):
        raise ScenarioError(f"--dask {args.dask!r}: expected `local` or a scheduler address like tcp://HOST:8786")
    tasks_file = bench.tasks_file_for(args.json)
    _writable(args.json, "--json")
    _writable(args.plots, "--plots", folder=True)
    _writable(tasks_file, "the tasks file")
    try:  # a tasks file it must not touch: refused before anything is compiled
        bench.finished_tasks(tasks_file, args.resume, bench.bench_header(args.seed, args.methods, args.duration,
                                                                          settings, grid, robot, args.realtime,
                                                                          tuple(args.families)))
    except bench.ResumeError as e:
        raise ScenarioError(str(e)) from None
    from diagrams.compile_kernels import ensure_compiled
    ensure_compiled()  # once here, not in each worker; the runs' wall times hold no compile
    try:
        result = bench.run_bench(args.n, args.seed, args.workers, args.methods, args.duration, settings=settings,
                                 tasks_file=tasks_file, resume=args.resume, grid=grid, dask=args.dask, robot=robot,
                                 realtime=args.realtime, families=tuple(args.families))
    except (bench.ResumeError, bench.DaskUnavailable) as e:
        raise ScenarioError(str(e)) from None
    except KeyboardInterrupt:
        print(f"interrupted: the finished tasks are in {tasks_file}; go on with the same command and --resume",
              file=sys.stderr)
        return 130
    if result["resumed_tasks"]:
        print(f"resumed: {result['resumed_tasks']} tasks read from {tasks_file}")
    if settings:
        print("settings: " + " ".join(result["settings"]))
    if grid:
        print(f"grid: {len(result['grid']['combinations'])} combinations of " + " ".join(result["grid"]["parameters"]))
    failed = [r for r in result["tasks"] if "error" in r]
    if failed:
        r = failed[0]
        print(f"{len(failed)} runs failed (the table's errors column), first: {r['family']} {r['index']} "
              f"{r['method']}: {r['error']}", file=sys.stderr)
    print(bench.markdown(result))
    unstable = [r for r in result["tasks"] if r.get("pid_unstable")]
    if unstable:
        from diagrams.station import PID_POSE_SAMPLES
        print(f"note: the joint PIDs went unstable in {len(unstable)} of {len(result['tasks'])} runs (the torques "
              f"chattered at the effort limits; gains checked at {PID_POSE_SAMPLES} sampled poses only): "
              + ", ".join(f"{r['method']} {r['family']} {r['index']}" for r in unstable[:12])
              + (", …" if len(unstable) > 12 else ""))
    if args.json:
        _write_json(args.json, result)
        print(f"wrote {args.json}")
    if args.plots:
        for f in bench.plot(result, args.plots):
            print(f"wrote {f}")
    return 0


def run_lcm_cli(args, role: str) -> int:
    """`driver` or `control`: one side of the LCM split, paced at real-time rate 1.0 (Ctrl-C stops)."""
    sc = load_scenario(args.scenario, path=args.scenario_file)
    if role == "control" and args.method is not None:
        sc.method = args.method
    if args.duration is not None:
        sc.duration = args.duration
    if args.lcm_url is not None:
        sc.lcm.url = args.lcm_url
    validate(sc)
    if role == "control" and sc.method not in ("t_apf", "vp_apf", "vp_apf_plus"):
        raise ScenarioError(f"control runs the potential-field laws (t_apf, vp_apf, vp_apf_plus), not {sc.method}")
    _writable(args.json, "--json")
    from pydrake.lcm import DrakeLcm
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmInterfaceSystem
    from diagrams import lcm_robot
    from systems.realtime_monitor import RealtimeMonitor
    try:
        lcm = DrakeLcm(sc.lcm.url)
    except RuntimeError as e:
        raise ScenarioError(f"lcm.url {sc.lcm.url!r}: {str(e).strip().splitlines()[-1]}") from None
    builder = DiagramBuilder()
    builder.AddSystem(LcmInterfaceSystem(lcm))
    part = lcm_robot.build_driver(builder, sc, lcm) if role == "driver" else lcm_robot.build_control(builder, sc, lcm)
    monitor = builder.AddNamedSystem("realtime_monitor", RealtimeMonitor(sc.control_period))
    simulator = Simulator(builder.Build())
    arms = [a.name for a in part.arms]
    heard = sc.lcm.command_channel if role == "driver" else sc.lcm.status_channel
    meter = lcm_robot.MessageMeter(lcm, {a: lcm_robot.channel(heard, a) for a in arms})
    if role == "driver":
        part.plant.SetPositions(part.plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), part.q0)
    else:
        meter.watch_publishes(simulator, part.statuses, sc.control_period)
    stopped, paced_on = False, None
    from diagrams.realtime import control_cpu, first_cpu, paced_loop
    try:
        # Each side on a CPU of its own at a real-time priority where granted (`diagrams.realtime`).
        with paced_loop(first_cpu() if role == "driver" else control_cpu()) as paced_on:
            simulator.Initialize()
            if role == "driver":
                lcm_robot.advance_paced(simulator, lcm, sc.duration, sc.lcm.status_period)
            else:  # each step as its statuses arrive, run on past the command's publish
                lcm_robot.advance_paced(simulator, lcm, sc.duration, sc.lcm.status_period,
                                        after=lcm_robot.PUBLISH_DELAY, fresh=meter.take_fresh)
    except KeyboardInterrupt:
        stopped = True
    if hasattr(part, "law") and hasattr(part.law, "close_worker"):
        part.law.close_worker()  # vp_apf_plus's planner process
    root = simulator.get_context()
    lateness = monitor.summary(root)
    lost = meter.lost(sc.control_period if role == "driver" else sc.lcm.status_period)
    if role == "driver":
        m = {"role": "driver", "sim_time_s": round(root.get_time(), 6), "stopped": stopped,
             "commands": {a: {"received": len(meter.arrivals[a]), "lost": lost[a],
                              **part.command_input.counts(root)[a]} for a in arms}, **lateness,
             "paced_on": paced_on}
        print(f"driver: {root.get_time():.2f} s at real-time rate 1, {lateness['missed_control_periods']} control "
              f"periods late (worst {lateness['worst_lateness_s'] * 1e3:.1f} ms); commands "
              + ", ".join(f"{a}: {c['received']} received, {c['lost']} lost, {c['refused']} refused"
                          for a, c in m["commands"].items()) + (", stopped by Ctrl-C" if stopped else ""))
        if args.json:
            _write_json(args.json, m)
        return 130 if stopped else 0
    m = {**lcm_robot.control_metrics(part, root, sc), **lateness, "stopped": stopped,
         "latency_ms": meter.latency_ms(), "statuses_lost": lost, "paced_on": paced_on}
    d = m["min_distance_m"]
    print(f"control: {sc.method} on {sc.description or 'custom'} over LCM, {m['sim_time_s']:.2f} s"
          + (", stopped by Ctrl-C" if stopped else ""))
    print(f"min distance  " + (f"{d:.4f} m against d = {sc.safety_distance:.3f} m: {'kept' if d >= sc.safety_distance else 'VIOLATED'}"
                               if d is not None else "no status received"))
    for name in ("left", "right"):
        if m["reached"][name]:
            print(f"{name + ' arm':14s}reached its goal at {m['time_to_goal_s'][name]:.2f} s")
        else:
            print(f"{name + ' arm':14s}not reached: {m['goal_error_m'][name]:.3f} m from its goal")
    print(f"statuses      " + ", ".join(f"{n}: {c['received']} received, {c['stale']} stale, {c['refused']} refused"
                                       for n, c in m["statuses"].items())
          + f", {sum(lost.values())} lost; held {m['held_s']:.2f} s; {m['missed_control_periods']} control periods late")
    lat = m["latency_ms"]
    if lat:
        print(f"latency       status to command {lat['median']:.2f} ms median, {lat['p99']:.2f} ms p99, "
              f"{lat['max']:.2f} ms max")
    if args.json:
        _write_json(args.json, m)
    return 130 if stopped else 0


def run_perf_cli(args) -> int:
    if args.repeat < 1:
        raise ScenarioError("--repeat must be at least 1")
    if args.plans < 0:
        raise ScenarioError("--plans must be 0 or more")
    if args.ompl:
        try:
            import ompl  # noqa: F401
        except ImportError:
            raise ScenarioError("--ompl needs the ompl package: pip install ompl") from None
    _writable(args.json, "--json")
    from diagrams.compile_kernels import ensure_compiled
    ensure_compiled()  # perf times machine code, never the interpreted kernels
    from diagrams import perf
    result = perf.run_perf(args.repeat, robot=_robot_option(args.robot), plans=args.plans, ompl=args.ompl)
    print(f"machine: {result['machine']}")
    print(perf.markdown(result))
    if args.json:
        _write_json(args.json, result)
        print(f"wrote {args.json}")
    return 0


# One line on each method (README: What it does).
METHOD_LINES = {
    "hold": "the start state held: plant, PIDs and gravity alone (a run's cost floor)",
    "quintic": "the paper's collision-blind baseline: a quintic joint trajectory to an IK goal (Figures 6-7)",
    "t_apf": "the traditional APF (Eq 9-14), forces through the Jacobian transpose",
    "vp_apf": "the paper's VP-APF (Eq 15-23, Algorithms 1-2): speeds through the damped pseudo-inverse",
    "vp_apf_plus": "ours: VP-APF with a goal posture, a planned path, null-space repulsion, a watchdog, a damper",
    "diffik_qp": "Drake's DifferentialInverseKinematicsSystem with collision constraints (the QP peer)",
}


def print_list() -> None:
    """The built-in scenarios (each with the first line of its file's comment) and the methods."""
    from diagrams.scenario import SCENARIO_DIR
    print("scenarios (run_sim.py run NAME, or --scenario-file PATH for your own):")
    for name in builtin_scenarios():
        text = (SCENARIO_DIR / f"{name}.yaml").read_text().splitlines()
        first = next((line.lstrip("# ").strip() for line in text if line.startswith("#")), "")
        print(f"  {name:12s} {first}")
    from models.robot import builtin_robots, load_robot
    print("robots (robot: NAME in a scenario, bench --robot NAME; the default is the paper's pair):")
    for name in builtin_robots():
        print(f"  {name:12s} {load_robot(name).description}")
    print("methods (--method M):")
    for name in METHODS:
        print(f"  {name:12s} {METHOD_LINES[name]}")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or (argv[0] not in COMMANDS and argv[0] not in ("-h", "--help")):
        argv = ["run", *argv]  # `python run_sim.py [SCENARIO] ...` is `run`
    try:
        args = _parser().parse_args(argv)
        command = args.command
        if command == "run" and args.list:
            command = "list"
        elif command == "run" and args.compare:
            command = "compare"
        if command == "list":
            print_list()
            return 0
        from systems.kernel_mode import wanted
        try:
            wanted()  # the kernels' mode, refused here rather than at the first import
        except ValueError as e:
            raise ScenarioError(str(e)) from None
        if command == "bench":
            return run_bench_cli(args)
        if command == "perf":
            return run_perf_cli(args)
        if command in ("driver", "control"):
            return run_lcm_cli(args, command)
        if args.duration is not None and not args.duration > 0:
            raise ScenarioError(f"--duration must be positive, got {args.duration}")
        return run_compare(args) if command == "compare" else run_single(args)
    except ScenarioError as e:
        return _fail(str(e))
    except SystemExit as e:  # --help, a parse error; or a Drake assertion, which pydrake raises as SystemExit
        if isinstance(e.code, str):
            return _fail(f"Drake stopped: {e.code.strip().splitlines()[0]}", code=1)
        return e.code if isinstance(e.code, int) else 0
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except SimulationError as e:  # Drake stopped the run (diagrams.simulation.Simulation.run)
        print(f"error: {e}", file=sys.stderr)
        return 1
    except OSError as e:  # a file operation that failed after the checks (a full disk, a folder removed meanwhile)
        where = f"{e.filename}: " if e.filename else ""
        print(f"error: {where}{e.strerror or e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
