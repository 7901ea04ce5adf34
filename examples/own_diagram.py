"""VP-APF in a diagram of your own: your plant, Drake's InverseDynamicsController, the law in between.

    python examples/own_diagram.py [t_apf | vp_apf | vp_apf_plus]
"""

import sys
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from diagrams.diffik_qp import make_collision_checker  # noqa: E402
from diagrams.law import add_avoidance_law  # noqa: E402
from diagrams.scenario import Scenario  # noqa: E402

method = sys.argv[1] if len(sys.argv) > 1 else "vp_apf"

builder = DiagramBuilder()
plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.001), builder)
parser = Parser(plant)
parser.package_map().AddPackageXml(str(Path(__file__).resolve().parent.parent / "models" / "vp_apf_dual_arm" / "package.xml"))
parser.AddModelsFromUrl("package://vp_apf_dual_arm/dual_arm.dmd.yaml")  # or your own robot
plant.Finalize()

# The crossing task: the end-effectors swap depths side by side, d = 0.1 m.
q0 = np.array([-0.6739, -0.1032, 1.6818, -0.6883, -0.8204, 0.2519, 1.1868, 0.3537, -0.7778, -0.2406, 0.3718, 0.0684])
goals = [[0.75, 0.04, -0.2], [0.35, -0.04, -0.2]]
checker = make_collision_checker(Scenario())[0] if method == "vp_apf_plus" else None  # its planner's, same robot
law, ports = add_avoidance_law(builder, plant=plant, scene_graph=scene_graph, method=method, goals=goals,
                               safety_distance=0.1, q0=q0, collision_checker=checker)

n = plant.num_velocities()  # every joint actuated: computed torque tracks the law's desired state
controller = builder.AddSystem(InverseDynamicsController(plant, kp=[100.0] * n, ki=[0.0] * n, kd=[20.0] * n,
                                                         has_reference_acceleration=False))
builder.Connect(plant.get_state_output_port(), controller.get_input_port_estimated_state())
builder.Connect(ports["desired_state"], controller.get_input_port_desired_state())
builder.Connect(controller.get_output_port_control(), plant.get_actuation_input_port())
telemetry = LogVectorOutput(ports["telemetry"], builder, 0.005)

diagram = builder.Build()
simulator = Simulator(diagram)
plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q0)
simulator.AdvanceTo(4.0)

from systems.apf_common import TELEMETRY  # noqa: E402
log = telemetry.FindLog(simulator.get_context()).data()[:, 1:]  # after the first update (the initial row is zeros)
errors = log[TELEMETRY.index("goal_error_left")][-1], log[TELEMETRY.index("goal_error_right")][-1]
print(f"least distance the law saw {log[TELEMETRY.index('distance')].min():.4f} m (d = 0.1 m); "
      f"final goal errors {errors[0]:.4f} and {errors[1]:.4f} m")
