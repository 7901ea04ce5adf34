"""The `Scenario` dataclass and its YAML loader (`pydrake.common.yaml.yaml_load_typed`).

A scenario file holds any subset of the fields below; the rest keep their defaults. Built-in
scenarios live in `models/scenarios/NAME.yaml`; `run_sim.py --scenario-file PATH` loads a user's own.
"""


import dataclasses
import difflib
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig

from systems.apf_params import DiffIkParams, TApfParams, VpApfParams, VpApfPlusParams

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "models" / "scenarios"
# The longest run a scenario may ask for: a 1e-7 s control period would otherwise run for hours.
MAX_UPDATES, MAX_STEPS = 10**6, 10**7  # control updates, plant steps
PID_MODES = ("auto", "apparent_inertia", "inverse_dynamics")
METHODS = ("hold", "quintic", "t_apf", "vp_apf", "vp_apf_plus", "diffik_qp")


class ScenarioError(ValueError):
    """A scenario that cannot run: the message names the problem in one line."""


class SimulationError(RuntimeError):
    """A run that Drake could not finish: the message says when and why, in one line."""


@dataclass
class PidParams:
    """Joint PID gains from the mass matrix M at the start pose: k_p = m_i ω², k_d = 2 ζ ω m_i, with
    m_i = c · 1/(M⁻¹)_ii, the joint's apparent inertia when the other joints are free, scaled per arm
    by the largest c ≤ 1 that keeps the discrete loop stable with margin at every sampled pose of the
    arm (`station.pid_inertia_stable_everywhere`; each run's JSON says c as `pid_gain_scale`).

    Args:
        bandwidth: ω [rad/s].
        damping_ratio: ζ [-].
        ki_ratio: k_i = ki_ratio · k_p [1/s] (0 disables the integral term).
        mode: `apparent_inertia` (the gains above, Drake's PidController plus gravity feed-forward),
            `inverse_dynamics` (computed torque, Drake's InverseDynamicsController: k_p = ω², k_d = 2ζω
            on each joint's acceleration), or `auto`: apparent_inertia unless its gain scale c leaves the
            modes a damping ratio ζ √c below 1 (`station.pid_mode`; each run's JSON says which as
            `pid_mode`).
    """

    bandwidth: float = 60.0
    damping_ratio: float = 2.0
    ki_ratio: float = 0.0
    mode: str = "auto"


@dataclass
class Push:
    """An external force on one arm's end-effector (a person, a collision with the world).

    Args:
        arm: left or right.
        force: [N] in the world frame, at the end-effector frame's origin.
        start_s, duration_s: [s], when and how long it acts.
    """

    arm: str = "left"
    force: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    start_s: float = 0.0
    duration_s: float = 0.1


@dataclass
class LcmConfig:
    """How `run_sim.py driver` and `control` talk (`diagrams.lcm_robot`).

    Args:
        url: the LCM bus (udpm on this machine's loopback by default; memq:// within one process).
        status_channel, command_channel: each arm's channels; {arm} is LEFT or RIGHT.
        status_period: [s], how often the driver publishes each arm's status (Franka: 1 kHz).
        status_timeout: [s], the controller commands hold without a valid status this long.
        command_timeout: [s], the driver holds its arms without a valid command this long.
    """

    url: str = "udpm://239.255.76.67:7667?ttl=0"
    status_channel: str = "VP_APF_STATUS_{arm}"
    command_channel: str = "VP_APF_COMMAND_{arm}"
    status_period: float = 0.001
    status_timeout: float = 0.05
    command_timeout: float = 0.05


@dataclass
class Scenario:
    """One simulated task for the dual-arm robot.

    Args:
        description: free text.
        robot: both arms: a robot file (`models.robot`: D-H tables as data; a built-in robot's name, such
            as `ur5e_pair`, or a path), or Drake model directives (or URDF/SDFormat);
            `package://vp_apf_dual_arm/...` is the paper's. A relative path in a scenario file is relative
            to that file's folder.
        left_model, right_model: model-instance names of the two arms in `robot` (one name for both where
            one file holds both arms: then give each arm's end-effector frame).
        ee_frame: name of the end-effector frame in each arm ("body7" of Algorithm 1); empty: the one
            body at the end of each arm's chain (link7 of the paper's arm, link{n+1} of a generated one).
        left_ee_frame, right_ee_frame: one arm's end-effector frame, where the two differ (one file
            holding both arms); empty: `ee_frame`.
        left_base_frame, right_base_frame: the frame each arm starts from: its joints are those between
            it and the end-effector frame, every other moving joint of the robot (fingers, a torso
            joint) is held at its start; empty: the world.
        q0_left, q0_right: initial joint angles [rad].
        goal_left, goal_right: end-effector goals [m] in the robot frame R (= Drake's world frame).
        safety_distance: d [m], the minimum allowed distance between the arms' surfaces.
        goal_tolerance: [m], end-effector to goal distance that counts as reached.
        control_period: [s], period of the controller's discrete update (paper: one iteration).
        duration: [s] of simulated time.
        plant_config: Drake's `MultibodyPlantConfig` (`time_step` [s], the discrete plant's step; the
            contact approximation; `use_sampled_output_ports: false`, so that a law updating at t reads
            the state of t, docs/drake_notes.md).
        simulator_config: Drake's `SimulatorConfig`: explicit Euler at the plant's step (the plant is
            discrete; the integrator only carries the PIDs' error integral, and one derivative
            evaluation per step keeps the PID and gravity ports from being recomputed at every RK
            stage; `tests/test_scenarios.py` checks it against RK3), no real-time pacing.
        method: one of hold, quintic, t_apf, vp_apf, vp_apf_plus, diffik_qp.
        seed: seed of the random disturbance (Algorithm 1) and of anything else random.
        state_delay_s: [s], how late the controller sees the plant's state (a whole number of plant
            steps; Drake's DiscreteTimeDelay on its `estimated_state`): a robot's sensing and
            communication latency. 0: none.
        state_prediction: the controller sees the delayed state predicted forward by state_delay_s
            (q + state_delay_s · v, a MatrixGain); false: the delayed state itself.
        pushes: external forces on the end-effectors during the run (`Push`).
        command_filter: none, or ruckig: every command kept within each joint's position, velocity,
            acceleration and jerk limits (the robot's, where published) before it leaves the
            controller (`systems/command_filter.py`).
        lcm: the LCM bus and channels of `run_sim.py driver` and `control` (`LcmConfig`).
        quintic_move_time: [s], duration of the quintic baseline's move (Figures 6–7).
        pid: joint PID gains.
        vp_apf, t_apf: parameters of the two potential-field laws of the paper.
        vp_apf_plus: parameters of our law on top of VP-APF (`systems/vp_apf_plus.py`).
        diffik_qp: parameters of the QP peer (Drake's DifferentialInverseKinematicsSystem).
    """

    description: str = ""
    robot: str = "package://vp_apf_dual_arm/dual_arm.dmd.yaml"
    left_model: str = "left"
    right_model: str = "right"
    ee_frame: str = ""
    left_ee_frame: str = ""
    right_ee_frame: str = ""
    left_base_frame: str = ""
    right_base_frame: str = ""
    q0_left: list[float] = field(default_factory=lambda: [0.0] * 6)
    q0_right: list[float] = field(default_factory=lambda: [0.0] * 6)
    goal_left: list[float] = field(default_factory=lambda: [0.168, -0.0427, -0.354])
    goal_right: list[float] = field(default_factory=lambda: [0.618, 0.0427, -0.354])
    safety_distance: float = 0.4
    goal_tolerance: float = 0.005
    control_period: float = 0.005
    duration: float = 10.0
    plant_config: MultibodyPlantConfig = field(default_factory=lambda: MultibodyPlantConfig(
        time_step=0.001, discrete_contact_approximation="sap", use_sampled_output_ports=False))
    simulator_config: SimulatorConfig = field(default_factory=lambda: SimulatorConfig(
        integration_scheme="explicit_euler", max_step_size=0.001, use_error_control=False, target_realtime_rate=0.0,
        publish_every_time_step=False))
    method: str = "vp_apf"
    seed: int = 0
    state_delay_s: float = 0.0
    state_prediction: bool = True
    pushes: list[Push] = field(default_factory=list)
    command_filter: str = "none"
    lcm: LcmConfig = field(default_factory=LcmConfig)
    quintic_move_time: float = 5.0
    pid: PidParams = field(default_factory=PidParams)
    vp_apf: VpApfParams = field(default_factory=VpApfParams)
    vp_apf_plus: VpApfPlusParams = field(default_factory=VpApfPlusParams)
    t_apf: TApfParams = field(default_factory=TApfParams)
    diffik_qp: DiffIkParams = field(default_factory=DiffIkParams)


def builtin_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def _first_line(e: Exception) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else type(e).__name__


def _yaml_error(e: Exception) -> str:
    """PyYAML's error in one line: the problem and where (its first line alone is often only "while
    parsing a flow sequence")."""
    problem, mark = getattr(e, "problem", None), getattr(e, "problem_mark", None)
    if not problem:
        return _first_line(e)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    context = getattr(e, "context", None)
    return f"{problem}{where}" + (f" ({context})" if context else "")


class _OnceLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping (YAML keeps the last one
    silently: a block written twice would lose the first one's settings)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:  # the mapping's own keys: a merge (<<: *anchor) may be overridden
            if not (isinstance(key_node, yaml.ScalarNode) and key_node.tag == "tag:yaml.org,2002:str"):
                continue  # a merge key, or a key that is not a name (ours names it, or PyYAML's)
            if key_node.value in seen:
                raise yaml.constructor.ConstructorError(None, None, f"the key {key_node.value!r} is given twice",
                                                        key_node.start_mark)
            seen.add(key_node.value)
        return super().construct_mapping(node, deep=deep)


def load_scenario(name=None, path=None) -> Scenario:
    """Load a built-in scenario by name, or a user's file by path; raises ScenarioError on bad input."""
    if path is None:
        if name not in builtin_scenarios():
            raise ScenarioError(f"unknown scenario {name!r} (built-in: {', '.join(builtin_scenarios())})")
        path = SCENARIO_DIR / f"{name}.yaml"
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(f"scenario file {str(path)!r} is a folder, not a file")
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"bad scenario file {path.name}: {_first_line(e)}") from None
    if all(not line.strip() or line.lstrip().startswith("#") for line in text.splitlines()):
        raise ScenarioError(f"scenario file {path.name} holds no settings (it is empty; the keys are those of "
                            "models/scenarios/paper.yaml)")
    try:
        scenario = overlay(Scenario(), text)
    except ValueError as e:
        raise ScenarioError(f"bad scenario file {path.name}: {e}") from None
    from models.robot import builtin_robots
    if (scenario.robot.strip() and "://" not in scenario.robot and scenario.robot not in builtin_robots()
            and not Path(scenario.robot).expanduser().is_absolute()):
        scenario.robot = str(path.parent.absolute() / scenario.robot)  # a file's paths are relative to the file
    validate(scenario)
    return scenario


def overlay(base, text: str):
    """`base` (a Scenario, or another schema's dataclass: a robot file's) with the YAML `text` (any
    subset of its keys) on top: Drake's `yaml_load_typed(defaults=base)`, after the checks that give
    its refusals one message form (`_check_shapes`; a key given twice, `_OnceLoader`). The one parser
    of scenario files, robot files, `--set` and `--grid`. Raises ValueError with a one-line message;
    `base` is not changed."""
    try:
        data = yaml.load(text, Loader=_OnceLoader)  # PyYAML, which Drake parses with; Drake's yaml_load fails on a non-string key
    except yaml.YAMLError as e:
        raise ValueError(_yaml_error(e)) from None
    if not isinstance(data, dict):
        raise ValueError(f"it holds {_shown(data)}, not keys with values (such as `method: vp_apf`)")
    _check_shapes(data, type(base))
    try:
        return yaml_load_typed(schema=type(base), data=text, defaults=base)
    except Exception as e:  # yaml_load_typed raises RuntimeError, ValueError, yaml errors
        raise ValueError(_first_line(e)) from None


def _is_number(x, convert=float) -> bool:
    """What yaml_load_typed takes for a number: a YAML number (an integral one for an int), or a
    string that `convert` takes."""
    if isinstance(x, bool):
        return False
    if isinstance(x, (int, float)):
        return convert is float or float(x).is_integer()
    if isinstance(x, str):
        try:
            convert(x)
        except ValueError:
            return False
        return True
    return False


_TAKES = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}


def _shown(x) -> str:
    """A YAML value as the file spells it (true, not Python's True; an empty value as nothing)."""
    if x is None:
        return "nothing"
    if isinstance(x, bool):
        return "true" if x else "false"
    return repr(x)


def _optional_of(kind):
    """X for typing.Optional[X] (X | None), else None."""
    args = typing.get_args(kind)
    if typing.get_origin(kind) in (typing.Union, getattr(__import__("types"), "UnionType", None)) \
            and len(args) == 2 and type(None) in args:
        return next(a for a in args if a is not type(None))
    return None


def _schema_fields(kind) -> dict | None:
    """{field: type} of a dataclass or of one of Drake's config structs (its `__fields__`, which
    yaml_load_typed reads), or None for a leaf type."""
    kind = _optional_of(kind) or kind
    if dataclasses.is_dataclass(kind):
        return typing.get_type_hints(kind)
    fields = getattr(kind, "__fields__", None)
    if isinstance(fields, tuple) and all(hasattr(f, "name") and hasattr(f, "type") for f in fields):
        return {f.name: f.type for f in fields}
    return None


def _check_shapes(data: dict, schema, prefix: str = "") -> None:
    """Refuse a value that yaml_load_typed would refuse, in one message form that names the field
    with its block and index (yaml_load_typed names only the last key, and for some values nothing:
    a block that is not a mapping gave the bare value, a word in a list of numbers one character of
    it), and a key the schema does not have, with the block it is in and the nearest key."""
    types = _schema_fields(schema)
    for key, value in data.items():
        if not prefix and isinstance(key, str) and key.startswith("_"):
            continue  # yaml_load_typed drops root keys that begin with "_" (anchors, templates)
        if not isinstance(key, str):
            raise ValueError(f"{'in ' + prefix[:-1] + ', ' if prefix else ''}the key {_shown(key)} is not a name "
                             f"(the keys are words such as {next(iter(types))})")
        kind, name = types.get(key), f"{prefix}{key}"
        if kind is None:
            near = difflib.get_close_matches(str(key), list(types), n=1)
            raise ValueError(f"{prefix[:-1] + ' has no' if prefix else 'unknown'} key {key!r}"
                             + (f" (did you mean {near[0]}?)" if near else ""))
        if _optional_of(kind) is not None:
            if value is None:
                continue
            kind = _optional_of(kind)
        if _schema_fields(kind) is not None:
            if not isinstance(value, dict):
                example = next(iter(_schema_fields(kind)))
                raise ValueError(f"{name} must be a mapping of its fields (such as {example}: "
                                 f"{_shown(getattr(kind(), example))}), got {_shown(value)}")
            _check_shapes(value, kind, name + ".")
        elif typing.get_origin(kind) is list:
            _check_list(value, typing.get_args(kind)[0], name)
        elif kind in (float, int):
            if not _is_number(value, kind):
                raise ValueError(f"{name} must be {_TAKES[kind]}, got {_shown(value)}")
        elif kind in (bool, str) and not isinstance(value, kind):
            raise ValueError(f"{name} must be {_TAKES[kind]}, got {_shown(value)}")


def _check_list(value, item, name: str) -> None:
    """A list of numbers (item float), of lists of numbers (item list[float]) or of records (item a
    dataclass: each checked as a block)."""
    nested = typing.get_origin(item) is list
    if _schema_fields(item) is not None:
        if not isinstance(value, list):
            raise ValueError(f"{name} must be a list of mappings, got {_shown(value)}")
        for i, x in enumerate(value):
            if not isinstance(x, dict):
                raise ValueError(f"{name}[{i}] must be a mapping of its fields, got {_shown(x)}")
            _check_shapes(x, item, f"{name}[{i}].")
        return
    if not isinstance(value, list):
        raise ValueError(f"{name} must be a list of {'rows of numbers' if nested else 'numbers'}, got {_shown(value)}")
    for i, x in enumerate(value):
        if nested:
            _check_list(x, typing.get_args(item)[0], f"{name}[{i}]")
        elif not _is_number(x):
            raise ValueError(f"{name}[{i}] must be a number, got {_shown(x)}")


def _finite(name: str, xs, n: int | None) -> None:
    if n is not None and len(xs) != n:
        raise ScenarioError(f"{name} needs {n} numbers, got {len(xs)}")
    if not len(xs):
        raise ScenarioError(f"{name} is empty")
    if not all(math.isfinite(float(x)) for x in xs):
        raise ScenarioError(f"{name} {list(xs)} is not finite")


def _positive(name: str, x: float, allow_zero: bool = False) -> None:
    if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        raise ScenarioError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} finite number, got {x}")


def _validate_drake_configs(s: Scenario) -> None:
    """What Drake would refuse late, or run for ever with, in the plant's and simulator's configs."""
    pc, sim = s.plant_config, s.simulator_config
    _positive("plant_config.time_step", pc.time_step)  # the laws and the PIDs need a discrete plant
    for name in ("penetration_allowance", "stiction_tolerance", "sap_near_rigid_threshold"):
        _positive(f"plant_config.{name}", getattr(pc, name), allow_zero=True)
    for name in ("max_step_size", "accuracy"):
        _positive(f"simulator_config.{name}", getattr(sim, name))
    _positive("simulator_config.target_realtime_rate", sim.target_realtime_rate, allow_zero=True)
    if sim.start_time != 0.0:
        raise ScenarioError(f"simulator_config.start_time must be 0 (a run starts at t = 0), got {sim.start_time}")


def validate(s: Scenario) -> None:
    """Checks that need no plant (reachability is checked where the plant is built)."""
    if not 0 <= s.seed < 2**63:
        raise ScenarioError(f"seed must be a non-negative integer below 2**63, got {s.seed}")
    if s.method not in METHODS:
        raise ScenarioError(f"unknown method {s.method!r} (one of: {', '.join(METHODS)})")
    for name in ("q0_left", "q0_right", "goal_left", "goal_right"):
        _finite(name, getattr(s, name), None if name.startswith("q0") else 3)  # q0: the arm's joints (station)
    for name in ("duration", "control_period", "goal_tolerance", "quintic_move_time"):
        _positive(name, getattr(s, name))
    _validate_drake_configs(s)
    _positive("safety_distance", s.safety_distance, allow_zero=True)
    _positive("state_delay_s", s.state_delay_s, allow_zero=True)
    for name in ("status_period", "status_timeout", "command_timeout"):
        _positive(f"lcm.{name}", getattr(s.lcm, name))
    for name in ("status_channel", "command_channel"):
        if "{arm}" not in getattr(s.lcm, name):
            raise ScenarioError(f"lcm.{name} {getattr(s.lcm, name)!r} needs {{arm}} (LEFT or RIGHT) in it")
    if s.command_filter not in ("none", "ruckig"):
        raise ScenarioError(f"command_filter must be none or ruckig, got {s.command_filter!r}")
    for i, push in enumerate(s.pushes):
        if push.arm not in ("left", "right"):
            raise ScenarioError(f"pushes[{i}].arm must be left or right, got {push.arm!r}")
        _finite(f"pushes[{i}].force", push.force, 3)
        _positive(f"pushes[{i}].start_s", push.start_s, allow_zero=True)
        _positive(f"pushes[{i}].duration_s", push.duration_s)
    steps = s.state_delay_s / s.plant_config.time_step
    if abs(steps - round(steps)) > 1e-6:
        raise ScenarioError(f"state_delay_s {s.state_delay_s} is not a whole number of plant steps "
                            f"(plant_config.time_step {s.plant_config.time_step})")
    if not s.robot.strip():
        raise ScenarioError("robot is empty: give the model file of both arms (a path or a package:// URL)")
    if s.left_model == s.right_model and not (s.left_ee_frame and s.right_ee_frame
                                              and s.left_ee_frame != s.right_ee_frame):
        raise ScenarioError(f"left_model and right_model are both {s.left_model!r}: where one model holds both "
                            "arms, give each arm's end-effector frame (left_ee_frame, right_ee_frame)")
    h = s.plant_config.time_step
    if s.control_period < h - 1e-12:
        raise ScenarioError(f"control_period {s.control_period} is shorter than plant_config.time_step {h}")
    for name, period, most in (("control_period", s.control_period, MAX_UPDATES), ("plant_config.time_step", h, MAX_STEPS)):
        if s.duration / period > most:
            raise ScenarioError(f"duration {s.duration} s at {name} {period} s is {s.duration / period:.3g} steps, "
                                f"more than {most:.0e}: shorten duration or lengthen {name} "
                                f"(at least {s.duration / most:.3g} s)")
    _positive("pid.bandwidth", s.pid.bandwidth)
    _positive("pid.damping_ratio", s.pid.damping_ratio)
    _positive("pid.ki_ratio", s.pid.ki_ratio, allow_zero=True)
    if s.pid.mode not in PID_MODES:
        raise ScenarioError(f"pid.mode must be one of {', '.join(PID_MODES)}, got {s.pid.mode!r}")
    for name in ("vp_apf", "vp_apf_plus", "t_apf", "diffik_qp"):
        try:
            getattr(s, name).validate(prefix=name)
        except ValueError as e:
            raise ScenarioError(str(e)) from None
