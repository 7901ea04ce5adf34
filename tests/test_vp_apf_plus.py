"""vp_apf_plus at the systems level, one test per component: circulation senses, null-space repulsion,
the watchdog and yield, the switches, conflicting goals, determinism."""

import unittest

import pytest
import numpy as np

from diagrams.scenario import load_scenario
from diagrams.simulation import build_simulation
from systems.apf_common import TELEMETRY, law_state
from systems.kernels.linalg import null_space_projector
from systems.kernels.vp_apf_plus import (SPEED, circulation_axis, corner_speeds, joint_velocity,
                                         joint_velocity_within_limits, path_reference, velocity_damper)
from tests.reference import damped_pinv_apply
from systems.vp_apf_plus import (ARRIVAL, CLOSE, MEMORY, OFF_PLAN, PLANNING_TIME, REPLANS, S, TAKEN, WINDOW_E0,
                                 WINDOW_S0, WINDOW_T0, YIELDED, YIELDING)

T = {name: i for i, name in enumerate(TELEMETRY)}


def crossing(duration=10.0, **params):
    sc = load_scenario("crossing")
    sc.method, sc.duration = "vp_apf_plus", duration
    for k, v in params.items():
        setattr(sc.vp_apf_plus, k, v)
    return sc


def update(sim, q):
    """One discrete update of the law at plant positions q, applied to its context; returns the
    law's context."""
    root = sim.simulator.get_mutable_context()
    plant = sim.station.plant
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root), q)
    law = sim.controller
    ctx = law.GetMyMutableContextFromRoot(root)
    values = law.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx.SetDiscreteState(values)
    return ctx


class TestCirculation(unittest.TestCase):
    def test_senses_are_mirror_images_and_held_while_in_range(self):
        sc = crossing(circulation=0.5, plan=False, goal_posture=False, plan_latency="instant")  # no wait at the start
        sc.safety_distance = 0.2  # the start pose is then inside d + p1: pairs repel at once
        sim = build_simulation(sc)
        sim.simulator.Initialize()
        law = sim.controller
        q = sim.station.q0.copy()
        rng = np.random.default_rng(3)
        axes_seen = None
        for k in range(5):
            ctx = update(sim, q + 0.004 * k * rng.normal(size=q.shape))
            tel = law_state(law, ctx)["telemetry"]
            self.assertGreater(tel[T["num_pairs"]], 0)
            v_l = tel[[T[f"v_rep_left_{c}"] for c in "xyz"]]
            v_r = tel[[T[f"v_rep_right_{c}"] for c in "xyz"]]
            p_l = tel[[T[f"p_left_m_{c}"] for c in "xyz"]]
            p_r = tel[[T[f"p_right_m_{c}"] for c in "xyz"]]
            n = (p_l - p_r) / np.linalg.norm(p_l - p_r)
            t_l, t_r = v_l - (v_l @ n) * n, v_r - (v_r @ n) * n
            self.assertGreater(np.linalg.norm(t_l), 1e-6)
            # Mirror images: the two tangential speeds point in opposite directions.
            cos = t_l @ t_r / (np.linalg.norm(t_l) * np.linalg.norm(t_r))
            self.assertAlmostEqual(cos, -1.0, delta=1e-9)
            axes = law_state(law, ctx)["plan_status"][MEMORY:].copy()
            self.assertTrue(axes.any())
            if axes_seen is not None:
                kept = (axes_seen != 0) & (axes != 0)
                np.testing.assert_allclose(axes[kept], axes_seen[kept], atol=1e-12)  # no flip
                self.assertTrue(kept.any())
            axes_seen = axes

    def test_axis_is_perpendicular_to_the_normal(self):
        n = np.array([0.0, 1.0, 0.0])
        a = circulation_axis(n, np.array([0.3, 0.2, 0.0]))
        self.assertAlmostEqual(a @ n, 0.0, delta=1e-12)
        self.assertAlmostEqual(np.linalg.norm(a), 1.0, delta=1e-12)
        # Head-on (relative motion along n̂): still a valid axis.
        a = circulation_axis(n, np.array([0.0, -0.5, 0.0]))
        self.assertAlmostEqual(a @ n, 0.0, delta=1e-12)


class TestPathReference(unittest.TestCase):
    A, DT = 6.0, 0.005  # the default path_acceleration [rad/s²] and control period [s]

    def follow(self, corners):
        """The reference's q̇_ff along a densified path through `corners` at 1 rad/s, tracked
        perfectly (gate 1), until it ends; returns (q̇_ff per period, the last q_ref)."""
        W = [np.asarray(corners[0], float)]
        for a, b in zip(corners[:-1], corners[1:]):
            a, b = np.asarray(a, float), np.asarray(b, float)
            n = int(np.ceil(np.abs(b - a).max() / 0.05))
            W += [a + (b - a) * (i / n) for i in range(1, n + 1)]
        W = np.array(W)
        K = len(W)
        T = np.abs(np.diff(W, axis=0)).max(axis=1) / 1.0
        V = corner_speeds(W, self.A, self.DT)
        E, targets, shift = np.zeros((K, 2, 3)), np.zeros((2, 3)), np.zeros((2, 3))
        mem = np.zeros(MEMORY)
        out, q_ref = [], W[0]
        for _ in range(4000):
            mem_old = mem.copy()
            q_ref, _, qd_ff, on_path = path_reference(W, E, T, V, targets, shift, q_ref, mem_old, mem, 0.1,
                                                      self.A, self.DT)
            out.append(qd_ff)
            if not on_path:
                break
        return np.array(out), q_ref, W

    def test_a_corner_is_turned_within_a_few_periods_of_acceleration(self):
        # A corner taken at the path's speed steps q̇ by up to 2 rad/s in one period (a Panda's
        # computed torque saturated on such a step and lost the arm); the reference slows down for
        # it: no joint's q̇_ff changes by more than 3 a·dt at a corner (the turn at the corner's
        # speed, the speed's change, the waypoint passed within a period: 2.8 a·dt measured) from
        # one period to the next, and by no more than a·dt on the straights and at the stop.
        qd, q_end, W = self.follow([(0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (0.5, 0.5, 0.2), (0.0, 0.6, 0.2)])
        steps = np.abs(np.diff(qd, axis=0)).max(axis=1)
        self.assertLessEqual(steps.max(), 3 * self.A * self.DT)
        straight = np.abs(np.diff(np.sign(qd), axis=0)).max(axis=1) == 0  # no joint starts or turns
        self.assertLessEqual(steps[straight].max(), self.A * self.DT * (1 + 1e-6))
        self.assertGreater(np.abs(qd).max(), 0.9)  # at speed between the corners
        np.testing.assert_allclose(q_end, W[-1], atol=1e-12)  # it ends at the path's end, stopped
        np.testing.assert_array_equal(qd[-1], 0.0)

    def test_a_straight_path_stops_at_its_end_only(self):
        # Along one straight edge every waypoint's speed is the braking speed to the end:
        # (v − 0)(v + a·dt) = 2 a D, D the largest joint distance left.
        W = np.linspace([0.0, 0.0], [1.0, 0.4], 21)
        D = np.abs(W - W[-1]).max(axis=1)
        h = self.A * self.DT / 2
        np.testing.assert_allclose(corner_speeds(W, self.A, self.DT), np.sqrt(h * h + 2 * self.A * D) - h,
                                   rtol=1e-9, atol=1e-12)


class TestPlanWatch(unittest.TestCase):
    """The plan is watched: its progress follows the measured posture, the watchdog measures progress
    (not speed), and a plan that the arms left, or that the other arm's actual motion breaks, is
    replanned from where the arms are."""

    def test_progress_follows_the_measured_posture(self):
        # The gate reads the measured posture: the reference advances with the arms on it, stops
        # when they are track_error or more off it (counting OFF_PLAN), whatever was commanded.
        W = np.linspace([0.0, 0.0], [1.0, 0.4], 21)
        K = len(W)
        E, T, V = np.zeros((K, 2, 3)), np.full(K - 1, 0.05), corner_speeds(W, 6.0, 0.005)
        z = np.zeros((2, 3))
        for q, advances in ((W[0], True), (W[0] + [0.35, 0.0], False)):
            mem = np.zeros(MEMORY)
            mem[S] = 0.0
            for _ in range(10):
                old = mem.copy()
                path_reference(W, E, T, V, z, z, q, old, mem, 0.3, 6.0, 0.005)
            self.assertEqual(mem[S] > 0.0, advances)
            self.assertAlmostEqual(mem[OFF_PLAN], 0.0 if advances else 10 * 0.005, places=12)
        # In the law: the arms measured 0.35 rad off the reference (the command on it) stop it.
        sim = build_simulation(crossing(duration=1.0))
        sim.simulator.AdvanceTo(0.3)  # on the first plan's path
        law = sim.controller
        root = sim.simulator.get_mutable_context()
        plant_ctx = sim.station.plant.GetMyContextFromRoot(root)
        q = sim.station.plant.GetPositions(plant_ctx).copy()
        before = law_state(law, law.GetMyContextFromRoot(root))["plan_status"]
        self.assertLess(before[S], len(law.plan(law.GetMyContextFromRoot(root)).W) - 1)
        for offset, advances in ((0.0, True), (0.35, False)):
            q_off = q.copy()
            q_off[0] += offset
            after = law_state(law, update(sim, q_off))["plan_status"]
            self.assertEqual(after[S] > before[S], advances)
            before = after

    @staticmethod
    def law_and_plan():
        sim = build_simulation(crossing(duration=0.2))
        law = sim.controller
        q0 = sim.station.q0
        q1 = q0.copy()
        q1[0] += 0.5  # a straight plan: the left arm's first joint, 0.5 rad
        targets = law._ee_positions(q1)
        return sim, law, law._timed(np.array([q0, q1]), targets, targets, -1, False, "straight")

    def test_the_watchdog_counts_progress_not_speed(self):
        sim, law, plan = self.law_and_plan()
        P = law._P
        mem = np.zeros(MEMORY)
        e0 = np.array([0.2, 0.1])
        mem[WINDOW_E0:WINDOW_E0 + 2] = e0
        # An arm that moves but comes back (cycling), or moves sideways, made no progress: the
        # speed the old watchdog measured would have seen none of it.
        self.assertFalse(law.made_progress(plan, mem, e0))
        self.assertFalse(law.made_progress(plan, mem, e0 + [0.05, -0.5 * P.watchdog_progress]))
        # Progress: an arm that creeps a watchdog_progress nearer its goal, one that halves a short
        # distance (converging), or the reference advancing along the plan.
        self.assertTrue(law.made_progress(plan, mem, e0 - [P.watchdog_progress, 0.0]))
        tol = law._tol
        mem[WINDOW_E0:WINDOW_E0 + 2] = [4.0 * tol, 0.0]
        self.assertTrue(law.made_progress(plan, mem, np.array([1.9 * tol, 0.0])))
        mem[WINDOW_E0:WINDOW_E0 + 2] = e0
        mem[S] = mem[WINDOW_S0] + 0.06 / 0.05  # 0.06 rad of path along 0.05 rad waypoints
        self.assertTrue(law.made_progress(plan, mem, e0))
        # The window: it fires at its end without progress, not before, and starts again.
        mem[S] = mem[WINDOW_S0] = 0.0
        mem[WINDOW_T0] = 1.0
        self.assertFalse(law._watchdog(plan, mem, e0, 1.0 + 0.5 * P.watchdog_time))
        self.assertTrue(law._watchdog(plan, mem, e0, 1.0 + P.watchdog_time))
        self.assertEqual(mem[WINDOW_T0], 1.0 + P.watchdog_time)
        # Arms at their targets are not waited for.
        self.assertFalse(law._watchdog(plan, mem, np.zeros(2), 3.0))

    def test_a_plan_the_arms_left_or_the_other_arm_blocks_is_broken(self):
        sim, law, plan = self.law_and_plan()
        mem = np.zeros(MEMORY)
        q = law.reference_posture(plan, 0.0)
        self.assertIsNone(law.plan_broken(plan, mem, q))  # on the plan, the plan's own clearance
        mem[OFF_PLAN] = law._P.off_plan_time
        self.assertEqual(law.plan_broken(plan, mem, q), "off_plan")
        mem[OFF_PLAN] = 0.0
        # The right arm moved (not along the plan) until the left arm's next waypoints would pass
        # closer than d to it: blocked. The same deviation of the left arm alone (the right arm on
        # its plan) that keeps d: not.
        rng = np.random.default_rng(2)
        right = sim.station.arms[1].q_indices
        planner = law.planner
        found = None
        for _ in range(400):
            dev = np.zeros_like(q)
            dev[right] = rng.uniform(-0.8, 0.8, len(right))
            ahead = [w + dev for w in plan.W[1:1 + 10]]
            if min(planner.distance(w) for w in ahead) < law._d and planner.distance(q + dev) > 0.0:
                found = dev
                break
        self.assertIsNotNone(found)
        self.assertEqual(law.plan_broken(plan, mem, q + found), "blocked")

    @pytest.mark.slow
    def test_an_arm_pushed_off_its_plan_is_replanned_from_where_it_is(self):
        # 300 N on the left end-effector for 1 s mid-crossing: the watch replans (the push breaks the
        # plan's next segment), and both arms arrive sooner than with the plan unwatched (2.49 s
        # against 2.80 s when measured), d kept either way.
        from diagrams.scenario import Push
        runs = {}
        for watch in (True, False):
            sc = crossing(duration=4.0, watch=watch)
            sc.pushes = [Push(arm="left", force=[0.0, -300.0, 0.0], start_s=0.5, duration_s=1.0)]
            runs[watch] = build_simulation(sc).run()
        self.assertGreaterEqual(sum(runs[True]["watch_replans"].values()), 1)
        self.assertEqual(sum(runs[False]["watch_replans"].values()), 0)
        for m in runs.values():
            self.assertTrue(m["reached"]["left"] and m["reached"]["right"])
            self.assertGreaterEqual(m["min_distance_m"], load_scenario("crossing").safety_distance)
        self.assertLess(max(runs[True]["time_to_goal_s"].values()), max(runs[False]["time_to_goal_s"].values()))


class TestNullSpace(unittest.TestCase):
    def test_null_space_terms_leave_the_end_effector_velocity_unchanged(self):
        sim = build_simulation(crossing())
        law, plant = sim.controller, sim.station.plant
        ctx = plant.CreateDefaultContext()
        rng = np.random.default_rng(0)
        from systems.apf_common import _KV
        W = plant.world_frame()
        for _ in range(10):
            q = rng.uniform(-2.0, 2.0, size=12)
            plant.SetPositions(ctx, q)
            J_E = np.array([plant.CalcJacobianSpatialVelocity(ctx, _KV, a.ee_frame, np.zeros(3), W, W)
                            for a in sim.station.arms])
            N = null_space_projector(J_E, law.arm_of_v)
            link3 = plant.GetBodyByName("link3", sim.station.arms[0].instance).body_frame()
            J_m = plant.CalcJacobianTranslationalVelocity(ctx, _KV, link3, [0.1, 0.02, 0.0], W, W)
            v = rng.normal(size=3)
            qd = damped_pinv_apply(J_m @ N, v, 0.05)  # a repulsion at the elbow, in the null space
            posture = N @ rng.normal(size=12)
            for k in range(2):
                self.assertLess(np.abs(J_E[k, 3:] @ qd).max(), 1e-9)
                self.assertLess(np.abs(J_E[k, 3:] @ posture).max(), 1e-9)
            # ... and it still moves the elbow along the repulsion.
            self.assertGreater((J_m @ qd) @ v, 0.0)


class TestJointLimits(unittest.TestCase):
    def test_no_free_joint_is_pushed_into_its_limit(self):
        # Random arms (both end-effector tasks, the goal posture term, no witnesses), each with three
        # joints on a limit: the command must push none of them further in (a locked joint commands 0).
        # A single lock-and-resolve pass leaves such a joint in some of these cases
        # (then clamped by the command, freed, and clamped again: the limit cycle the iteration removes).
        rng = np.random.default_rng(7)
        nv, single_pass_pushed = 12, 0
        arm_of_v = np.repeat(np.arange(2), 6)
        lower, upper = np.full(nv, -2.9), np.full(nv, 2.9)
        for trial in range(200):
            J_E = np.zeros((2, 6, nv))
            for k in range(2):
                J_E[k, :, 6 * k:6 * k + 6] = rng.normal(size=(6, 6))
            J_w, V_w, beta = np.zeros((0, 3, nv)), np.zeros((0, 3)), np.zeros(0)
            v_att, posture, qd_ff = rng.normal(size=(2, 3)), rng.normal(size=nv), np.zeros(nv)
            q_des = rng.uniform(-2.0, 2.0, nv)
            for k in range(2):
                at = 6 * k + rng.choice(6, 3, replace=False)
                q_des[at] = np.where(rng.random(3) < 0.5, lower[at], upper[at])
            pushed = lambda qd: ((q_des <= lower) & (qd < -1e-12)) | ((q_des >= upper) & (qd > 1e-12))
            qd = joint_velocity_within_limits(J_E, J_w, v_att, V_w, beta, posture, qd_ff, q_des, lower, upper,
                                              True, arm_of_v, 1e-3)
            self.assertFalse(pushed(qd).any(), trial)
            # The single pass, for comparison.
            free = np.ones(nv)
            qd1 = joint_velocity(J_E, J_w, v_att, V_w, beta, posture, qd_ff, free, True, arm_of_v, 1e-3)
            free[pushed(qd1)] = 0.0
            qd1 = joint_velocity(J_E, J_w, v_att, V_w, beta, posture, qd_ff, free, True, arm_of_v, 1e-3)
            single_pass_pushed += bool(pushed(qd1).any())
        self.assertGreater(single_pass_pushed, 0)  # the case the iteration is for occurs


class TestWatchdog(unittest.TestCase):
    @pytest.mark.slow
    def test_fires_in_a_constructed_deadlock_and_releases(self):
        # Goals swapped head-on and no plan, posture or circulation: VP-APF's attraction pushes the
        # arms straight at each other. The watchdog must fire, make one arm yield, and end the yield.
        sc = crossing(plan=False, goal_posture=False, circulation=0.0, watchdog_time=0.3, yield_time=2.0)
        sc.goal_left = [0.55, -0.05, -0.2]
        sc.goal_right = [0.55, 0.05, -0.2]
        sim = build_simulation(sc)
        metrics = sim.run()
        status = sim.logs()["plan_status"].data()
        self.assertGreaterEqual(metrics["replans"], 1)
        self.assertIsNotNone(metrics["yielded"])
        yielding = status[YIELDING]
        self.assertTrue((yielding >= 0).any())
        self.assertFalse(metrics["collided"])

    @pytest.mark.slow
    def test_releases_after_a_yield(self):
        sc = crossing(duration=6.0, watchdog_time=0.3, yield_time=1.0)
        sc.safety_distance = 0.2  # the start (0.27 m) is then within d + p1: the arms count as close
        sim = build_simulation(sc)
        sim.simulator.Initialize()
        law = sim.controller
        root = sim.simulator.get_mutable_context()
        ctx = law.GetMyMutableContextFromRoot(root)
        sim.simulator.AdvanceTo(0.105)  # the first plan took over (plan_budget_s = 0.1)
        # Force a watchdog alarm with the arms close: the next supervisory update asks for a yield,
        # which takes over plan_budget_s later (the window's verdict is TestPlanWatch's).
        mem = law.mutable_state_part(ctx, "plan_status")
        mem[CLOSE] = 1.0
        alarm = iter([True])
        law._watchdog = lambda *args: next(alarm, False)  # this one tick's verdict
        sim.simulator.AdvanceTo(0.25)
        self.assertEqual(law_state(law, ctx)["plan_status"][YIELDING], -1)
        sim.simulator.AdvanceTo(0.305)
        state = law_state(law, ctx)["plan_status"]
        self.assertGreaterEqual(state[YIELDING], 0)
        self.assertEqual(state[REPLANS], 1)
        sim.simulator.AdvanceTo(6.0)
        state = law_state(law, ctx)["plan_status"]
        self.assertEqual(state[YIELDING], -1)  # the yield ended and both arms replanned to their goals
        self.assertGreaterEqual(state[YIELDED], 0)

    @staticmethod
    def with_goals_port(sc):
        """(simulation, law, the law's context, the goals) of `sc` built with a goals port, initialized."""
        sim = build_simulation(sc, goals_input=True)
        law = sim.controller
        ctx = law.GetMyMutableContextFromRoot(sim.simulator.get_mutable_context())
        goals = np.array([sc.goal_left, sc.goal_right], dtype=float)
        law.GetInputPort("goals").FixValue(ctx, goals.ravel())
        sim.simulator.Initialize()
        return sim, law, ctx, goals

    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_a_goal_moved_beyond_replan_distance_is_planned_for(self):
        """A law built with a goals port asks for a plan at the next supervisory event after a goal
        moved farther than replan_distance, and follows it plan_budget_s later."""
        sc = crossing(duration=1.0)
        sim, law, ctx, goals = self.with_goals_port(sc)
        sim.simulator.AdvanceTo(0.25)
        self.assertEqual(law_state(law, ctx)["plan_status"][REPLANS], 0)
        moved = goals + np.array([[0.0, 0.0, 1.6 * sc.vp_apf_plus.replan_distance], [0.0, 0.0, 0.0]])
        law.GetInputPort("goals").FixValue(ctx, moved.ravel())
        sim.simulator.AdvanceTo(0.36)  # asked for at 0.3 s, arrives at 0.4 s
        self.assertEqual(law_state(law, ctx)["plan_status"][REPLANS], 1)
        np.testing.assert_array_equal(law.plan(ctx).goals, goals)
        sim.simulator.AdvanceTo(0.41)
        np.testing.assert_array_equal(law.plan(ctx).goals, moved)

    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_a_small_goal_move_is_acted_on_at_the_next_update_and_reached_without_a_replan(self):
        """A goal moved by 8 mm (within replan_distance): the next update's goal error is measured to
        the moved goal (the plan's end shifted in the kernel), and the arm reaches it (5 mm)."""
        sc = crossing(duration=4.0)
        sim, law, ctx, goals = self.with_goals_port(sc)
        root = sim.simulator.get_mutable_context()
        sim.simulator.AdvanceTo(2.5)  # both arms at their goals (1.5 s on this task)
        before = law_state(law, ctx)["telemetry"][T["goal_error_left"]]
        moved = goals + np.array([[0.008, 0.0, 0.0], [0.0, 0.0, 0.0]])
        law.GetInputPort("goals").FixValue(ctx, moved.ravel())
        sim.simulator.AdvanceTo(2.5 + sc.control_period)
        after = law_state(law, ctx)["telemetry"][T["goal_error_left"]]
        self.assertGreater(after - before, 0.006)  # the 8 mm, less what the arm moved in one period
        sim.simulator.AdvanceTo(4.0)
        self.assertEqual(law_state(law, ctx)["plan_status"][REPLANS], 0)
        plant = sim.station.plant
        pctx = plant.GetMyContextFromRoot(root)
        for arm, goal in zip(sim.station.arms, moved):
            self.assertLess(np.linalg.norm(arm.ee_frame.CalcPoseInWorld(pctx).translation() - goal), sc.goal_tolerance)

    @pytest.mark.slow
    def test_a_moving_goal_is_tracked_within_tolerance_without_replans(self):
        """The left goal oscillating ±5 cm in z at 0.2 Hz from t = 3 s (after both arrived): its speed
        is fed forward, the arm stays within the goal tolerance ≥ 90 % of the time (vp_apf, without
        the feed-forward, lags about 10 mm at the goal's peak speed) and nothing replans."""
        sc = crossing(duration=8.0)
        sim, law, ctx, goals = self.with_goals_port(sc)
        root = sim.simulator.get_mutable_context()
        pctx = sim.station.plant.GetMyContextFromRoot(root)
        arm = sim.station.arms[0]
        errors = []
        for k in range(1, round(sc.duration / sc.control_period) + 1):
            t = k * sc.control_period
            g = goals.copy()
            g[0, 2] += 0.05 * np.sin(2.0 * np.pi * 0.2 * max(t - 3.0, 0.0))
            law.GetInputPort("goals").FixValue(ctx, g.ravel())
            sim.simulator.AdvanceTo(t)
            if t >= 3.0:
                errors.append(np.linalg.norm(arm.ee_frame.CalcPoseInWorld(pctx).translation() - g[0]))
        errors = np.array(errors)
        self.assertGreaterEqual((errors < sc.goal_tolerance).mean(), 0.9)
        self.assertEqual(law_state(law, ctx)["plan_status"][REPLANS], 0)


class TestPlanLatency(unittest.TestCase):
    """A plan takes over plan_latency after it was asked for; until then the law follows the plan it
    has (at the start: it holds the arms where they are)."""

    def start(self, **params):
        sim = build_simulation(crossing(duration=1.0, **params))
        sim.simulator.Initialize()
        law = sim.controller
        return sim, law, law.GetMyContextFromRoot(sim.simulator.get_context())

    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_budget_the_first_plan_takes_over_after_plan_budget_s(self):
        sim, law, ctx = self.start(plan_budget_s=0.05)
        self.assertEqual(law.plan(ctx).kind, "waiting")
        sim.simulator.AdvanceTo(0.045)
        self.assertEqual(law.plan(ctx).kind, "waiting")  # the arms held where they started
        np.testing.assert_allclose(law_state(law, ctx)["desired_state"][:12], sim.station.q0, atol=1e-9)
        sim.simulator.AdvanceTo(0.0501)  # past the update at 0.05 s (Drake runs an update at the
        self.assertIn(law.plan(ctx).kind, ("straight", "arm_by_arm", "rrt"))  # end time in the next step)
        status = law_state(law, ctx)["plan_status"]
        self.assertEqual(status[TAKEN], 1.0)  # taken over in the update, installed at the next supervisory event
        self.assertLess(status[S], 1.0)  # from the waypoint nearest the arms (the first: they waited), one update on
        sim.simulator.AdvanceTo(0.11)
        self.assertEqual(law_state(law, ctx)["plan_status"][TAKEN], 0.0)
        self.assertIn(law.plan(ctx).kind, ("straight", "arm_by_arm", "rrt"))

    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_instant_the_plan_is_there_at_the_start(self):
        sim, law, ctx = self.start(plan_latency="instant")
        self.assertIn(law.plan(ctx).kind, ("straight", "arm_by_arm", "rrt"))

    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_measured_the_plan_arrives_after_its_wall_time_rounded_up_to_periods(self):
        sim, law, ctx = self.start(plan_latency="measured")
        status = law_state(law, ctx)["plan_status"]
        dt = 0.005
        wall = status[PLANNING_TIME]
        self.assertAlmostEqual(status[ARRIVAL], dt * np.ceil(wall / dt), delta=1e-12)

    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_plans_over_the_budget_are_counted(self):
        sim = build_simulation(crossing(duration=0.3, plan_budget_s=1e-6))
        m = sim.run()
        self.assertEqual(m["plan_latency"], "budget")
        self.assertEqual(m["plans_over_budget"], 1 + m["replans"])
        self.assertGreater(m["longest_plan_s"], 1e-6)
        sim = build_simulation(crossing(duration=0.3, plan_budget_s=10.0))
        m = sim.run()
        self.assertEqual(m["plans_over_budget"], 0)
        self.assertEqual(m["plan"], "waiting")  # ten seconds away: the arms still wait for it

    @pytest.mark.slow
    def test_budget_runs_are_deterministic(self):
        runs = [build_simulation(crossing(duration=2.0)).run() for _ in range(2)]
        for key in ("min_distance_m", "goal_error_m", "time_to_goal_s", "replans", "plan"):
            self.assertEqual(runs[0][key], runs[1][key], key)


class TestSwitches(unittest.TestCase):
    @pytest.mark.slow
    def test_each_switch_changes_the_run_in_its_direction(self):
        def run(**params):
            sim = build_simulation(crossing(duration=1.8, **params))
            m = sim.run()
            return m, sim.logs()["desired"].data()
        full, full_desired = run()
        self.assertTrue(full["reached"]["left"] and full["reached"]["right"])  # at 1.74 s, along a path
        self.assertIn(full["plan"], ("straight", "arm_by_arm", "rrt"))
        runs = {}
        for params in ({"plan": False}, {"goal_posture": False}, {"null_space": False}, {"circulation": 0.5},
                       {"damper_rate": 0.0}, {"watchdog": False, "plan": False, "goal_posture": False}):
            with self.subTest(**params):
                m, desired = run(**params)
                runs[tuple(params)] = m
                self.assertGreater(np.abs(desired - full_desired).max(), 1e-3)
        # Without the plan the goal posture is pulled directly, without all three VP-APF's attraction
        # alone: neither gets both arms round each other in the 1.6 s the planned law needs.
        self.assertEqual(runs[("plan",)]["plan"], "posture")
        self.assertEqual(runs[("watchdog", "plan", "goal_posture")]["plan"], "none")
        for key in (("plan",), ("watchdog", "plan", "goal_posture")):
            self.assertFalse(runs[key]["reached"]["left"] and runs[key]["reached"]["right"], key)
        # The damper slows every closing pair: without it the arms come closer.
        self.assertLess(runs[("damper_rate",)]["min_distance_m"], full["min_distance_m"])


class TestRuns(unittest.TestCase):
    @pytest.mark.slow
    def test_crossing_reaches_both_and_paper_keeps_d(self):
        m = build_simulation(crossing()).run()
        self.assertTrue(m["reached"]["left"] and m["reached"]["right"])
        self.assertFalse(m["safety_violated"])
        sc = load_scenario("paper")
        sc.method = "vp_apf_plus"
        m = build_simulation(sc).run()
        self.assertFalse(m["safety_violated"])
        # Table 2's goals conflict at d = 0.4 m: one arm yields, the other reaches its goal.
        self.assertIsNotNone(m["yielded"])
        self.assertTrue(m["reached"]["left"] or m["reached"]["right"])

    @pytest.mark.slow  # plans: seconds where the kernels run as Python
    def test_leader_can_be_named(self):
        # Goals 4 cm apart in front of the robot: provably conflicting at d = 0.1, either arm can lead.
        for leader, follower in (("left", "right"), ("right", "left")):
            sc = crossing(duration=0.15, leader=leader)  # the first plan takes over at 0.1 s
            sc.goal_left, sc.goal_right = [0.55, 0.02, -0.2], [0.55, -0.02, -0.2]
            self.assertEqual(build_simulation(sc).run()["yielded"], follower)

    @pytest.mark.slow
    def test_same_seed_same_run(self):
        a = build_simulation(crossing(duration=2.0)).run()
        b = build_simulation(crossing(duration=2.0)).run()
        from diagrams.metrics import MEASURED
        for m in (a, b):
            self.assertGreater(m["planning_time_s"], 0.0)
            for key in MEASURED:  # timings, and what depends on them
                m.pop(key)
        self.assertEqual(a, b)


if __name__ == "__main__":
    unittest.main()


class TestDamper(unittest.TestCase):
    def test_no_pair_closes_faster_than_its_bound(self):
        rng = np.random.default_rng(4)
        rate = 5.0
        for _ in range(20):
            # Two pairs: rows ∂d_i/∂q of witnesses on both arms, clearances 1 and 3 cm.
            G = rng.normal(size=(2, 12))
            bound = -rate * np.array([0.01, 0.03])
            qd = rng.normal(size=12)
            out = qd.copy()
            velocity_damper(out, G, bound, 50)
            self.assertTrue(np.all(G @ out >= bound - 1e-9), (G @ out, bound))
            if np.all(G @ qd >= bound):
                np.testing.assert_array_equal(out, qd)  # an allowed command is not touched


class TestDisturbance(unittest.TestCase):
    def test_stalled_steps_are_disturbed_deterministically(self):
        # With every arm away from its target counted as stalled (stall_speed huge) and no plan, each
        # update takes the disturbance path (Algorithm 1's speeds added to the law's): the mode says
        # so, and two runs are identical.
        runs = []
        for _ in range(2):
            sc = crossing(duration=0.5, plan=False, goal_posture=False, watchdog=False, stall_speed=100.0)
            sim = build_simulation(sc)
            m = sim.run()
            runs.append((m, sim.logs()["telemetry"].data(), sim.logs()["plan_status"].data()))
        (m, tel, status), (m2, tel2, status2) = runs
        disturbed = (tel[T["mode_left"]] == 2) | (tel[T["mode_right"]] == 2)
        self.assertGreater(disturbed.mean(), 0.9)
        # Equal but for the wall-clock timings the Context holds (and the count of plans over budget).
        from systems.vp_apf_plus import OVER_BUDGET, PLANNING_TIME, WORST_PLAN
        timings = [PLANNING_TIME, WORST_PLAN, OVER_BUDGET]
        clocks = [T["update_time_us"], T["update_cpu_us"]]
        np.testing.assert_array_equal(np.delete(tel, clocks, 0), np.delete(tel2, clocks, 0))
        np.testing.assert_array_equal(np.delete(status, timings, 0), np.delete(status2, timings, 0))
        self.assertTrue((status[PLANNING_TIME] > 0.0).all())  # the initialization event's plan, kept
        self.assertEqual((tel[T["update_time_us"]] > 0.0).sum(), round(sc.duration / sc.control_period))
        self.assertTrue((tel[T["update_cpu_us"]] <= tel[T["update_time_us"]]).all())  # CPU ⊂ wall
        self.assertEqual(m["min_distance_m"], m2["min_distance_m"])
