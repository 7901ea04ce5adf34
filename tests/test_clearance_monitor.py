"""The clearance monitor when SceneGraph's distance query fails: two touching capsules in one plane,
a configuration at which FCL's GJK/EPA throws (found by a seeded search, kept here exactly)."""

import unittest

import numpy as np
from pydrake.geometry import Box, Capsule, ProximityProperties
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from systems.clearance_monitor import ArmClearanceMonitor
from systems.kernels.segment import segment_closest

RADIUS, LENGTH = 0.05, 0.3
# Capsule axes in the z = 0 plane at these angles; the second capsule 1e-9 m inside the first.
ANGLES = (1.2132965780311404, 0.9137325947560773)
OFFSET = (0.17415429206211266, 0.053946831720647785, 0.0)


def _in_plane(a):
    return RotationMatrix.MakeZRotation(a).multiply(RotationMatrix.MakeYRotation(np.pi / 2))


def _two_bodies(shapes):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    bodies = []
    for k, shape in enumerate(shapes):
        body = plant.AddRigidBody(f"b{k}", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
        plant.RegisterCollisionGeometry(body, RigidTransform(), shape, f"g{k}", ProximityProperties())
        bodies.append(body)
    plant.Finalize()
    monitor = builder.AddSystem(ArmClearanceMonitor(scene_graph.model_inspector()))
    builder.Connect(scene_graph.get_query_output_port(), monitor.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetFreeBodyPose(pc, bodies[0], RigidTransform(_in_plane(ANGLES[0]), [0.0, 0.0, 0.0]))
    plant.SetFreeBodyPose(pc, bodies[1], RigidTransform(_in_plane(ANGLES[1]), list(OFFSET)))
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(ctx))
    return monitor, monitor.GetMyContextFromRoot(ctx), query


class TestDistanceFallback(unittest.TestCase):
    def test_touching_coplanar_capsules(self):
        monitor, ctx, query = _two_bodies([Capsule(RADIUS, LENGTH), Capsule(RADIUS, LENGTH)])
        try:
            query.ComputeSignedDistancePairwiseClosestPoints(np.inf)
        except RuntimeError:
            pass
        else:
            self.skipTest("this Drake computes the pair: the fallback is not exercised here")
        out = monitor.get_output_port().Eval(ctx)
        self.assertEqual(out[1], 1.0)  # the sample says it is the fallback's
        # Section 3.1 by hand: the axes' distance minus both radii, 1e-9 m of penetration.
        ends = []
        for a, c in zip(ANGLES, ([0.0, 0.0, 0.0], OFFSET)):
            z = _in_plane(a).matrix()[:, 2]
            ends += [np.array(c) - 0.5 * LENGTH * z, np.array(c) + 0.5 * LENGTH * z]
        expected = segment_closest(*ends)[0] - 2 * RADIUS
        self.assertAlmostEqual(out[0], expected, delta=1e-12)
        self.assertAlmostEqual(out[0], 0.0, delta=1e-8)

    def test_general_position_uses_scene_graph(self):
        # Two parallel capsules 0.5 m apart along their axes: SceneGraph answers, no fallback.
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        for k in range(2):
            body = plant.AddRigidBody(f"b{k}", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
            plant.RegisterCollisionGeometry(body, RigidTransform([0.0, 0.0, 0.5 * k]), Capsule(RADIUS, LENGTH),
                                            f"g{k}", ProximityProperties())
        plant.Finalize()
        m = builder.AddSystem(ArmClearanceMonitor(scene_graph.model_inspector()))
        builder.Connect(scene_graph.get_query_output_port(), m.get_input_port())
        d = builder.Build()
        c = d.CreateDefaultContext()
        out = m.get_output_port().Eval(m.GetMyContextFromRoot(c))
        self.assertEqual(out[1], 0.0)
        self.assertAlmostEqual(out[0], 0.5 - LENGTH - 2 * RADIUS, delta=1e-5)  # FCL: within 1e-5 m

    def test_no_fallback_for_other_shapes_names_the_time(self):
        monitor, ctx, query = _two_bodies([Box(0.1, 0.1, 0.1), Capsule(RADIUS, LENGTH)])
        with self.assertRaisesRegex(RuntimeError, r"at t = 0\.0000 s .*only capsules"):
            monitor.section_3_1_distance(query, ctx, RuntimeError("FCL\nvalidateNearestFeature: origin outside"))


if __name__ == "__main__":
    unittest.main()


class TestRunsSurviveTheQuery(unittest.TestCase):
    def test_law_scene_graph_path_stands_in_with_section_3_1(self):
        from unittest import mock

        from diagrams.scenario import load_scenario
        from diagrams.simulation import build_simulation
        from systems.apf_common import TELEMETRY
        sc = load_scenario("crossing")
        sc.vp_apf.backend = "scene_graph"
        sim = build_simulation(sc)
        law = sim.controller
        ctx = law.GetMyContextFromRoot(sim.simulator.get_context())
        q = law.GetInputPort("estimated_state").Eval(ctx)[:sim.station.plant.num_positions()]
        x = ctx.get_discrete_state(0).CopyToVector()  # the law's state, a copy
        fallback = law.split_state(np.arange(len(x)))["telemetry"][TELEMETRY.index("distance_fallback")]
        drake = law.step_geometry(ctx, q, x)
        self.assertEqual(x[fallback], 0.0)
        with mock.patch.object(law, "_geometry_scene_graph", side_effect=RuntimeError("FCL: origin outside")):
            stand_in = law.step_geometry(ctx, q, x)
        self.assertEqual(x[fallback], 1.0)
        np.testing.assert_allclose(stand_in[0], drake[0], atol=1e-9)  # p_E
        np.testing.assert_allclose(stand_in[1], drake[1], atol=1e-9)  # J_E
        self.assertEqual(len(stand_in[2]), len(drake[2]))
        if len(drake[2]):
            self.assertAlmostEqual(stand_in[2].min(), drake[2].min(), delta=1e-3)  # FCL's tolerance

    def test_a_run_drake_cannot_finish_is_one_line_exit_1(self):
        import contextlib
        import io
        from unittest import mock

        import run_sim
        real = ArmClearanceMonitor._calc_min_distance

        def failing(self, context, output):
            if context.get_time() > 0.1:
                raise RuntimeError("Error with configuration\n  validateNearestFeatureOfPolytopeBeingEdge(): boom")
            real(self, context, output)
        err = io.StringIO()
        with mock.patch.object(ArmClearanceMonitor, "_calc_min_distance", failing), contextlib.redirect_stderr(err):
            rc = run_sim.main(["--duration", "0.3"])
        self.assertEqual(rc, 1)
        from systems.kernels import NOTICE  # a first law in this process may say how its kernels run
        lines = [x for x in err.getvalue().strip().splitlines() if not x.startswith(NOTICE)]
        self.assertEqual(len(lines), 1, err.getvalue())
        self.assertRegex(lines[0], r"^error: the run failed at t = 0\.1\d* s.*boom")
