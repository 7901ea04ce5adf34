"""The speed benchmark (`python run_sim.py perf`): every method on `paper`, in one process, after a
warm-up, repeated; medians with their spread, and the ratios the project's speed targets name:

  1. VP-APF controller update: median ≤ 100 µs, p99 ≤ 500 µs (time inside the update callback);
  2. closed loop vs plant alone: wall(vp_apf) ≤ 1.5 × wall(hold);
  3. VP-APF step ≤ 0.5 × diffik_qp step;
  4. T-APF step no slower than VP-APF's.

Two VP-APF variants are timed alongside: every pair inside p1 repelling (`pair_band: .inf`) and the
numpy distance backend (`distance_backend: numpy`).

Timings are measurements of this machine and are never asserted in a test.
"""

from __future__ import annotations

import math
import os
import platform
import sys

import numpy as np

from diagrams.scenario import load_scenario

PERF_METHODS = ("hold", "vp_apf", "t_apf", "diffik_qp")
# VP-APF variants timed alongside (not targets): every pair repels, and the numpy distance backend.
VARIANTS = {"vp_apf[pair_band=.inf]": ("vp_apf", "pair_band", math.inf),
            "vp_apf[distance_backend=numpy]": ("vp_apf", "distance_backend", "numpy")}
RUNS = PERF_METHODS + tuple(VARIANTS)


def _one(name: str, run: str, duration: float | None = None) -> dict:
    from diagrams.simulation import build_simulation
    sc = load_scenario(name)
    method, field, value = VARIANTS.get(run, (run, None, None))
    sc.method = method
    if field is not None:
        setattr(sc.vp_apf, field, value)
    return build_simulation(sc).run(duration)


def _stats(xs) -> dict:
    a = np.asarray(xs, dtype=float)
    return {"median": round(float(np.median(a)), 4), "min": round(float(a.min()), 4),
            "max": round(float(a.max()), 4), "runs": [round(float(x), 4) for x in a]}


def run_perf(repeat: int = 5, scenario: str = "paper", progress: bool = True) -> dict:
    for m in RUNS:  # warm-up: imports, first-call costs, caches
        _one(scenario, m, duration=0.5)
    runs = {m: [] for m in RUNS}
    for r in range(repeat):
        for m in RUNS:  # interleaved, so that drifts of the machine hit every method alike
            runs[m].append(_one(scenario, m))
            if progress:
                sys.stderr.write(f"\rrepeat {r + 1}/{repeat} {m:32s}")
                sys.stderr.flush()
    if progress:
        sys.stderr.write("\n")
    out = {"scenario": scenario, "repeat": repeat,
           "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                       "python": platform.python_version()},
           "methods": {}}
    for m, rs in runs.items():
        out["methods"][m] = {
            "wall_time_s": _stats([r["wall_time_s"] for r in rs]),
            "step_median_us": _stats([r["controller_step_us"]["median"] for r in rs]) if rs[0]["controller_step_us"] else None,
            "step_p99_us": _stats([r["controller_step_us"]["p99"] for r in rs]) if rs[0]["controller_step_us"] else None,
        }
    M = out["methods"]
    vp, ta, dq, ho = M["vp_apf"], M["t_apf"], M["diffik_qp"], M["hold"]
    out["targets"] = {
        "vp_apf_step_median_us": {"value": vp["step_median_us"]["median"], "target": "<= 100"},
        "vp_apf_step_p99_us": {"value": vp["step_p99_us"]["median"], "target": "<= 500"},
        "wall_vp_apf_over_hold": {"value": round(vp["wall_time_s"]["median"] / ho["wall_time_s"]["median"], 3),
                                  "target": "<= 1.5"},
        "step_vp_apf_over_diffik_qp": {"value": round(vp["step_median_us"]["median"] / dq["step_median_us"]["median"], 3),
                                       "target": "<= 0.5"},
        "step_t_apf_over_vp_apf": {"value": round(ta["step_median_us"]["median"] / vp["step_median_us"]["median"], 3),
                                   "target": "<= 1.0"},
    }
    for t in out["targets"].values():
        op, bound = t["target"].split()
        t["met"] = bool(t["value"] <= float(bound))
    return out


def markdown(result: dict) -> str:
    lines = ["| method | wall time [s] median (min–max) | step median [µs] (min–max) | step p99 [µs] median |",
             "|---|---|---|---|"]
    for m, s in result["methods"].items():
        w = s["wall_time_s"]
        st, p = s["step_median_us"], s["step_p99_us"]
        lines.append(f"| {m} | {w['median']:.3f} ({w['min']:.3f}–{w['max']:.3f}) | "
                     + (f"{st['median']:.0f} ({st['min']:.0f}–{st['max']:.0f}) | {p['median']:.0f} |" if st else "– | – |"))
    lines += ["", "| target | value | bound | met |", "|---|---|---|---|"]
    for name, t in result["targets"].items():
        lines.append(f"| {name} | {t['value']} | {t['target']} | {'yes' if t['met'] else 'no'} |")
    return "\n".join(lines) + "\n"
