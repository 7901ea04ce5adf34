"""Figures of the paper in our terms: joint angles (Fig 7, 9, 10), distance between the arms (Fig 11),
joint velocities and torques (Fig 14). Headless (Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def trace(sim) -> dict:
    """Time series of one finished run, split per arm."""
    logs = sim.logs()
    plant = sim.station.plant
    nq = plant.num_positions()
    x = logs["state"].data()
    tau = logs["torque"].data()
    out = {"t": logs["state"].sample_times(), "distance": logs["min_distance"].data()[0],
           "safety_distance": sim.scenario.safety_distance, "method": sim.scenario.method}
    for arm in sim.station.arms:
        out[f"q_{arm.name}"] = x[arm.q_indices]
        out[f"v_{arm.name}"] = x[nq + arm.v_indices]
        # Net actuation is in actuator order: each joint's own actuator, in the arm's joint order.
        by_v = {plant.get_joint_actuator(a).joint().velocity_start(): int(a) for a in plant.GetJointActuatorIndices()}
        out[f"tau_{arm.name}"] = tau[[by_v[int(i)] for i in arm.v_indices]]
    return out


def _per_arm(tr, key, ylabel, title, path):
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for ax, side in zip(axes, ("left", "right")):
        for j, row in enumerate(tr[f"{key}_{side}"]):
            ax.plot(tr["t"], row, label=f"joint {j + 1}")
        ax.set_title(f"{side} arm")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(ylabel)
    axes[1].legend(fontsize=8, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_joint_angles(tr, path, figure=""):
    return _per_arm(tr, "q", "joint angle [rad]", f"{tr['method']}: joint angles {figure}".strip(), path)


def plot_velocity_torque(tr, path):
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for col, side in enumerate(("left", "right")):
        for key, row_ax, label in (("v", axes[0, col], "joint speed [rad/s]"), ("tau", axes[1, col], "joint torque [N m]")):
            for j, row in enumerate(tr[f"{key}_{side}"]):
                row_ax.plot(tr["t"], row, label=f"joint {j + 1}")
            row_ax.set_ylabel(label)
            row_ax.grid(alpha=0.3)
        axes[0, col].set_title(f"{side} arm")
        axes[1, col].set_xlabel("time [s]")
    axes[0, 1].legend(fontsize=8, ncol=2)
    fig.suptitle(f"{tr['method']}: joint speeds and torques (cf. Figure 14)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_distance(traces, path, title="distance between the arms (cf. Figure 11)"):
    fig, ax = plt.subplots(figsize=(9.5, 4))
    for tr in traces:
        ax.plot(tr["t"], tr["distance"], label=tr["method"])
    ax.axhline(traces[0]["safety_distance"], color="k", ls="--", lw=1, label="safety distance d")
    ax.axhline(0.0, color="r", ls=":", lw=1, label="contact")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("min signed distance [m]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))  # outside: never over a trace
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_single(sim, out_dir) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tr = trace(sim)
    m = tr["method"]
    return [plot_joint_angles(tr, out_dir / f"joint_angles_{m}.png"),
            plot_distance([tr], out_dir / f"distance_{m}.png"),
            plot_velocity_torque(tr, out_dir / f"velocity_torque_{m}.png")]


def plot_compare(traces: dict, out_dir, scenario_name: str) -> list[Path]:
    """The four figures of the comparison (Figures 9, 10, 11, 14), plus the quintic's (Figure 7)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    figs = {"vp_apf": "(cf. Figure 9)", "t_apf": "(cf. Figure 10)", "quintic": "(cf. Figure 7)",
            "vp_apf_plus": "(ours)"}
    for m, fig in figs.items():
        if m in traces:
            files.append(plot_joint_angles(traces[m], out_dir / f"{scenario_name}_joint_angles_{m}.png", fig))
    files.append(plot_distance([tr for k, tr in traces.items() if k != "hold"],
                               out_dir / f"{scenario_name}_distance.png"))
    for m in ("vp_apf", "t_apf", "vp_apf_plus"):
        if m in traces:
            files.append(plot_velocity_torque(traces[m], out_dir / f"{scenario_name}_velocity_torque_{m}.png"))
    return files
