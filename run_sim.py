"""Reactive dual-arm self-collision avoidance (VP-APF, Zhang et al. 2021) in one Drake simulation.

Usage:
  python run_sim.py [SCENARIO] [--scenario-file PATH] [--method M] [--duration S] [--seed N]
                    [--json PATH] [--format text|json] [--plots DIR] [--meshcat] [--record PATH.html]
  python run_sim.py [SCENARIO] --compare [--plots DIR] [--json PATH]
  python run_sim.py bench [--n N] [--seed S] [--workers K] [--methods ...] [--set BLOCK.FIELD=VALUE]
                          [--json PATH] [--plots DIR]
  python run_sim.py perf [--repeat R] [--json PATH]
  python run_sim.py --list

SCENARIO is a built-in scenario (default: paper); --scenario-file loads a YAML file of your own with
the same keys (see README). The run is headless unless --meshcat (serve on localhost, replay in the
browser, wait for Ctrl-C) or --record (write a self-contained HTML replay) is given. A run prints a
short summary (--format json: its metrics as JSON, for scripts) and, with --json, writes the metrics
to a file. --compare runs hold, quintic, t_apf, vp_apf,
vp_apf_plus and diffik_qp on the scenario, prints the paper's Table 2 in our terms and writes Figures 7, 9, 10, 11 and
14 into --plots (default out/). `bench` is the randomized safety benchmark, `perf` the speed one.

Exit codes: 0 success, 2 bad input, 1 a run that Drake could not finish, 130 interrupted (each error
one line on stderr naming the problem).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from diagrams.scenario import METHODS, ScenarioError, SimulationError, builtin_scenarios, load_scenario, validate


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", default="paper", help="built-in scenario name (default: paper)")
    p.add_argument("--scenario-file", type=Path, help="load a scenario YAML file instead")
    p.add_argument("--method", help=f"one of {', '.join(METHODS)} (default: the scenario's)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument("--seed", type=int, help="random seed (default: the scenario's)")
    p.add_argument("--json", type=Path, help="write the metrics to this file")
    p.add_argument("--format", choices=("text", "json"), default="text",
                   help="what a run prints: a summary for people (default) or its metrics as JSON")
    p.add_argument("--plots", type=Path, help="write plots into this folder")
    p.add_argument("--meshcat", action="store_true", help="visualise in Meshcat on localhost, wait for Ctrl-C")
    p.add_argument("--record", type=Path, help="save a self-contained HTML replay of the run")
    p.add_argument("--compare", action="store_true",
                   help="run every method on the scenario, print the Table 2 comparison, write the figures")
    p.add_argument("--list", action="store_true", help="list the built-in scenarios and methods")
    return p


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def _scenario(args):
    sc = load_scenario(path=args.scenario_file) if args.scenario_file else load_scenario(args.scenario)
    if args.method is not None:
        sc.method = args.method
    if args.duration is not None:
        sc.duration = args.duration
    if args.seed is not None:
        sc.seed = args.seed
    validate(sc)
    return sc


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
    step = m.get("controller_step_us")
    lines.append(("iterations", f"{m['iterations']} ({m['sim_time_s']:.1f} s simulated in {m['wall_time_s']:.2f} s"
                  + (f", update {step['median']:.0f} µs median" if step else "") + ")"))
    if json_path:
        lines.append(("metrics", str(json_path)))
    width = max(len(k) for k, _ in lines)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in lines)


def _writable(path: Path | None, option: str, folder: bool = False) -> None:
    """Raise ScenarioError unless `path` (a file, or a folder with folder=True) can be written; checked
    before any simulation starts, so that a long run is not lost at its end."""
    if path is None:
        return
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
    if not os.access(target, os.W_OK | os.X_OK):
        raise ScenarioError(f"{option} {str(path)!r}: folder {str(target)!r} is not writable")


def _write_json(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(path)  # an earlier file survives a failed write


def run_single(args) -> int:
    sc = _scenario(args)
    _writable(args.json, "--json")
    _writable(args.plots, "--plots", folder=True)
    _writable(args.record, "--record")
    from diagrams.simulation import build_simulation
    meshcat = None
    if args.meshcat or args.record:
        from pydrake.geometry import Meshcat, MeshcatParams
        # localhost only; --meshcat takes the first free port of 7000–7099, --record any free port.
        meshcat = Meshcat(MeshcatParams(host="localhost", port=None if args.meshcat else 0))
        if args.meshcat:
            print(f"Meshcat: {meshcat.web_url()}", flush=True)
    sim = build_simulation(sc, meshcat=meshcat)
    metrics = sim.run()
    if any(metrics["distance_fallbacks"].values()):
        counts = ", ".join(f"{n} in the {k.replace('_', ' ')}" for k, n in metrics["distance_fallbacks"].items() if n)
        print(f"note: SceneGraph's signed distance failed ({counts}: touching capsules in one plane); Section "
              "3.1's exact capsule distance stood in there", file=sys.stderr)
    if args.json:
        _write_json(args.json, metrics)
    print(json.dumps(metrics, indent=2) if args.format == "json" else summary(metrics, args.json))
    if args.plots:
        from diagrams.plots import plot_single
        for f in plot_single(sim, args.plots):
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
    from diagrams.simulation import build_simulation
    base = _scenario(args)
    _writable(args.json, "--json")
    _writable(args.plots or Path("out"), "--plots", folder=True)
    name = base.description or "custom"
    from diagrams.progress import progress
    rows, traces = [], {}
    with progress(len(COMPARE_METHODS), "method", desc="compare") as shown:
        for method in COMPARE_METHODS:
            shown.set_postfix_str(method)
            sc = _scenario(args)
            sc.method = method
            sim = build_simulation(sc)
            rows.append(sim.run())
            traces[method] = trace(sim)
            shown.update(1)
    print(f"scenario {name}: goal error and reached are left/right; distances in m, wall time in s")
    print(markdown_table(rows))
    if args.json:
        _write_json(args.json, {"scenario": name, "runs": rows})
    for f in plot_compare(traces, args.plots or Path("out"), name):
        print(f"wrote {f}")
    return 0


def _bench_parser() -> argparse.ArgumentParser:
    from diagrams.bench import BENCH_METHODS
    p = argparse.ArgumentParser(prog="run_sim.py bench", description="randomized dual-arm safety benchmark")
    p.add_argument("--n", type=int, default=20, help="tasks per family (default 20)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: cores)")
    p.add_argument("--methods", nargs="+", default=list(BENCH_METHODS), choices=list(BENCH_METHODS))
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    p.add_argument("--set", action="append", metavar="BLOCK.FIELD=VALUE", default=[],
                   help="a law parameter for every run, e.g. vp_apf_plus.plan=false (repeatable)")
    p.add_argument("--json", type=Path, help="write the summary and every run's record here")
    p.add_argument("--plots", type=Path)
    p.add_argument("--resume", action="store_true",
                   help="skip the tasks already in the tasks file (next to --json, or out/bench.tasks.jsonl)")
    return p


def run_bench_cli(argv) -> int:
    from diagrams import bench
    args = _bench_parser().parse_args(argv)
    if args.n < 1 or args.workers < 1:
        raise ScenarioError("--n and --workers must be at least 1")
    if args.seed < 0:
        raise ScenarioError(f"--seed must be non-negative, got {args.seed}")
    from diagrams.scenario import Scenario
    validate(Scenario(duration=args.duration))  # a finite, positive --duration within the update limit
    try:
        settings = bench.parse_settings(args.set)
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    tasks_file = bench.tasks_file_for(args.json)
    _writable(args.json, "--json")
    _writable(args.plots, "--plots", folder=True)
    _writable(tasks_file, "the tasks file")
    try:
        result = bench.run_bench(args.n, args.seed, args.workers, args.methods, args.duration, settings=settings,
                                 tasks_file=tasks_file, resume=args.resume)
    except bench.ResumeError as e:
        raise ScenarioError(str(e)) from None
    except KeyboardInterrupt:
        print(f"interrupted: the finished tasks are in {tasks_file}; go on with the same command and --resume",
              file=sys.stderr)
        return 130
    if result["resumed_tasks"]:
        print(f"resumed: {result['resumed_tasks']} tasks read from {tasks_file}")
    if settings:
        print("settings: " + " ".join(result["settings"]))
    failed = [r for r in result["tasks"] if "error" in r]
    if failed:
        r = failed[0]
        print(f"{len(failed)} runs failed (the table's errors column), first: {r['family']} {r['index']} "
              f"{r['method']}: {r['error']}", file=sys.stderr)
    print(bench.markdown(result))
    if args.json:
        _write_json(args.json, result)
        print(f"wrote {args.json}")
    if args.plots:
        for f in bench.plot(result, args.plots):
            print(f"wrote {f}")
    return 0


def run_perf_cli(argv) -> int:
    from diagrams import perf
    p = argparse.ArgumentParser(prog="run_sim.py perf", description=perf.__doc__.split("\n\n")[0])
    p.add_argument("--repeat", type=int, default=5, help="timed runs of each method (default 5)")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    if args.repeat < 1:
        raise ScenarioError("--repeat must be at least 1")
    _writable(args.json, "--json")
    result = perf.run_perf(args.repeat)
    print(f"machine: {result['machine']}")
    print(perf.markdown(result))
    if args.json:
        _write_json(args.json, result)
        print(f"wrote {args.json}")
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        if argv[:1] == ["bench"]:
            return run_bench_cli(argv[1:])
        if argv[:1] == ["perf"]:
            return run_perf_cli(argv[1:])
        args = _parser().parse_args(argv)
        if args.list:
            print("scenarios: " + " ".join(builtin_scenarios()))
            print("methods:   " + " ".join(METHODS))
            return 0
        if args.duration is not None and not args.duration > 0:
            raise ScenarioError(f"--duration must be positive, got {args.duration}")
        return run_compare(args) if args.compare else run_single(args)
    except ScenarioError as e:
        return _fail(str(e))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except SimulationError as e:  # Drake stopped the run (diagrams.simulation.Simulation.run)
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
