"""The laws on a robot over LCM, Drake's `hardware_sim` split: `driver` is the robot (here the
simulated station: plant, joint PIDs), `control` the law; one scenario builds either, its `lcm` block
names the bus and the channels.

Each arm talks Drake's Panda messages (any number of joints): the driver publishes `lcmt_panda_status`
(Drake's `PandaStatusSender`) every `lcm.status_period` on `lcm.status_channel` and follows the
`lcmt_panda_command` (position and velocity) it receives on `lcm.command_channel`; the controller reads
the statuses, runs the scenario's law on them and publishes its desired state as commands (Drake's
`PandaCommandSender`) every control period. `{arm}` in a channel name is LEFT or RIGHT; the Panda
pair's real arms speak the same messages (drake-franka-driver), on the channels the scenario names.

Written here, because Drake's receivers have none of it: `StatusInput` and `CommandInput` check each
message (its joint count, finite values) and how old the newest one is. A controller without a valid
status for `lcm.status_timeout` commands its arms to hold where they were last seen; a driver
without a valid command for `lcm.command_timeout` holds its arms where they are. Each says so once on
stderr. Nothing of a refused message reaches the law or the PIDs."""

from __future__ import annotations

import math
import struct
import sys
import time

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status
from pydrake.common.value import AbstractValue
from pydrake.geometry import SceneGraph
from pydrake.manipulation import PandaCommandSender, PandaControlMode, PandaStatusSender
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, MatrixGain
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from diagrams.scenario import Scenario
from diagrams.station import DualArmStation, add_dual_arm_station, initial_positions, load_dual_arm, selection

POSITION_AND_VELOCITY = PandaControlMode.kPosition | PandaControlMode.kVelocity
STATUS_LEAD = 5e-5  # [s] the statuses are last read this long before each law update
PUBLISH_DELAY = 1e-4  # [s] each command is published this long after the law's update (a publish event at
# the update's own time would be handled before it, carrying the previous period's command)


def received(lcm_type):
    """`lcm_type` (an lcm-gen Python message class) as the value a Python LcmSubscriberSystem holds:
    each message is decoded once, into a new object that nothing writes to, so its copies can share it.
    The framework copies abstract values while it steps (Python's deepcopy, for a Python value: 0.17 ms
    for one `lcmt_panda_status` of 7 joints; a profile counted six a step with two arms, most of the
    controller's step); a received message is copied as a reference instead."""

    class Received(lcm_type):
        __slots__ = ()

        @staticmethod
        def decode(data):
            message = lcm_type.decode(data)
            message.__class__ = Received
            return message

        def __copy__(self):
            return self

        def __deepcopy__(self, memo):
            return self

    Received.__name__ = Received.__qualname__ = f"Received_{lcm_type.__name__}"
    return Received


def channel(pattern: str, arm: str) -> str:
    return pattern.format(arm=arm.upper())


def _valid(q, v, n: int) -> bool:
    return len(q) == n and len(v) == n and all(math.isfinite(x) for x in q) and all(math.isfinite(x) for x in v)


class CommandInput(LeafSystem):
    """The driver's side: both arms' `lcmt_panda_command` messages → the station's desired state.

    .. pydrake_system::

        name: CommandInput
        input_ports:
        - command_left
        - command_right
        - state
        output_ports:
        - desired_state

    Every `period`: a new, valid message (its utime changed; n positions and n velocities, finite)
    sets that arm's target; none for `timeout`, or a refused one, holds the arm at its position then
    (zero velocity). Before any command the arms hold their start. Joints of neither arm stay at q0.
    State: the desired state, then per arm [last utime, time of the last valid command, holding,
    refused messages]."""

    def __init__(self, arms, q0, period: float, timeout: float):
        super().__init__()
        self._arms, self._timeout = tuple(arms), float(timeout)
        nq = len(q0)
        self._nq = nq
        self._inputs = [self.DeclareAbstractInputPort(f"command_{a.name}", AbstractValue.Make(lcmt_panda_command()))
                        for a in self._arms]
        self._state_port = self.DeclareVectorInputPort("state", 2 * nq)
        x0 = np.r_[np.asarray(q0, dtype=float), np.zeros(nq), np.tile([-1.0, 0.0, 1.0, 0.0], len(self._arms))]
        self._x = self.DeclareDiscreteState(BasicVector(x0))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period, offset_sec=0.0, update=self._update)
        self.DeclareVectorOutputPort("desired_state", 2 * nq, self._output)

    def _output(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._x).get_value()[:2 * self._nq])

    def counts(self, context) -> dict:
        """Per arm: commands refused, and whether it holds now (no valid command for the timeout)."""
        x = self.GetMyContextFromRoot(context).get_discrete_state(self._x).get_value()
        return {a.name: {"refused": int(x[2 * self._nq + 4 * k + 3]), "holding": bool(x[2 * self._nq + 4 * k + 2])}
                for k, a in enumerate(self._arms)}

    def _update(self, context, discrete_state):
        x = discrete_state.get_mutable_value(self._x)
        nq, t = self._nq, context.get_time()
        measured = self._state_port.Eval(context)[:nq]
        for k, (arm, port) in enumerate(zip(self._arms, self._inputs)):
            s = 2 * nq + 4 * k  # [last utime, time of the last valid command, holding, refused]
            msg = port.Eval(context)
            fresh = msg.utime != x[s] and (msg.num_joint_position or msg.num_joint_velocity)
            if fresh:
                x[s] = msg.utime
                if _valid(msg.joint_position, msg.joint_velocity, len(arm.q_indices)):
                    x[arm.q_indices] = msg.joint_position
                    x[nq + np.asarray(arm.v_indices)] = msg.joint_velocity
                    x[s + 1], x[s + 2] = t, 0.0
                    continue
                x[s + 3] += 1.0
                _say(f"driver: refused a command for the {arm.name} arm (joint count or values); holding it")
            if x[s + 2] == 0.0 and (fresh or t - x[s + 1] > self._timeout):
                x[arm.q_indices] = measured[arm.q_indices]
                x[nq + np.asarray(arm.v_indices)] = 0.0
                x[s + 2] = 1.0
                if not fresh:
                    _say(f"driver: no command for the {arm.name} arm for {self._timeout * 1e3:.0f} ms; holding it")


class StatusInput(LeafSystem):
    """The controller's side: both arms' `lcmt_panda_status` messages → the estimated state [q; v]
    (the plant's order; joints of neither arm at q0) and whether it can be trusted.

    .. pydrake_system::

        name: StatusInput
        input_ports:
        - status_left
        - status_right
        output_ports:
        - estimated_state
        - healthy

    Every `period` (at `offset`): a new message (utime changed) that is valid (n positions and
    velocities, finite) updates its arm; a refused one is counted and ignored; an update that finds
    no new message is stale (it reads at the driver's rate: a late or lost status).
    `healthy` is 1 while every arm has had a valid status within `timeout`. State: the estimated
    state, healthy, then per arm [last utime, time of the last valid status, received, stale,
    refused]."""

    def __init__(self, arms, q0, period: float, timeout: float, offset: float = 0.0):
        super().__init__()
        self._arms, self._timeout = tuple(arms), float(timeout)
        nq = len(q0)
        self._nq = nq
        self._inputs = [self.DeclareAbstractInputPort(f"status_{a.name}", AbstractValue.Make(lcmt_panda_status()))
                        for a in self._arms]
        x0 = np.r_[np.asarray(q0, dtype=float), np.zeros(nq), 0.0, np.tile([-1.0, -math.inf, 0.0, 0.0, 0.0],
                                                                            len(self._arms))]
        self._x = self.DeclareDiscreteState(BasicVector(x0))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period, offset_sec=offset, update=self._update)
        self.DeclareVectorOutputPort("estimated_state", 2 * nq, self._estimated)
        self.DeclareVectorOutputPort("healthy", 1, self._healthy)

    def _estimated(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._x).get_value()[:2 * self._nq])

    def _healthy(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._x).get_value()[2 * self._nq:2 * self._nq + 1])

    def _update(self, context, discrete_state):
        x = discrete_state.get_mutable_value(self._x)
        nq, t = self._nq, context.get_time()
        ok = True
        for k, (arm, port) in enumerate(zip(self._arms, self._inputs)):
            s = 2 * nq + 1 + 5 * k
            msg = port.Eval(context)
            if msg.utime == x[s] or not msg.num_joints:
                x[s + 3] += 1.0
            else:
                x[s] = msg.utime
                if _valid(msg.joint_position, msg.joint_velocity, len(arm.q_indices)):
                    x[arm.q_indices] = msg.joint_position
                    x[nq + np.asarray(arm.v_indices)] = msg.joint_velocity
                    x[s + 1] = t
                    x[s + 2] += 1.0
                else:
                    x[s + 4] += 1.0
            ok = ok and t - x[s + 1] <= self._timeout
        if x[2 * nq] > 0.0 and not ok:
            _say(f"control: no valid status for {self._timeout * 1e3:.0f} ms; commanding the arms to hold")
        x[2 * nq] = 1.0 if ok else 0.0

    def last_utimes(self, context) -> list:
        """Per arm, the utime of the newest status taken in (-1 before any)."""
        x = self.GetMyContextFromRoot(context).get_discrete_state(self._x).get_value()
        return [int(x[2 * self._nq + 1 + 5 * k]) for k in range(len(self._arms))]

    def counts(self, context) -> dict:
        """Per arm: valid statuses received, updates that found none new (stale) and refused ones."""
        x = self.GetMyContextFromRoot(context).get_discrete_state(self._x).get_value()
        out = {}
        for k, arm in enumerate(self._arms):
            s = 2 * self._nq + 1 + 5 * k
            out[arm.name] = {"received": int(x[s + 2]), "stale": int(x[s + 3]), "refused": int(x[s + 4])}
        return out


class CommandGate(LeafSystem):
    """The law's desired state while the statuses are healthy; else each arm held where it was last
    seen (zero velocity).

    .. pydrake_system::

        name: CommandGate
        input_ports:
        - desired_state
        - estimated_state
        - healthy
        output_ports:
        - command
    """

    def __init__(self, n: int):
        super().__init__()
        self._n = n
        self._desired = self.DeclareVectorInputPort("desired_state", 2 * n)
        self._estimated = self.DeclareVectorInputPort("estimated_state", 2 * n)
        self._healthy = self.DeclareVectorInputPort("healthy", 1)
        self.DeclareVectorOutputPort("command", 2 * n, self._calc)

    def _calc(self, context, output):
        if self._healthy.Eval(context)[0] > 0.0:
            output.SetFromVector(self._desired.Eval(context))
        else:
            held = self._estimated.Eval(context).copy()
            held[self._n:] = 0.0
            output.SetFromVector(held)


_said: set = set()


def _say(line: str) -> None:
    """Once per process and line, on stderr."""
    if line not in _said:
        _said.add(line)
        print(line, file=sys.stderr, flush=True)


def build_driver(builder: DiagramBuilder, scenario: Scenario, lcm) -> DualArmStation:
    """The robot: the station, publishing each arm's status and following the commands it receives
    (its `command_input`, the CommandInput)."""
    station = add_dual_arm_station(builder, scenario)
    P = scenario.lcm
    nq, nv = station.plant.num_positions(), station.plant.num_velocities()
    commands = builder.AddNamedSystem("command_input", CommandInput(station.arms, station.q0, P.status_period,
                                                                    P.command_timeout))
    builder.Connect(station.state_output, commands.GetInputPort("state"))
    builder.Connect(commands.get_output_port(), station.desired_state_input)
    desired = station.diagram.GetOutputPort("desired_state")
    for arm in station.arms:
        n = len(arm.q_indices)
        sub = builder.AddNamedSystem(f"command_subscriber_{arm.name}", LcmSubscriberSystem.Make(
            channel(P.command_channel, arm.name), received(lcmt_panda_command), lcm))
        builder.Connect(sub.get_output_port(), commands.GetInputPort(f"command_{arm.name}"))
        sender = builder.AddNamedSystem(f"status_sender_{arm.name}", PandaStatusSender(n))
        for port, source, rows in (("position_measured", station.state_output, arm.q_indices),
                                   ("velocity_measured", station.state_output, nq + np.asarray(arm.v_indices)),
                                   ("position_commanded", desired, arm.q_indices),
                                   ("velocity_commanded", desired, nq + np.asarray(arm.v_indices))):
            pick = builder.AddSystem(MatrixGain(selection(rows, nq + nv)))
            builder.Connect(source, pick.get_input_port())
            builder.Connect(pick.get_output_port(), sender.GetInputPort(port))
        zeros = builder.AddSystem(ConstantVectorSource(np.zeros(n)))
        for port in ("acceleration_commanded", "torque_commanded", "torque_measured", "torque_external"):
            builder.Connect(zeros.get_output_port(), sender.GetInputPort(port))
        pub = builder.AddNamedSystem(f"status_publisher_{arm.name}", LcmPublisherSystem.Make(
            channel(P.status_channel, arm.name), lcmt_panda_status, lcm, publish_period=P.status_period,
            use_cpp_serializer=True))
        builder.Connect(sender.get_output_port(), pub.get_input_port())
    station.command_input = commands
    return station


class LcmController:
    """What `build_control` made: the model plant and its SceneGraph, the arms, the law and the
    systems around it."""

    def __init__(self, **parts):
        self.__dict__.update(parts)


def build_control(builder: DiagramBuilder, scenario: Scenario, lcm) -> LcmController:
    """The controller: statuses in, the scenario's law on them, commands out. A model of the robot
    (a MultibodyPlant that is never simulated, with its SceneGraph posed from the received state)
    gives the law its kinematics and SceneGraph's distances."""
    from diagrams.controllers import _make_law, controller_outputs, filtered
    from systems.clearance_monitor import ArmClearanceMonitor
    P = scenario.lcm
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    plant = MultibodyPlant(scenario.plant_config.time_step)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    arms = load_dual_arm(plant, scene_graph, scenario)
    q0 = initial_positions(plant, arms, scenario)
    nq, nv = plant.num_positions(), plant.num_velocities()
    # The statuses are read at the driver's rate, the last read STATUS_LEAD before each law update: the
    # law sees a status at most a status period (and STATUS_LEAD) old.
    statuses = builder.AddNamedSystem("status_input", StatusInput(
        arms, q0, P.status_period, P.status_timeout, offset=P.status_period - STATUS_LEAD))
    for arm in arms:
        sub = builder.AddNamedSystem(f"status_subscriber_{arm.name}", LcmSubscriberSystem.Make(
            channel(P.status_channel, arm.name), received(lcmt_panda_status), lcm))
        builder.Connect(sub.get_output_port(), statuses.GetInputPort(f"status_{arm.name}"))
    to_pose = builder.AddNamedSystem("to_pose", MultibodyPositionToGeometryPose(plant, input_multibody_state=True))
    builder.Connect(statuses.GetOutputPort("estimated_state"), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
    model = DualArmStation(diagram=None, plant=plant, scene_graph=scene_graph, arms=arms, q0=q0,
                           pid_inertia=np.zeros(nv), pid_gain_scale={})
    law = builder.AddNamedSystem(scenario.method, _make_law(model, scenario, goal_q=None, planner_worker=True))
    law.compile_kernels()
    builder.Connect(statuses.GetOutputPort("estimated_state"), law.GetInputPort("estimated_state"))
    builder.Connect(scene_graph.get_query_output_port(), law.GetInputPort("query_object"))
    gate = builder.AddNamedSystem("command_gate", CommandGate(nq))
    builder.Connect(controller_outputs(builder, law)["desired_state"], gate.GetInputPort("desired_state"))
    builder.Connect(statuses.GetOutputPort("estimated_state"), gate.GetInputPort("estimated_state"))
    builder.Connect(statuses.GetOutputPort("healthy"), gate.GetInputPort("healthy"))
    command = filtered(builder, model, scenario, gate.get_output_port(), offset=PUBLISH_DELAY / 2)  # a hold too
    for arm in arms:
        n = len(arm.q_indices)
        sender = builder.AddNamedSystem(f"command_sender_{arm.name}", PandaCommandSender(n, POSITION_AND_VELOCITY))
        for port, rows in (("position", arm.q_indices), ("velocity", nq + np.asarray(arm.v_indices))):
            pick = builder.AddSystem(MatrixGain(selection(rows, nq + nv)))
            builder.Connect(command, pick.get_input_port())
            builder.Connect(pick.get_output_port(), sender.GetInputPort(port))
        pub = builder.AddNamedSystem(f"command_publisher_{arm.name}", LcmPublisherSystem.Make(
            channel(P.command_channel, arm.name), lcmt_panda_command, lcm, publish_period=scenario.control_period,
            publish_offset=PUBLISH_DELAY, use_cpp_serializer=True))  # just after the update it carries
        builder.Connect(sender.get_output_port(), pub.get_input_port())
    monitor = builder.AddNamedSystem("clearance_monitor", ArmClearanceMonitor(scene_graph.model_inspector()))
    builder.Connect(scene_graph.get_query_output_port(), monitor.get_input_port())
    loggers = {"state": LogVectorOutput(statuses.GetOutputPort("estimated_state"), builder, scenario.control_period),
               "min_distance": LogVectorOutput(monitor.get_output_port(), builder, scenario.control_period),
               "healthy": LogVectorOutput(statuses.GetOutputPort("healthy"), builder, scenario.control_period)}
    return LcmController(plant=plant, scene_graph=scene_graph, arms=arms, q0=q0, law=law, statuses=statuses,
                         gate=gate, loggers=loggers)


def control_metrics(controller: LcmController, root_context, scenario: Scenario) -> dict:
    """What the controller can tell of the run from the statuses it received: the least clearance
    (SceneGraph's, on the received state), each arm's final goal error, whether and when it reached,
    the statuses received, lost and refused, how long it held, and what the law reports of itself
    (vp_apf_plus: its planner's, `VpApfPlusController.summary`)."""
    t = controller.loggers["state"].FindLog(root_context).sample_times()
    x = controller.loggers["state"].FindLog(root_context).data()
    d = controller.loggers["min_distance"].FindLog(root_context).data()[0]
    healthy = controller.loggers["healthy"].FindLog(root_context).data()[0]
    plant, ctx = controller.plant, controller.plant.CreateDefaultContext()
    goals = {"left": np.asarray(scenario.goal_left), "right": np.asarray(scenario.goal_right)}
    err = {a.name: [] for a in controller.arms}
    for k in range(x.shape[1]):
        plant.SetPositions(ctx, x[:plant.num_positions(), k])
        for a in controller.arms:
            err[a.name].append(float(np.linalg.norm(a.ee_frame.CalcPoseInWorld(ctx).translation() - goals[a.name])))
    seen = healthy > 0.0
    reached, time_to_goal = {}, {}
    for name, e in err.items():
        e = np.asarray(e)
        reached[name] = bool(seen.any() and e[-1] < scenario.goal_tolerance)
        inside = np.flatnonzero((e < scenario.goal_tolerance) & seen)
        time_to_goal[name] = round(float(t[inside[0]]), 3) if reached[name] and len(inside) else None
    return {"method": scenario.method, "sim_time_s": round(float(t[-1]), 6),
            "min_distance_m": round(float(d[seen].min()), 6) if seen.any() else None,
            "safety_distance_m": scenario.safety_distance,
            "goal_error_m": {n: round(e[-1], 6) for n, e in err.items()}, "reached": reached,
            "time_to_goal_s": time_to_goal, "statuses": controller.statuses.counts(root_context),
            "held_s": round(float((~seen).sum() * scenario.control_period), 3),
            **(controller.law.summary(root_context) if hasattr(controller.law, "summary") else {})}


class MessageMeter:
    """What a process saw of the bus, kept outside its diagram (no System holds it): for each arm, the
    wall-clock time at which each message on its channel (`channels`: arm name → channel) was first
    dispatched to this process, by its utime (the first field of every lcmt_panda_* message), and,
    where `watch_publishes` fills `published`, the wall-clock time of each command publish with the
    statuses it was computed from."""

    def __init__(self, lcm, channels: dict):
        self.arrivals = {arm: {} for arm in channels}
        self.published = {}  # control step -> (wall time, the utime of each arm's status used)
        self._heard = {arm: 0 for arm in channels}  # messages dispatched, per arm
        self._taken = dict(self._heard)  # `heard` at the last `take_fresh`
        for arm, ch in channels.items():
            lcm.Subscribe(ch, lambda data, arm=arm: self._arrived(arm, data))

    def _arrived(self, arm: str, data: bytes) -> None:
        self.arrivals[arm].setdefault(struct.unpack_from(">q", data, 8)[0], time.perf_counter())
        self._heard[arm] += 1

    def take_fresh(self) -> bool:
        """Whether every arm's channel has dispatched a message since the last call that returned
        True (the controller's step is then due: `advance_paced`'s `fresh`)."""
        if any(self._heard[a] == self._taken[a] for a in self._heard):
            return False
        self._taken = dict(self._heard)
        return True

    def lost(self, period: float) -> dict:
        """Per arm: the messages missing between its first and its last (utimes every `period`)."""
        out = {}
        for arm, seen in self.arrivals.items():
            u = sorted(seen)
            out[arm] = 0 if len(u) < 2 else max(round((u[-1] - u[0]) * 1e-6 / period) + 1 - len(u), 0)
        return out

    def watch_publishes(self, simulator, statuses: "StatusInput", period: float) -> None:
        """Record, after each Simulator step that ends at a command publish (PUBLISH_DELAY after a
        control update), the wall-clock time and the statuses (`statuses`, this meter's arms in
        order) the command was computed from."""
        from pydrake.systems.framework import EventStatus

        def monitor(root):
            k = (root.get_time() - PUBLISH_DELAY) / period
            if k > -0.5 and abs(k - round(k)) < 1e-6 and round(k) not in self.published:
                self.published[round(k)] = (time.perf_counter(), statuses.last_utimes(root))
            return EventStatus.Succeeded()

        simulator.set_monitor(monitor)

    def latency_ms(self) -> dict | None:
        """End-to-end latency: from the dispatch of a status to the publish of the command computed
        from it (the older of the two arms' statuses), median / p99 / max [ms]; None without any."""
        lat = []
        for wall, utimes in self.published.values():
            seen = [arrivals.get(u) for arrivals, u in zip(self.arrivals.values(), utimes)]
            if all(s is not None for s in seen):
                lat.append(wall - min(seen))
        if not lat:
            return None
        lat = np.asarray(lat) * 1e3
        return {"median": round(float(np.median(lat)), 3), "p99": round(float(np.percentile(lat, 99)), 3),
                "max": round(float(lat.max()), 3), "commands": len(lat)}


def _dispatch_until(lcm, deadline: float, done=None) -> None:
    """Handle `lcm`'s messages as they arrive until the wall clock reaches `deadline`, or until
    `done()` (where given) says so."""
    while (remaining := deadline - time.perf_counter()) > 0.0:
        if done is not None and done():
            return
        if remaining > 1e-3:
            lcm.HandleSubscriptions(int(remaining * 1e3))  # returns at the first message
        else:
            lcm.HandleSubscriptions(0)
            time.sleep(min(remaining, 5e-5))


def advance_paced(simulator, lcm, duration: float, period: float, *, after: float = 0.0, fresh=None) -> None:
    """Advance `simulator` to `duration` at real-time rate 1.0, dispatching `lcm`'s messages while it
    waits. Drake's own pacing (`set_target_realtime_rate`) sleeps between steps, so a message that
    arrives during a sleep waits for the step after the next; here every `period`, the simulator
    waits (handling each message as it arrives) until the period's instant by the wall clock, then
    runs to `after` it (the controller: the statuses read, the law's update and the
    command published, at once).

    With `fresh` (a callable: whether a new status of every arm has arrived since the last step,
    `MessageMeter.take_fresh`) the steps follow the robot's statuses instead, as a robot's control
    callback runs on each state it receives: a step runs as soon as its statuses are in, within a
    period either side of its instant by the wall clock (never sooner, whatever arrives; never later
    without them: a silent robot, and the controller's timeout holds), so that a command is computed
    from a status that has just arrived, not from one that waited up to a period for the
    controller's own clock."""
    start = time.perf_counter()
    k = round(simulator.get_context().get_time() / period)
    window = period if fresh is not None else 0.0
    while simulator.get_context().get_time() < duration - 1e-12:
        k += 1
        instant = start + k * period
        _dispatch_until(lcm, instant - window)
        if fresh is not None:
            _dispatch_until(lcm, instant + window, fresh)
        simulator.AdvanceTo(min(k * period + after, duration))
