"""The quintic baseline: zero velocity and acceleration at both ends, reaches the IK goals."""

import unittest

import numpy as np

from systems.quintic import QuinticTrajectory


class TestQuintic(unittest.TestCase):
    def test_boundary_conditions(self):
        q0, qf, T, dt = np.zeros(3), np.array([1.0, -0.5, 2.0]), 2.0, 0.005
        sys_ = QuinticTrajectory(q0=q0, qf=qf, move_time=T, control_period=dt)
        ctx = sys_.CreateDefaultContext()
        out = {}
        for t in (0.0, dt, T / 2, T - dt, T, T + 1.0):
            ctx.SetTime(t)
            out[t] = sys_.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
        np.testing.assert_allclose(out[0.0], np.r_[q0, np.zeros(3)], atol=1e-15)
        np.testing.assert_allclose(out[T], np.r_[qf, np.zeros(3)], atol=1e-12)
        np.testing.assert_allclose(out[T + 1.0], np.r_[qf, np.zeros(3)], atol=1e-12)
        np.testing.assert_allclose(out[T / 2][:3], 0.5 * qf, atol=1e-12)
        np.testing.assert_allclose(out[T / 2][3:], 1.875 * qf / T, atol=1e-12)  # peak speed 15/8 Δq/T
        # Zero acceleration at the ends: the speed one step in is second order in dt.
        self.assertLess(np.abs(out[dt][3:]).max(), 30 * (dt / T) ** 2 * np.abs(qf).max() / T * 1.01)
        self.assertLess(np.abs(out[T - dt][3:]).max(), 30 * (dt / T) ** 2 * np.abs(qf).max() / T * 1.01)

    def test_update_time_is_state(self):
        # The update's own wall time is a discrete state (its output port) of each context: an update in
        # one context leaves another context of the same system untouched (nothing kept on the system).
        sys_ = QuinticTrajectory(q0=np.zeros(3), qf=np.ones(3), move_time=1.0, control_period=0.005)
        ctx, other = sys_.CreateDefaultContext(), sys_.CreateDefaultContext()
        self.assertEqual(list(sys_.GetOutputPort("update_time_us").Eval(ctx)), [0.0, 0.0])
        ctx.SetDiscreteState(sys_.EvalUniquePeriodicDiscreteUpdate(ctx))
        wall, cpu = sys_.GetOutputPort("update_time_us").Eval(ctx)
        self.assertGreater(wall, 0.0)
        self.assertEqual(cpu, wall)  # a short update: its wall time bounds its CPU time
        self.assertEqual(list(sys_.GetOutputPort("update_time_us").Eval(other)), [0.0, 0.0])
