"""Build and run one closed-loop simulation of a scenario: station + controller (+ Meshcat)."""

from __future__ import annotations

import contextlib
import gc
import os
import resource
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from diagrams.controllers import add_controller
from diagrams.metrics import compute_metrics
from diagrams.realtime import control_cpu, paced_loop
from diagrams.scenario import Scenario, ScenarioError, SimulationError
from diagrams.station import DualArmStation, add_dual_arm_station


@contextlib.contextmanager
def _quiet_c_stdout():
    """OSQP (inside DifferentialInverseKinematicsSystem) prints 'Polishing not needed ...' to the C
    stdout on every solve; silence file descriptor 1 while simulating (Drake logs go to stderr)."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def solve_goal_ik(plant, arm, goal, q_seed, rng, tries: int = 12, tol: float = 1e-4):
    """Joint angles of `arm` that put its end-effector on `goal` (Drake's InverseKinematics), or None.

    Only this arm's joints move; the first try starts from q_seed, later ones from random angles.
    """
    for k in range(tries):
        ik = InverseKinematics(plant)
        ik.AddPositionConstraint(arm.ee_frame, np.zeros(3), plant.world_frame(),
                                 np.asarray(goal) - tol, np.asarray(goal) + tol)
        q_guess = np.array(q_seed, dtype=float)
        if k > 0:
            q_guess[arm.q_indices] = rng.uniform(arm.q_lower, arm.q_upper)
        others = np.setdiff1d(np.arange(plant.num_positions()), arm.q_indices)
        prog = ik.prog()
        prog.AddBoundingBoxConstraint(q_guess[others], q_guess[others], ik.q()[others])
        prog.AddQuadraticErrorCost(np.eye(len(arm.q_indices)), q_seed[arm.q_indices], ik.q()[arm.q_indices])
        prog.SetInitialGuess(ik.q(), q_guess)
        result = Solve(prog)
        if result.is_success():
            return result.GetSolution(ik.q())[arm.q_indices]
    return None


def solve_goals_ik(plant, arms, q0, goals, seed: int) -> dict:
    """Per arm, the IK solution for its goal (None where out of reach), from seed q0 and a generator
    seeded with `seed`: the one goal IK of the project (the runs' check and the benchmark's)."""
    rng = np.random.default_rng(seed)
    return {arm.name: solve_goal_ik(plant, arm, goal, q0, rng) for arm, goal in zip(arms, goals)}


def check_goals(station: DualArmStation, scenario: Scenario) -> dict:
    """Raise ScenarioError for a goal that no joint configuration reaches; return the IK solutions."""
    goals = (scenario.goal_left, scenario.goal_right)
    solutions = solve_goals_ik(station.plant, station.arms, station.q0, goals, scenario.seed)
    for arm, goal in zip(station.arms, goals):
        if solutions[arm.name] is None:
            raise ScenarioError(f"goal_{arm.name} {list(goal)} is out of reach of the {arm.name} arm")
    return solutions


def thread_switches(before, after) -> dict:
    """What took the run's thread off the CPU between two `getrusage(RUSAGE_THREAD)` readings:
    `waited`, the times it gave the CPU up to wait (voluntary switches: a sleep, a lock, a page read
    from disk), and `preempted`, the times the scheduler took it off (involuntary switches). Time
    stolen by a hypervisor is neither: it shows only as an update's wall time above its CPU time."""
    return {"waited": after.ru_nvcsw - before.ru_nvcsw, "preempted": after.ru_nivcsw - before.ru_nivcsw}


@dataclass
class Simulation:
    scenario: Scenario
    station: DualArmStation
    controller: object
    diagram: object
    simulator: Simulator
    visualizer: object = None
    _ee: dict = field(default=None, init=False, repr=False)  # `ee_positions`, once per run
    paced_on: dict = field(default=None, init=False)  # a paced run's CPU and scheduler (`paced_loop`)
    switches: dict = field(default=None, init=False)  # the run's thread leaving the CPU (`thread_switches`)

    def run(self, duration: float | None = None) -> dict:
        """Advance to `duration` (the scenario's by default) and return the run's metrics."""
        duration = self.scenario.duration if duration is None else duration
        self._ee = None
        if self.visualizer is not None:
            self.visualizer.StartRecording(False)
        with _quiet_c_stdout():
            paced = self.scenario.simulator_config.target_realtime_rate > 0.0
            if paced:  # what exists now is never collected during the run: no collector pause on its clock
                gc.collect()
                gc.freeze()
            try:
                # Paced: on a CPU of its own at a real-time priority where granted (`diagrams.realtime`).
                with paced_loop(control_cpu()) if paced else contextlib.nullcontext() as self.paced_on:
                    self.simulator.Initialize()
                    before = resource.getrusage(resource.RUSAGE_THREAD)
                    t0 = time.perf_counter()
                    self.simulator.AdvanceTo(duration)
                    self.switches = thread_switches(before, resource.getrusage(resource.RUSAGE_THREAD))
            except RuntimeError as e:
                raise SimulationError(self._failure(e)) from None
            finally:
                if paced:
                    gc.unfreeze()
            wall = time.perf_counter() - t0
        if self.visualizer is not None:
            self.visualizer.StopRecording()
            self.visualizer.PublishRecording()
        return compute_metrics(self, wall, duration)

    def _failure(self, e: RuntimeError) -> str:
        """One line for a run that Drake stopped: the time, the failing geometry pairs if a distance
        query is what failed, and Drake's message."""
        from systems.clearance_monitor import candidate_pairs, failing_pairs
        ctx = self.simulator.get_context()
        lines = [x.strip() for x in str(e).strip().splitlines() if x.strip()]
        where = f"the run failed at t = {ctx.get_time():.4f} s"
        sg = self.station.scene_graph
        try:
            query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
            inspector = sg.model_inspector()
            bad = failing_pairs(query, inspector, candidate_pairs(inspector))
        except RuntimeError:
            bad = []
        if bad:
            where += f" (SceneGraph's signed distance fails for {', '.join(bad)})"
        return f"{where}: {lines[-1] if lines else type(e).__name__}"

    def close(self) -> None:
        """Free this run's diagram now; the Simulation cannot be used afterwards (its logs included).

        pydrake 1.51 never frees a diagram that holds a Python LeafSystem (Drake issues 22515 and
        23161): the C++ system holds its Python object, whose ref-cycle peers (pydrake's
        `_pydrake_internal_ref_cycle_peers`) hold the builder and the diagram, a cycle through C++ that
        Python's garbage collector cannot see; and the Python object of a system whose callbacks are
        its own bound methods outlives the diagram. Each build would keep its plant, SceneGraph, laws,
        planners and collision checkers: 2–3 MB (`tests/test_memory.py`). Once the run is over nothing
        calls into those systems again, so here every system's peers are cleared (the collector then
        frees the diagram) and our own systems' attributes are dropped (what an outliving Python
        object still holds: the laws' scratch contexts and chains, the planner's collision checker).
        Where pydrake changes this, the loop finds no peers and the bench's worker recycling still
        bounds the memory."""
        if self.diagram is None:
            return
        for system in _all_systems(self.diagram):
            attributes = getattr(system, "__dict__", None)
            if attributes is None:
                continue
            if hasattr(system, "close_worker"):  # vp_apf_plus's planner process
                system.close_worker()
            release_ref_cycle_peers(system)
            if not type(system).__module__.startswith("pydrake"):  # ours: a Python LeafSystem
                attributes.clear()
        self.simulator = self.diagram = self.controller = self.station = self.visualizer = self._ee = None

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def logs(self) -> dict:
        ctx = self.simulator.get_context()
        return {k: lg.FindLog(ctx) for k, lg in self.station.loggers.items()}

    def ee_positions(self) -> dict:
        """{arm name: (N, 3)} end-effector positions [m] at every logged state sample of the run
        (`metrics.ee_positions`), computed once after the run: the metrics and the benchmark's record
        both read them."""
        if self._ee is None:
            from diagrams.metrics import ee_positions
            x = self.logs()["state"].data()
            self._ee = ee_positions(self.station.plant, self.station.arms, x[:self.station.plant.num_positions()])
        return self._ee


# pydrake's private name for what a system added to a builder keeps alive (pydrake 1.51,
# bindings/pydrake/common/ref_cycle_pybind.h): the one private pydrake name this project uses, here
# alone; tests/test_memory.py fails at once if pydrake renames it.
PYDRAKE_REF_CYCLE_PEERS = "_pydrake_internal_ref_cycle_peers"


def _all_systems(diagram):
    """Every system of `diagram`, those of its sub-diagrams (the station) included, and the diagrams."""
    from pydrake.systems.framework import Diagram
    for system in diagram.GetSystems():
        yield system
        if isinstance(system, Diagram):
            yield from _all_systems(system)


def ref_cycle_peers(system):
    """The set of objects pydrake keeps alive with `system` (its ref-cycle peers), or None."""
    peers = getattr(system, "__dict__", {}).get(PYDRAKE_REF_CYCLE_PEERS)
    return peers if isinstance(peers, set) else None


def release_ref_cycle_peers(system) -> None:
    """Drop `system`'s ref-cycle peers, so that Python's collector can free its diagram once nothing
    else refers to it (`Simulation.close`)."""
    peers = ref_cycle_peers(system)
    if peers is not None:
        peers.clear()


def build_simulation(scenario: Scenario, meshcat=None, check_reach: bool = True, goals_input: bool = False) -> Simulation:
    """The whole diagram for `scenario.method`, with a simulator ready to run (`goals_input`: the
    law gets a `goals` input port, left unconnected for the caller to fix or connect)."""
    builder = DiagramBuilder()
    station = add_dual_arm_station(builder, scenario)
    goal_q = check_goals(station, scenario) if check_reach else None
    controller = add_controller(builder, station, scenario, goal_q, goals_input=goals_input)
    visualizer = None
    if meshcat is not None:
        from diagrams.replay import add_replay
        visualizer = add_replay(builder, station, scenario, meshcat)
    if scenario.simulator_config.target_realtime_rate > 0.0:  # paced by the wall clock: how late it runs
        from systems.realtime_monitor import RealtimeMonitor
        station.realtime_monitor = builder.AddNamedSystem("realtime_monitor", RealtimeMonitor(scenario.control_period))
    sim = assemble(builder, station, scenario, controller, visualizer)
    refuse_overlapping_start(sim)
    return sim


def run(scenario: Scenario, *, meshcat=None, duration: float | None = None, check_reach: bool = True, then=None):
    """Build `scenario`'s diagram (`build_simulation`), simulate it and return the run's metrics: the
    one way a run is made (the command line's run and compare, the bench and perf call it). `then(sim,
    metrics)`, where given, is called with the finished Simulation before its diagram is freed (the
    caller's plots, traces or records) and `run` returns what it returns instead."""
    with build_simulation(scenario, meshcat=meshcat, check_reach=check_reach) as sim:
        metrics = sim.run(duration)
        return metrics if then is None else then(sim, metrics)


def refuse_overlapping_start(sim: "Simulation") -> None:
    """A start with the arms' geometries overlapping (SceneGraph's signed distance below 0) is refused
    before the run, naming the deepest pair: the plant would push the links apart with contact forces
    no law commands. A start inside d that does not overlap runs (the laws are then asked not to come
    closer)."""
    station = sim.station
    plant, inspector = station.plant, station.scene_graph.model_inspector()
    sg_ctx = station.scene_graph.GetMyContextFromRoot(sim.simulator.get_context())
    try:
        pairs = station.scene_graph.get_query_output_port().Eval(sg_ctx).ComputeSignedDistancePairwiseClosestPoints(0.0)
    except RuntimeError:
        return  # FCL cannot answer at this pose (touching coplanar capsules): the run's monitor handles it
    arm_of = {b: a.name for a in station.arms for b in a.body_indices}

    def arm(gid):
        return arm_of.get(plant.GetBodyFromFrameId(inspector.GetFrameId(gid)).index())

    overlapping = [p for p in pairs if p.distance < 0.0 and arm(p.id_A) and arm(p.id_B) and arm(p.id_A) != arm(p.id_B)]
    if overlapping:
        worst = min(overlapping, key=lambda p: p.distance)
        raise ScenarioError(f"the arms overlap at the start: {inspector.GetName(worst.id_A)} and "
                            f"{inspector.GetName(worst.id_B)} are {-worst.distance:.4f} m deep into each other "
                            "(change q0_left or q0_right)")


def assemble(builder, station: DualArmStation, scenario: Scenario, controller=None, visualizer=None) -> Simulation:
    """Build the diagram, give it the scenario's simulator configuration and start the plant at q0."""
    diagram = builder.Build()
    simulator = Simulator(diagram)
    try:
        ApplySimulatorConfig(scenario.simulator_config, simulator)
    except (RuntimeError, ValueError) as e:  # an integration scheme Drake does not know, or cannot run so
        raise ScenarioError(f"simulator_config: {str(e).strip().splitlines()[0]}") from None
    plant_ctx = station.plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    station.plant.SetPositions(plant_ctx, station.q0)
    return Simulation(scenario, station, controller, diagram, simulator, visualizer)


def build_replay(scenario: Scenario, times: np.ndarray, desired: np.ndarray) -> Simulation:
    """The station alone following a recorded desired state (e.g. a law's `desired` log), through
    Drake's C++ TrajectorySource (zero-order hold): what the plant costs for that motion, with no
    law in the loop (`perf` uses it to split a closed loop's wall time)."""
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial
    builder = DiagramBuilder()
    station = add_dual_arm_station(builder, scenario)
    source = builder.AddNamedSystem("replay", TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, desired)))
    builder.Connect(source.get_output_port(), station.desired_state_input)
    return assemble(builder, station, scenario)
