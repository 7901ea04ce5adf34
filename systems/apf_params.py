"""Parameters of the two potential-field laws, with the paper's symbols, units and equations.

Both laws measure the clearance from the safety distance d, as Algorithm 2 does (`norm(dj) - d`):
ρ = (signed distance between the arms' surfaces) − d. Both are set from the scenario YAML
(`vp_apf:` and `t_apf:` sections).
"""


import math
from dataclasses import dataclass, fields


# The parameters where .inf has a meaning (their docstrings): every other one must be finite (an
# infinite gain makes the first command NaN).
MAY_BE_INFINITE = ("goal_factor_cap", "pair_band")


def _check(obj, prefix: str, nonneg: tuple[str, ...], positive: tuple[str, ...]) -> None:
    for f in fields(obj):
        x = getattr(obj, f.name)
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            continue
        if math.isnan(x) or x == -math.inf or (x == math.inf and f.name not in MAY_BE_INFINITE):
            raise ValueError(f"{prefix}.{f.name} is not finite: {x}"
                             + (f" (only {' and '.join(MAY_BE_INFINITE)} may be .inf)" if x == math.inf else ""))
        if f.name in positive and not x > 0:
            raise ValueError(f"{prefix}.{f.name} must be positive, got {x}")
        if f.name in nonneg and x < 0:
            raise ValueError(f"{prefix}.{f.name} must be non-negative, got {x}")


BACKENDS = ("auto", "compiled", "scene_graph")


def _check_backend(obj, prefix: str) -> None:
    if obj.backend not in BACKENDS:
        raise ValueError(f"{prefix}.backend must be one of {', '.join(BACKENDS)}, got {obj.backend!r}")


@dataclass
class VpApfParams:
    """VP-APF (Section 3.3, Algorithms 1–2).

    Args:
        zeta: ζ [1/s], attraction gain (Eq 9–10), the time scale of Eq 18's speed.
        p0: p_0 [m], attraction saturation distance (Eq 18; Algorithm 2 uses 0.05): v_att = ζ·e inside
            p0, ζ·p0·ê outside (e = p_goal − p_end).
        eta: η [m^(3−n)/s], repulsion speed coefficient (Eq 19–20; Algorithm 2 uses 1/600).
        n: exponent of the goal-distance factor ‖e‖^n (Eq 15–17) [-].
        p1: p_1 [m], influence distance of the repulsion, measured on the clearance ρ (Eq 19).
        goal_factor_cap: [m], the goal distance in Eq 20 is min(‖e‖, cap). Algorithm 2 uses the
            saturated attraction step lf0 = min(‖e‖, p0) there, so the default is p0's 0.05; `.inf`
            gives Eq 20 as printed (a repulsion that grows without bound with the distance to the goal).
        damping: λ [m], damping of the least-squares Jacobian inverse (Eq 21–22): J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹.
        stall_speed: [rad/s], ‖q̇‖ below which an arm away from its goal counts as stuck (Algorithm 1's
            `norm(dq) < 0.002` per iteration).
        disturbance_speed: [rad/s], size of the random joint-speed disturbance added to joints 1–3 of a
            stuck arm (Algorithm 1's `0.001*ones(3,1)` per iteration; 0.2 rad/s × 5 ms = 0.001 rad).
        clearance_floor: [m], smallest ρ used in Eq 20 (keeps the repulsion finite at or inside d).
        pair_band: [m], which left-right pairs repel: those whose distance is within pair_band of the
            closest pair's, weighted 1 at the closest and falling linearly to 0 at the band's edge
            (continuous when the closest pair switches links). .inf: every pair inside p1, weight 1
            (each link's closest point, as Figure 4 draws several; smoothest, costliest). 0: the single
            closest pair, Eq 19's p_j, literally (its switches make the command jump).
        backend: where a step's geometry comes from: `compiled` (each arm's serial chain and capsules,
            read from the plant once, Section 3.1's segment distance, in compiled code), `scene_graph`
            (SceneGraph's signed distances and the plant's Jacobians, any robot) or `auto` (the
            default: compiled where the robot allows it); the law is the same (docs/performance.md).
    """

    zeta: float = 6.0
    p0: float = 0.05
    eta: float = 1.0 / 600.0
    n: float = 2.0
    p1: float = 0.1
    goal_factor_cap: float = 0.05
    damping: float = 0.05
    stall_speed: float = 0.02
    disturbance_speed: float = 0.2
    clearance_floor: float = 0.002
    pair_band: float = 0.02
    backend: str = "auto"

    def validate(self, prefix: str = "vp_apf") -> None:
        _check_backend(self, prefix)
        _check(self, prefix, nonneg=("eta", "n", "damping", "stall_speed", "disturbance_speed", "pair_band"),
               positive=("zeta", "p0", "p1", "goal_factor_cap", "clearance_floor"))


@dataclass
class TApfParams:
    """Traditional APF (Eq 9–14), forces mapped through the Jacobian transpose (Khatib 1986).

    Args:
        zeta: ζ [1/s], attraction gain (Eq 10): F_a = ζ (p_goal − p_end), not saturated.
        eta: η [m²/s], repulsion gain (Eq 12): F_r = η (1/ρ − 1/p1) / ρ² along ∇ρ.
        p1: d_0 [m], influence distance of the repulsion, measured on the clearance ρ (Eq 11).
        transpose_gain: k [rad²/m²], q̇ = k (J_Eᵀ F_a + J_mᵀ F_r).
        clearance_floor: [m], smallest ρ used in Eq 12.
        pair_band, backend: as for VP-APF.
    """

    zeta: float = 6.0
    eta: float = 1.0 / 600.0
    p1: float = 0.1
    transpose_gain: float = 1.0
    clearance_floor: float = 0.002
    pair_band: float = 0.02
    backend: str = "auto"

    def validate(self, prefix: str = "t_apf") -> None:
        _check_backend(self, prefix)
        _check(self, prefix, nonneg=("eta", "pair_band"), positive=("zeta", "p1", "transpose_gain", "clearance_floor"))


@dataclass
class DiffIkParams:
    """The QP peer: Drake's DifferentialInverseKinematicsSystem (glue only; no law of ours).

    Args:
        p1: [m], influence distance above the safety distance d (CollisionConstraint's
            influence_distance = d + p1, the APF laws' p1).
        max_speed: [m/s], clamp on the end-effectors' desired translational speed (Vd_TG_limit); the
            default equals VP-APF's saturated attraction ζ·p0.
        k_vx: K_VX, desired velocity = K_VX (goal − current)/Δt before the clamp.
        cartesian_qp_weight: weight of the end-effector least-squares cost.
        posture_gain: joint-centering gain towards the start posture (nullspace).
        margin: [m], the constraint's distance above d (CollisionConstraint's safety_distance =
            d + margin): the QP tracks its constraint with a lag, and a user sets it above the distance
            that must hold. 0.01 is the smallest of 0, 0.005, 0.01, 0.02, 0.03 with no safety violation
            in any family of `bench --n 10 --seed 2 --methods diffik_qp --grid diffik_qp.margin=...`
            (a seed no table uses; 0 broke d on every crossing task, 0.005 on 1 of 10 conflicting ones).
    """

    p1: float = 0.1
    max_speed: float = 0.3
    k_vx: float = 1.0
    cartesian_qp_weight: float = 1.0
    posture_gain: float = 0.01
    margin: float = 0.01

    def validate(self, prefix: str = "diffik_qp") -> None:
        _check(self, prefix, nonneg=("posture_gain", "margin"), positive=("p1", "max_speed", "k_vx", "cartesian_qp_weight"))


LEADERS = ("auto", "left", "right")
PLAN_LATENCIES = ("budget", "measured", "instant")


@dataclass
class VpApfPlusParams(VpApfParams):
    """
    `vp_apf_plus`: our law on top of VP-APF (every VpApfParams field keeps its meaning). Each
    component has a switch, so that its contribution can be measured (docs/vp_apf_plus.md, ablation).

    Two defaults differ from VP-APF's: n = 3, Algorithm 2's lf0³ and lf0², and η = (1/600)/p0 =
    1/30, the same repulsion as VP-APF's where the goal distance is capped (g = p0). With n = 3 both
    repulsion terms vanish faster than the attraction ζ e as e → 0 (as g³ and g²), so a goal inside
    the influence distance is a stable equilibrium; with n = 2 v_rep2 = η a² e matches ζ e once
    a > √(ζ/η) = 60 /m, i.e. ρ < 14 mm, and the arm stops short of its goal.

    Args:
        goal_posture: pull each arm, in the null space of its end-effector task, towards a goal
            configuration that holds both goals with the arms d + plan_margin apart (Drake's
            InverseKinematics with a minimum-distance constraint), at `posture_gain`.
        plan: look ahead once at the start and again when the watchdog fires: a collision-free
            joint-space path to the goal posture (straight, arm by arm, else RRT-Connect, every edge
            checked by Drake's SceneGraphCollisionChecker at d + plan_margin), followed as a moving
            goal (the end-effector's goal and the goal posture move along the path).
        null_space: map the repulsion at points other than the end-effector's link into the null space
            of the end-effector task (Maciejewski & Klein 1985), fully only inside `critical_clearance`,
            and keep joints `limit_band` away from their limits there; off: the posture and limit
            terms and every repulsion act in full, as VP-APF's Eq 22.
        circulation: [-], tangential speed at each repelling pair as a fraction of its repulsion
            speed, in one rotation sense shared by both arms (mirror images), chosen from the
            nominal relative motion when the pair comes into range and held while it stays (Becker
            et al. 2021); 0 switches it off.
        watchdog: detect a deadlock by the progress made (an arm away from its target, and over a
            window of `watchdog_time` neither the plan's reference advanced by watchdog_speed ×
            watchdog_time nor any arm away from its target came `watchdog_progress` nearer it, or
            half its distance: speed is no progress, so an arm that creeps or cycles is caught) and
            resolve it: where the arms are closer than d + p1,
            the leader keeps its goal, the follower yields (goes to the goal posture nearest its goal
            that keeps d + plan_margin) for at most `yield_time`, then both replan to their own
            goals; elsewhere both replan at once.
        leader: auto (the arm nearer its goal), left or right: which arm keeps its goal when they
            conflict (at the start, for goals that cannot be held together) or deadlock.
        plan_margin: [m], clearance above d that the goal posture and the path keep.
        posture_gain: [1/s].
        path_speed: [m/s], the path's largest end-effector speed, path_speed_far where the arms are
            farther apart than d + p1 along the path; path_joint_speed: [rad/s], its
            largest joint speed (below the joint limits, so that tracking has room);
            path_acceleration: [rad/s²], the reference's largest joint acceleration (it starts and
            stops without a velocity step).
        track_error: [rad], the path's reference waits for the arms: it advances at
            (1 − e/track_error) of its speed, e the largest joint error of the measured posture.
        watch: the plan is watched (at the supervisory rate): a replan from where the arms are is
            asked for when the measured posture has been track_error or more from the reference
            for `off_plan_time`, or when the plan's next waypoints (`WATCH_AHEAD`), moved by the
            arms' present deviation from the reference, come closer than d where the plan kept d
            (the other arm's actual motion breaks the plan's next segment).
        critical_clearance: [m], ρ below which a null-space repulsion turns into Eq 22's full one.
        limit_band: [rad], limit_gain: [1/s], the joint-limit term (null_space).
        watchdog_speed: [rad/s], watchdog_progress: [m], watchdog_time, off_plan_time, yield_time: [s].
        ik_iterations: SNOPT's major iterations limit of each goal-posture IK solve on the SceneGraph
            path (the compiled path solves postures on its capsules, `systems.kernels.posture`; 0:
            SNOPT's own, 1000). The solves that succeed take few; the ones that fail (most of them on conflicting
            goals) ran to the limit and were most of the planning time (bench: 10 s of one
            conflicting task's 12 s start), so they are cut at 100.
        damper_rate: γ [1/s], the velocity damper: for every repelling pair the commanded q̇ may
            close the pair's distance at most at γ ρ (ḋ ≥ −γ ρ, the form of NEO, mink and pink's
            barrier), enforced last by projecting q̇; 0 switches it off.
        plan_latency: when a plan takes over, as on a robot, where the 5 ms loop cannot wait for
            the planner: `budget` (deterministic): a plan asked for at simulated time t takes over at
            the first update at or after t + plan_budget_s, and the run counts the plans whose wall
            time exceeded that budget (`plans_over_budget`); `measured`: after its own wall time,
            rounded up to control periods (not deterministic: for studies of this machine);
            `instant`: at once, the simulated clock standing still while it plans (not a robot's
            timing). Until it takes over the law goes on with the plan it has, following the goals as
            they are; before the first one, it holds the arms where they are (repulsion on).
        plan_budget_s: [s], the planner's time per plan in `budget` mode.
        replan_distance: [m], a goal that moves farther than this from the plan's goal is planned
            for again (a new posture may be needed); a nearer move is followed at once along the
            same plan (its end-effector path shifted by the move).
    """

    eta: float = 1.0 / 30.0
    n: float = 3.0
    goal_posture: bool = True
    plan: bool = True
    null_space: bool = True
    circulation: float = 0.0
    watchdog: bool = True
    leader: str = "auto"
    plan_margin: float = 0.02
    posture_gain: float = 2.0
    path_speed: float = 0.5
    path_speed_far: float = 1.0
    path_joint_speed: float = 1.8
    path_acceleration: float = 6.0
    track_error: float = 0.3
    critical_clearance: float = 0.02
    limit_band: float = 0.3
    limit_gain: float = 2.0
    watchdog_speed: float = 0.05
    watchdog_progress: float = 0.01
    watchdog_time: float = 0.5
    watch: bool = True
    off_plan_time: float = 0.5
    yield_time: float = 3.0
    damper_rate: float = 5.0
    ik_iterations: int = 100
    plan_latency: str = "budget"
    plan_budget_s: float = 0.1
    replan_distance: float = 0.05

    def validate(self, prefix: str = "vp_apf_plus") -> None:
        super().validate(prefix)
        if isinstance(self.ik_iterations, bool) or not isinstance(self.ik_iterations, int) or self.ik_iterations < 0:
            raise ValueError(f"{prefix}.ik_iterations must be a non-negative integer, got {self.ik_iterations!r}")
        if self.leader not in LEADERS:
            raise ValueError(f"{prefix}.leader must be one of {', '.join(LEADERS)}, got {self.leader!r}")
        if self.plan_latency not in PLAN_LATENCIES:
            raise ValueError(f"{prefix}.plan_latency must be one of {', '.join(PLAN_LATENCIES)}, got "
                             f"{self.plan_latency!r}")
        for name in ("goal_posture", "plan", "null_space", "watchdog", "watch"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{prefix}.{name} must be true or false, got {getattr(self, name)!r}")
        _check(self, prefix, nonneg=("circulation", "plan_margin", "posture_gain", "critical_clearance",
                                     "limit_band", "limit_gain", "watchdog_speed", "watchdog_progress", "damper_rate",
                                     "plan_budget_s", "replan_distance"),
               positive=("path_speed", "path_speed_far", "path_joint_speed", "path_acceleration", "track_error", "watchdog_time",
                         "off_plan_time", "yield_time"))
