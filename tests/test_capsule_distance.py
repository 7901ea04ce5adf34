"""Section 3.1's segment distance against dense sampling and against SceneGraph's capsule distance."""

import unittest

import pytest
import numpy as np
from hypothesis import given, settings, strategies as st
from pydrake.geometry import Capsule, ProximityProperties
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.common.eigen_geometry import Quaternion
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from systems.capsule_distance import capsule_distance, segment_distance

coord = st.floats(-1.0, 1.0, allow_nan=False)
point = st.tuples(coord, coord, coord).map(np.array)


def brute_force(A, B, C, D, n=201):
    s = np.linspace(0.0, 1.0, n)[:, None]
    P = A + s * (B - A)
    Q = C + s * (D - C)
    return np.sqrt(((P[:, None, :] - Q[None, :, :]) ** 2).sum(-1)).min()


class TestSegmentDistance(unittest.TestCase):
    @pytest.mark.slow
    @settings(max_examples=1000, deadline=None, derandomize=True)
    @given(point, point, point, point)
    def test_against_dense_sampling(self, A, B, C, D):
        dist, M, N, k1, k2 = segment_distance(A, B, C, D)
        h = (np.linalg.norm(B - A) + np.linalg.norm(D - C)) / (2 * 200)  # sampling resolution
        bf = brute_force(A, B, C, D)
        self.assertGreaterEqual(bf, dist - 1e-9)
        self.assertLessEqual(bf, dist + h + 1e-9)
        # The witnesses lie on their segments and realise the distance.
        self.assertTrue(0.0 <= k1 <= 1.0 and 0.0 <= k2 <= 1.0)
        np.testing.assert_allclose(M, A + k1 * (B - A), atol=1e-12)
        np.testing.assert_allclose(N, C + k2 * (D - C), atol=1e-12)
        self.assertAlmostEqual(np.linalg.norm(M - N), dist, delta=1e-12)

    def test_three_cases_of_section_3_1(self):
        # Case 1: common perpendicular inside both segments.
        d, M, N, _, _ = segment_distance([0, 0, 0], [2, 0, 0], [1, -1, 1], [1, 1, 1])
        self.assertAlmostEqual(d, 1.0)
        np.testing.assert_allclose(M, [1, 0, 0]); np.testing.assert_allclose(N, [1, 0, 1])
        # Case 2: an end point's foot on the other segment.
        d, M, N, _, _ = segment_distance([0, 0, 0], [2, 0, 0], [1, 0.5, 0], [1, 3, 0])
        self.assertAlmostEqual(d, 0.5)
        np.testing.assert_allclose(N, [1, 0.5, 0]); np.testing.assert_allclose(M, [1, 0, 0])
        # Case 3: two end points.
        d, M, N, _, _ = segment_distance([0, 0, 0], [1, 0, 0], [2, 1, 0], [3, 2, 0])
        self.assertAlmostEqual(d, np.sqrt(2))
        np.testing.assert_allclose(M, [1, 0, 0]); np.testing.assert_allclose(N, [2, 1, 0])

    def test_degenerate_segments(self):
        # Parallel, overlapping: distance is the gap between the lines.
        d, M, N, _, _ = segment_distance([0, 0, 0], [1, 0, 0], [0.5, 0.3, 0], [2, 0.3, 0])
        self.assertAlmostEqual(d, 0.3)
        self.assertAlmostEqual(np.linalg.norm(M - N), 0.3)
        # Parallel, disjoint along the axis.
        d, *_ = segment_distance([0, 0, 0], [1, 0, 0], [3, 0, 0], [2, 0, 0])
        self.assertAlmostEqual(d, 1.0)
        # Zero-length against segment, and point against point.
        d, M, N, _, _ = segment_distance([0.5, 1, 0], [0.5, 1, 0], [0, 0, 0], [1, 0, 0])
        self.assertAlmostEqual(d, 1.0); np.testing.assert_allclose(N, [0.5, 0, 0])
        d, *_ = segment_distance([0, 0, 0], [0, 0, 0], [0, 3, 4], [0, 3, 4])
        self.assertAlmostEqual(d, 5.0)
        # Intersecting segments.
        d, *_ = segment_distance([-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0])
        self.assertAlmostEqual(d, 0.0)

    def test_vectorised_over_pairs(self):
        rng = np.random.default_rng(0)
        P = rng.uniform(-1, 1, (4, 5, 4, 3))
        dist, M, N, _, _ = segment_distance(P[..., 0, :], P[..., 1, :], P[..., 2, :], P[..., 3, :])
        self.assertEqual(dist.shape, (4, 5))
        for i in range(4):
            for j in range(5):
                self.assertAlmostEqual(dist[i, j], segment_distance(*P[i, j])[0], delta=1e-14)


LENGTHS, RADII = (0.3, 0.25), (0.05, 0.04)


class TestAgainstSceneGraph(unittest.TestCase):
    """Two free capsules in one SceneGraph; Drake's signed distance = segment distance − r1 − r2."""

    @classmethod
    def setUpClass(cls):
        builder = DiagramBuilder()
        plant, sg = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
        cls.bodies = []
        for k, (L, r) in enumerate(zip(LENGTHS, RADII)):
            body = plant.AddRigidBody(f"b{k}", SpatialInertia.SolidCapsuleWithMass(1.0, r, L, [0, 0, 1]))
            plant.RegisterCollisionGeometry(body, RigidTransform(), Capsule(r, L), f"c{k}", ProximityProperties())
            cls.bodies.append(body)
        plant.Finalize()
        cls.plant, cls.sg = plant, sg
        cls.diagram = builder.Build()
        cls.ctx = cls.diagram.CreateDefaultContext()
        cls.plant_ctx = plant.GetMyMutableContextFromRoot(cls.ctx)
        cls.sg_ctx = sg.GetMyContextFromRoot(cls.ctx)

    @pytest.mark.slow
    @settings(max_examples=2000, deadline=None, derandomize=True)
    @given(point, point, st.tuples(coord, coord, coord, coord), st.tuples(coord, coord, coord, coord))
    def test_matches_scene_graph(self, p0, p1, q0, q1):
        ends = []
        for body, L, p, q in zip(self.bodies, LENGTHS, (p0, p1), (q0, q1)):
            qv = np.array(q)
            if np.linalg.norm(qv) < 1e-3:
                qv = np.array([1.0, 0, 0, 0])
            R = RotationMatrix(Quaternion(qv / np.linalg.norm(qv)))
            self.plant.SetFreeBodyPose(self.plant_ctx, body, RigidTransform(R, p))
            z = R.matrix()[:, 2]
            ends.append((p - 0.5 * L * z, p + 0.5 * L * z))
        query = self.sg.get_query_output_port().Eval(self.sg_ctx)
        (pair,) = query.ComputeSignedDistancePairwiseClosestPoints(10.0)
        (A, B), (C, D) = ends
        ours, Pa, Pc = capsule_distance(A, B, RADII[0], C, D, RADII[1])
        # Drake's capsule–capsule distance is iterative (FCL): it lies above the exact minimum
        # (checked against a scipy minimisation), never below it, by at most 2.5e-4 m on 20,000
        # uniform random poses and by 6.1e-4 m in the worst pose hypothesis found near contact.
        # So: ours is never above Drake's, and at most 1e-3 m below it. Penetrating capsules' depth
        # comes from FCL's EPA, iterative too, and may lie on either side (3.7e-7 m above ours at a
        # 9 cm penetration): there only the 1e-3 m bound holds.
        if pair.distance >= 0.0:
            self.assertLessEqual(ours, pair.distance + 1e-9)
        self.assertAlmostEqual(ours, pair.distance, delta=1e-3)


class TestCompiledCapsulePairs(unittest.TestCase):
    """`kernels.segment.capsule_pairs` (the compiled path: broad phase, Section 3.1, witnesses on the surfaces)
    against `capsule_distance` pair by pair."""

    def test_random_capsules(self):
        from pydrake.math import RigidTransform, RollPitchYaw

        from systems.kernels.chain import capsule_ends
        from systems.kernels.segment import capsule_pairs
        rng = np.random.default_rng(4)
        checked = 0
        for _ in range(100):
            n_left, n_right = 3, 4
            nc = n_left + n_right
            X_BG = np.array([RigidTransform(RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)),
                                            rng.uniform(-0.6, 0.6, 3)).GetAsMatrix4() for _ in range(nc)])
            radius, half = rng.uniform(0.02, 0.1, nc), rng.uniform(0.0, 0.3, nc)
            bound = 0.3
            axes = np.zeros((nc, 2, 3))
            for c in range(nc):
                capsule_ends(X_BG[c], half[c], axes[c])
            dist, n_l, p_l, p_r, left, right = capsule_pairs(axes, radius, half, n_left, bound)
            ends = [(X[:3, 3] - h * X[:3, 2], X[:3, 3] + h * X[:3, 2]) for X, h in zip(X_BG, half)]
            found = {(int(i), int(j)): k for k, (i, j) in enumerate(zip(left, right))}
            for i in range(n_left):
                for j in range(n_left, nc):
                    ref, P_a, P_c = capsule_distance(*ends[i], radius[i], *ends[j], radius[j])
                    if ref > bound:
                        self.assertNotIn((i, j), found)
                        continue
                    self.assertIn((i, j), found)  # the broad phase never drops a pair in range
                    k = found[(i, j)]
                    self.assertAlmostEqual(dist[k], ref, delta=1e-12)
                    if ref + radius[i] + radius[j] > 1e-9:
                        np.testing.assert_allclose(p_l[k], P_a, atol=1e-12)
                        np.testing.assert_allclose(p_r[k], P_c, atol=1e-12)
                        np.testing.assert_allclose(p_l[k] - p_r[k], dist[k] * n_l[k], atol=1e-12)
                    checked += 1
        self.assertGreater(checked, 100)


