"""Modified (Craig) Denavit–Hartenberg arms: the paper's Eq 1–2, written by hand.

A row of the table holds (α_{i-1}, a_{i-1}, d_i) for joint i, as in Table 1 of Zhang et al. (2021):

    ^{i-1}T_i = RotX(α_{i-1}) · TransX(a_{i-1}) · RotZ(θ_i) · TransZ(d_i)          (Eq 1)
    ^R T_6   = ^R T_B · ^B T_1 · ^1 T_2 ··· ^5 T_6                                  (Eq 2)

`^R T_B` places the arm's base frame B in the robot frame R (the torso). The tool ("body7" of the
paper's Algorithm 1) sits at `p_6E = (tool_length, 0, 0)` in frame 6, off joint 6's axis, so that
joint 6 moves the end-effector point E.

Everything in this module is plain numpy; `models.generate` turns the same tables into URDF and
`tests/test_kinematics.py` checks the two against Drake's MultibodyPlant.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class DHRow:
    """One row of a modified D-H table (Craig's convention, the paper's Eq 1).

    Args:
        alpha: twist α_{i-1} [rad], about the previous frame's x-axis.
        a: link length a_{i-1} [m], along the previous frame's x-axis.
        d: offset d_i [m], along joint i's z-axis.
        theta: joint offset [rad]: the row's θ_i is q_i + theta (0 in the paper's table).
    """

    alpha: float = 0.0
    a: float = 0.0
    d: float = 0.0
    theta: float = 0.0  # the joint's offset [rad]: θ_i = q_i + theta


@dataclass
class LinkInertia:
    """Mass properties of one link, in the link's own frame.

    Args:
        mass: [kg].
        com: centre of mass [m] in the link frame; None puts it at the middle of the link's segment.
        inertia: principal moments (I_xx, I_yy, I_zz) [kg m²] about the centre of mass, link axes.
    """

    mass: float = 1.0
    com: list[float] | None = None
    inertia: list[float] = field(default_factory=lambda: [0.01, 0.01, 0.01])


@dataclass
class ArmSpec:
    """A serial arm of n revolute joints (the paper's has 6): its D-H table, tool, capsules, limits and
    mass properties.

    Args:
        dh: n modified D-H rows, joint 1 first.
        tool_length: distance [m] from frame n to the end-effector point E along x_n.
        capsule_radius: radius [m] of every link's collision capsule (Section 3.1, Figure 2).
        position_limit: |q_i| bound [rad] for every joint.
        velocity_limits: [rad/s] per joint (n).
        effort_limits: [N m] per joint (n).
        links: mass properties of links 1..n (link i is the body moved by joint i).
        tool: E in frame n [m]; None puts it at (tool_length, 0, 0). tool_alpha: a twist [rad] about
            x_n of the tool frame (a standard D-H table's last α_n, `models.robot`).
        capsule_radii: one radius per link (n), None: `capsule_radius` for every link.
        position_lower, position_upper: per-joint bounds [rad] (n each), None: ±position_limit.
        acceleration_limits, jerk_limits: [rad/s², rad/s³] per joint where published (n), else None.
    """

    dh: list[DHRow] = field(default_factory=list)
    tool_length: float = 0.1
    capsule_radius: float = 0.05
    position_limit: float = 2.9
    velocity_limits: list[float] = field(default_factory=lambda: [2.0] * 6)
    effort_limits: list[float] = field(default_factory=lambda: [300.0, 300.0, 200.0, 200.0, 100.0, 100.0])
    links: list[LinkInertia] = field(default_factory=list)
    tool: list[float] | None = None
    tool_alpha: float = 0.0
    capsule_radii: list[float] | None = None
    position_lower: list[float] | None = None
    position_upper: list[float] | None = None
    acceleration_limits: list[float] | None = None
    jerk_limits: list[float] | None = None

    @property
    def tool_point(self) -> np.ndarray:
        """E in frame n [m]."""
        return np.array(self.tool if self.tool is not None else [self.tool_length, 0.0, 0.0], dtype=float)

    def radius(self, i: int) -> float:
        """Capsule radius of link i (1..n)."""
        return float(self.capsule_radius if self.capsule_radii is None else self.capsule_radii[i - 1])

    def limits(self, i: int) -> tuple[float, float]:
        """(lower, upper) position bound of joint i (1..n) [rad]."""
        lo = -self.position_limit if self.position_lower is None else self.position_lower[i - 1]
        hi = self.position_limit if self.position_upper is None else self.position_upper[i - 1]
        return float(lo), float(hi)


def paper_arm(d2: float = 0.30, d4: float = 0.30, d6: float = 0.25, tool: float = 0.10,
              capsule_radius: float = 0.05) -> ArmSpec:
    """The arm of Table 1 with our numbers for the symbols d2, d4, d6 (docs/paper_to_code.md, how we read the paper).

    Table 1's 'length of linkages' column holds d2, d4, d6 in rows 2, 4 and 6; we read them as the
    link lengths a_{i-1} of those rows, so the arm lies straight along its base x-axis at θ = 0.
    Masses and inertias follow Table 3 rows 2–6 mapped onto links 1–5 (row 1 is the torso); link 6
    (the tool flange) is not in Table 3 and is filled in. Row 6's I_xx = 0.654 breaks the triangle
    inequality of principal moments (0.654 > 0.0634 + 0.0352) and is read as 0.0654, the value of the
    identical row 4.
    """
    h = -np.pi / 2
    dh = [DHRow(0.0, 0.0, 0.0), DHRow(h, d2, 0.0), DHRow(h, 0.0, 0.0),
          DHRow(h, d4, 0.0), DHRow(h, 0.0, 0.0), DHRow(h, d6, 0.0)]
    links = [
        LinkInertia(4.18, None, [0.0463, 0.0406, 0.0303]),   # Table 3 row 2
        LinkInertia(3.29, None, [0.0392, 0.0333, 0.0247]),   # row 3
        LinkInertia(7.67, None, [0.0654, 0.0634, 0.0352]),   # row 4
        LinkInertia(3.29, None, [0.0392, 0.0333, 0.0247]),   # row 5
        LinkInertia(7.67, None, [0.0654, 0.0634, 0.0352]),   # row 6, I_xx 0.654 -> 0.0654
        LinkInertia(1.00, None, [0.004, 0.004, 0.004]),      # tool flange: not in Table 3, filled in
    ]
    return ArmSpec(dh=dh, tool_length=tool, capsule_radius=capsule_radius, links=links)


@dataclass
class DualArmSpec:
    """Two identical arms on a torso.

    Args:
        arm: the arm, used for both sides.
        shoulder_offset: lateral distance [m] of each shoulder (arm base origin) from the midline.
        torso_mass: [kg] (Table 3 row 1), torso_inertia: [kg m²] (Table 3 row 1).
    The robot frame R: origin between the shoulders, x forward, y to the left, z up. Each arm's base
    frame B has z up and x pointing away from the midline (left: +y, right: −y): the arms are
    stretched sideways at θ = 0, as Table 3's centroids (growing along y) suggest.
    """

    arm: ArmSpec = field(default_factory=paper_arm)
    shoulder_offset: float = 0.30
    torso_mass: float = 64.2
    torso_inertia: list[float] = field(default_factory=lambda: [8.52, 6.00, 3.04])
    right_arm: ArmSpec | None = None  # None: the right arm is `arm` too
    bases: dict | None = None  # side -> 4×4 X_RB; None: the paper's shoulders (below)
    torso: bool = True  # the torso body (visual only); False: the arms are welded to the world
    torso_size: list[float] | None = None  # box [m]; None: the paper torso's
    torso_center: list[float] | None = None  # the box's centre [m] in R; None: the paper torso's

    def arm_of(self, side: str) -> ArmSpec:
        return self.right_arm if side == "right" and self.right_arm is not None else self.arm

    def X_RB(self, side: str) -> np.ndarray:
        """4×4 pose of the `side` arm's base frame in the robot frame."""
        if self.bases is not None:
            return np.asarray(self.bases[side], dtype=float)
        if side == "left":
            return _pose(_rotz(np.pi / 2), [0.0, self.shoulder_offset, 0.0])
        if side == "right":
            return _pose(_rotz(-np.pi / 2), [0.0, -self.shoulder_offset, 0.0])
        raise ValueError(f"unknown arm side {side!r}")


def default_dual_arm() -> DualArmSpec:
    return DualArmSpec()


def _rotz(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotx(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _pose(R, p) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = p
    return X


def dh_transform(row: DHRow, theta: float) -> np.ndarray:
    """^{i-1}T_i of Eq 1 for one row and joint angle θ_i."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(row.alpha), np.sin(row.alpha)
    return np.array([
        [ct, -st, 0.0, row.a],
        [st * ca, ct * ca, -sa, -sa * row.d],
        [st * sa, ct * sa, ca, ca * row.d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def forward_kinematics(arm: ArmSpec, q, X_RB: np.ndarray | None = None) -> list[np.ndarray]:
    """Eq 2: poses of frames 1..n and of the tool frame E (n + 1 poses) in the robot frame.

    Args:
        arm: the arm's D-H table and tool.
        q: n joint angles [rad].
        X_RB: 4×4 base pose in the robot frame (identity if None).
    Returns:
        [X_R1, ..., X_Rn, X_RE] as 4×4 arrays.
    """
    X = np.eye(4) if X_RB is None else np.asarray(X_RB, dtype=float)
    poses = []
    for row, theta in zip(arm.dh, np.asarray(q, dtype=float)):
        X = X @ dh_transform(row, theta + row.theta)
        poses.append(X)
    poses.append(X @ _pose(_rotx(arm.tool_alpha), arm.tool_point))
    return poses


def link_segment(arm: ArmSpec, i: int) -> tuple[np.ndarray, np.ndarray]:
    """End points, in link i's own frame (i = 1..n), of the segment that link i spans.

    Link i runs from frame i's origin to frame i+1's origin (the tool point for link n). With the
    modified convention that vector does not depend on θ_{i+1}: (a_i, −sin α_i d_{i+1}, cos α_i d_{i+1}).
    """
    if i == len(arm.dh):
        return np.zeros(3), arm.tool_point
    nxt = arm.dh[i]
    return np.zeros(3), np.array([nxt.a, -np.sin(nxt.alpha) * nxt.d, np.cos(nxt.alpha) * nxt.d])
