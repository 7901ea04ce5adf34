"""Robot files: a pair of arms described as data (YAML), from D-H tables in either convention.

    python -m models.generate ROBOT.yaml --out DIR      # URDF + directives + package.xml
    scenario: `robot: ROBOT.yaml` (or a built-in robot's name, `robot: ur5e_pair`)

A robot file holds any subset of `RobotFile`'s keys (the rest keep their defaults) and is read by the
scenario files' own parser (`diagrams.scenario.overlay`, Drake's `yaml_load_typed`). Built-in robots
live in `models/robots/NAME.yaml`; each cites the source of its table. `docs/robots.md` documents
the schema with an example.

The two D-H conventions, joint i of n (θ_i = q_i + theta_i):
  modified (Craig; the paper's Eq 1, Franka's table):  ^{i-1}T_i = RotX(α_{i-1}) TransX(a_{i-1}) RotZ(θ_i) TransZ(d_i)
  standard (Denavit–Hartenberg; UR's table):          ^{i-1}T_i = RotZ(θ_i) TransZ(d_i) TransX(a_i) RotX(α_i)
A row is [a, alpha, d] or [a, alpha, d, theta] in both, as the robot's own table prints it: in the
modified convention a and alpha of row i are a_{i-1}, α_{i-1}. A standard table becomes a modified
one by regrouping the product (`to_modified`): row i's (a_i, α_i) move to row i+1 and the last row's
to the tool, so every arm is generated and simulated one way.
"""


import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from models.dh import ArmSpec, DHRow, DualArmSpec, LinkInertia

ROBOT_DIR = Path(__file__).resolve().parent / "robots"
CONVENTIONS = ("modified", "standard")


class RobotError(ValueError):
    """A robot file that cannot be used: the message names the entry, in one line."""


@dataclass
class BasePose:
    """An arm's base frame B in the robot frame R (= Drake's world).

    Args:
        translation: [m].
        rpy_deg: roll, pitch, yaw [degrees] (Drake's RollPitchYaw: R = RotZ(yaw) RotY(pitch) RotX(roll)).
    """

    translation: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class ArmTable:
    """One arm of n revolute joints.

    Args:
        convention: `modified` (Craig) or `standard` (Denavit–Hartenberg); see the module's docstring.
        dh: n rows [a, alpha, d] or [a, alpha, d, theta] ([m], [rad], [m], [rad]), joint 1 first.
        tool: the end-effector point E [m] in the last D-H frame (a standard table's frame n; a
            modified table's frame n).
        position_lower, position_upper: joint bounds [rad] (n each).
        velocity: [rad/s] (n). effort: [N m] (n).
        acceleration, jerk: [rad/s², rad/s³] (n each) where published, else empty.
        mass: link masses [kg] (n) where known, else empty (1 kg each). Each link's inertia is that
            of a solid sphere of its capsule's half length plus radius (a stated stand-in: D-H tables
            carry no inertias).
        radius: capsule radius [m] per link (n), or one for every link.
    """

    convention: str = "modified"
    dh: list[list[float]] = field(default_factory=list)
    tool: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    position_lower: list[float] = field(default_factory=list)
    position_upper: list[float] = field(default_factory=list)
    velocity: list[float] = field(default_factory=list)
    effort: list[float] = field(default_factory=list)
    acceleration: list[float] = field(default_factory=list)
    jerk: list[float] = field(default_factory=list)
    mass: list[float] = field(default_factory=list)
    radius: list[float] = field(default_factory=list)


@dataclass
class Torso:
    """A box the arms are mounted on (visual only: the laws treat each arm as the other's obstacle).

    Args:
        size: [m] (x, y, z). center: the box's centre [m] in R. mass: [kg].
    """

    size: list[float] = field(default_factory=lambda: [0.2, 0.36, 0.6])
    center: list[float] = field(default_factory=lambda: [0.0, 0.0, -0.35])
    mass: float = 20.0


@dataclass
class RobotFile:
    """A pair of arms.

    Args:
        description: one line, shown by `run_sim.py list`.
        source: where the tables, limits and masses come from (a citation).
        arm: both arms' table, or the left one's where `right_arm` is given.
        right_arm: the right arm's own table, if it differs.
        left_base, right_base: each arm's base pose in R (a mirrored or angled mounting).
        torso: the box the arms stand on, or none.
        workspace_lower, workspace_upper: the benchmark's end-effector box [m] in R (3 each); empty:
            derived from the arms' reachable points (`diagrams.bench`).
    """

    description: str = ""
    source: str = ""
    arm: ArmTable = field(default_factory=ArmTable)
    right_arm: Optional[ArmTable] = None
    left_base: BasePose = field(default_factory=BasePose)
    right_base: BasePose = field(default_factory=BasePose)
    torso: Optional[Torso] = None
    workspace_lower: list[float] = field(default_factory=list)
    workspace_upper: list[float] = field(default_factory=list)


def builtin_robots() -> list[str]:
    return sorted(p.stem for p in ROBOT_DIR.glob("*.yaml"))


def is_robot_file(ref: str) -> bool:
    """Whether a scenario's `robot` names a robot file (a built-in name, or a .yaml path that is not
    Drake's model directives, `.dmd.yaml`)."""
    ref = ref.strip()
    if ref in builtin_robots():
        return True
    return "://" not in ref and ref.endswith((".yaml", ".yml")) and not ref.endswith((".dmd.yaml", ".dmd.yml"))


def robot_path(ref: str) -> Path:
    return ROBOT_DIR / f"{ref}.yaml" if ref in builtin_robots() else Path(ref).expanduser()


def load_robot(ref: str) -> RobotFile:
    """Read and check a robot file (a path, or a built-in robot's name); raises RobotError."""
    from diagrams.scenario import overlay
    path = robot_path(ref)
    if not path.is_file():
        raise RobotError(f"robot file {str(path)!r} does not exist (built-in robots: {', '.join(builtin_robots())})")
    try:
        text = path.read_text(encoding="utf-8")
        robot = overlay(RobotFile(), text)
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise RobotError(f"bad robot file {path.name}: {str(e).splitlines()[0]}") from None
    try:
        validate(robot)
    except RobotError as e:
        raise RobotError(f"bad robot file {path.name}: {e}") from None
    return robot


def _check_finite(name: str, xs, n: int | None, positive: bool = False, allow_empty: bool = False) -> None:
    if allow_empty and not xs:
        return
    if n is not None and len(xs) != n:
        raise RobotError(f"{name} needs {n} numbers (one per joint), got {len(xs)}")
    for i, x in enumerate(xs):
        if not math.isfinite(x) or (positive and not x > 0):
            raise RobotError(f"{name}[{i}] must be a {'positive ' if positive else ''}finite number, got {x:g}")


def validate_arm(arm: ArmTable, prefix: str) -> None:
    if arm.convention not in CONVENTIONS:
        raise RobotError(f"{prefix}.convention {arm.convention!r} is not one of {', '.join(CONVENTIONS)}")
    n = len(arm.dh)
    if n < 3:
        raise RobotError(f"{prefix}.dh has {n} rows; an arm needs at least 3 revolute joints")
    for i, row in enumerate(arm.dh):
        if len(row) not in (3, 4):
            raise RobotError(f"{prefix}.dh[{i}] has {len(row)} numbers; a row is [a, alpha, d] or [a, alpha, d, theta]")
        _check_finite(f"{prefix}.dh[{i}]", row, None)
    _check_finite(f"{prefix}.tool", arm.tool, 3)
    _check_finite(f"{prefix}.position_lower", arm.position_lower, n)
    _check_finite(f"{prefix}.position_upper", arm.position_upper, n)
    for i, (lo, hi) in enumerate(zip(arm.position_lower, arm.position_upper)):
        if not lo < hi:
            raise RobotError(f"{prefix}.position_lower[{i}] {lo:g} is not below position_upper[{i}] {hi:g}")
    for name in ("velocity", "effort"):
        _check_finite(f"{prefix}.{name}", getattr(arm, name), n, positive=True)
    for name in ("acceleration", "jerk", "mass"):
        _check_finite(f"{prefix}.{name}", getattr(arm, name), n, positive=True, allow_empty=True)
    if len(arm.radius) not in (1, n):
        raise RobotError(f"{prefix}.radius needs one radius per link ({n}) or one for all, got {len(arm.radius)}")
    _check_finite(f"{prefix}.radius", arm.radius, None, positive=True)


def validate(robot: RobotFile) -> None:
    validate_arm(robot.arm, "arm")
    if robot.right_arm is not None:
        validate_arm(robot.right_arm, "right_arm")
    for side in ("left_base", "right_base"):
        base = getattr(robot, side)
        _check_finite(f"{side}.translation", base.translation, 3)
        _check_finite(f"{side}.rpy_deg", base.rpy_deg, 3)
    if robot.torso is not None:
        _check_finite("torso.size", robot.torso.size, 3, positive=True)
        _check_finite("torso.center", robot.torso.center, 3)
        _check_finite("torso.mass", [robot.torso.mass], None, positive=True)
    if bool(robot.workspace_lower) != bool(robot.workspace_upper):
        raise RobotError("workspace_lower and workspace_upper are given together or not at all")
    if robot.workspace_lower:
        _check_finite("workspace_lower", robot.workspace_lower, 3)
        _check_finite("workspace_upper", robot.workspace_upper, 3)
        if not all(lo < hi for lo, hi in zip(robot.workspace_lower, robot.workspace_upper)):
            raise RobotError("workspace_lower must be below workspace_upper in x, y and z")


def to_modified(arm: ArmTable) -> tuple[list[DHRow], np.ndarray, float]:
    """The arm's modified rows, its tool point E in modified frame n and the tool frame's twist about
    x_n. A standard table's product RotZ(θ1)TransZ(d1) · Π_{i≥2}[TransX(a_{i-1})RotX(α_{i-1})RotZ(θi)TransZ(di)]
    · TransX(a_n)RotX(α_n) is the modified table with row i = (α_{i-1}, a_{i-1}, d_i, θ_i) and the tool
    behind TransX(a_n)RotX(α_n)."""
    rows = [(r[0], r[1], r[2], r[3] if len(r) == 4 else 0.0) for r in arm.dh]
    tool = np.asarray(arm.tool, dtype=float)
    if arm.convention == "modified":
        return [DHRow(alpha=al, a=a, d=d, theta=th) for a, al, d, th in rows], tool, 0.0
    out = [DHRow(alpha=0.0, a=0.0, d=rows[0][2], theta=rows[0][3])]
    out += [DHRow(alpha=rows[i - 1][1], a=rows[i - 1][0], d=rows[i][2], theta=rows[i][3]) for i in range(1, len(rows))]
    a_n, alpha_n = rows[-1][0], rows[-1][1]
    c, s = math.cos(alpha_n), math.sin(alpha_n)
    return out, np.array([a_n + tool[0], c * tool[1] - s * tool[2], s * tool[1] + c * tool[2]]), alpha_n


def arm_spec(arm: ArmTable) -> ArmSpec:
    """The generator's ArmSpec of one arm table (validated)."""
    dh, tool, tool_alpha = to_modified(arm)
    n = len(dh)
    radii = list(arm.radius) * n if len(arm.radius) == 1 else list(arm.radius)
    spec = ArmSpec(dh=dh, tool=tool.tolist(), tool_alpha=tool_alpha, capsule_radius=radii[0], capsule_radii=radii,
                   velocity_limits=list(arm.velocity), effort_limits=list(arm.effort),
                   position_lower=list(arm.position_lower), position_upper=list(arm.position_upper),
                   acceleration_limits=list(arm.acceleration) or None, jerk_limits=list(arm.jerk) or None)
    from models.dh import link_segment
    for i in range(1, n + 1):
        s0, s1 = link_segment(spec, i)
        mass = arm.mass[i - 1] if arm.mass else 1.0
        rho = 0.5 * float(np.linalg.norm(s1 - s0)) + radii[i - 1]
        spec.links.append(LinkInertia(mass, None, [0.4 * mass * rho * rho] * 3))
    return spec


def _pose(base: BasePose) -> np.ndarray:
    from pydrake.math import RigidTransform, RollPitchYaw
    X = RigidTransform(RollPitchYaw(np.radians(base.rpy_deg)), np.asarray(base.translation, dtype=float))
    return X.GetAsMatrix4()


def dual_arm_spec(robot: RobotFile) -> DualArmSpec:
    """The generator's DualArmSpec of a robot file."""
    spec = DualArmSpec(arm=arm_spec(robot.arm),
                       right_arm=None if robot.right_arm is None else arm_spec(robot.right_arm),
                       bases={"left": _pose(robot.left_base), "right": _pose(robot.right_base)},
                       torso=robot.torso is not None)
    if robot.torso is not None:
        t = robot.torso
        x, y, z = t.size
        spec.torso_size, spec.torso_center, spec.torso_mass = list(t.size), list(t.center), t.mass
        spec.torso_inertia = [t.mass * (y * y + z * z) / 12, t.mass * (x * x + z * z) / 12,
                              t.mass * (x * x + y * y) / 12]  # a solid box
    return spec


def package_name(ref: str) -> str:
    """The package name of a robot file's generated files: its file name's stem, made a ROS name."""
    import re
    stem = robot_path(ref).name.split(".")[0].lower()
    name = re.sub(r"[^a-z0-9_]", "_", stem)
    return name if re.match(r"[a-z]", name) else f"robot_{name}"
