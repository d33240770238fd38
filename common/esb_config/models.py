"""The system description: every setting of every service, defined once, typed, with its unit and default.

A system file (YAML or JSON) holds one `System`. Unknown keys are errors; each default is what `esb up` does
without the setting. `esb config show` prints the resolved description (esb_config.resolve) with every
default filled in; `esb config check FILE` reports each problem on one line with its path.

Units: seconds [s] of simulation time unless a field says wall time; angles in rad; rates in Hz.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

if TYPE_CHECKING:
    from esb_core.qp import QPWeights

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
DEFAULT_MODEL = "iiwa7"
DEFAULT_RT_PRIORITY = 50  # a realtime run's controller priority (the simulator runs one above)
MAX_LINK_DELAY_MS = 1000.0  # a host's added link delay: a second each way is far beyond any 3 ms loop already
MAX_RT_PRIORITY = 97  # the controller's highest: the simulator gets one more, 98 (esb_runtime.realtime)
LOCKSTEP_SESSION_MODE = "client"  # lockstep runs every session as a client of the router (esb_supervisor.launcher)

Name = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]+$", min_length=1, max_length=64)]
Endpoint = Annotated[str, Field(pattern=r"^[a-z0-9]+/\S+$", description="a Zenoh endpoint, e.g. tcp/127.0.0.1:7447")]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class Section(BaseModel):
    """A part of the description: unknown keys are errors, values are checked as given (no silent coercion of
    a string to a number)."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, validate_default=True)


class QPWeightsSettings(Section):
    """Cost weights of the controller's QPs (13) and (7)/(12), chosen on the iiwa 7 at 3 ms with the paper's tasks
    (the reasons are in esb_controller.config's docstring). l of eqs. (7) and (12) is taken equal to l_delta."""

    l_delta: Positive = Field(default=300.0, description="slack weight of eq. (13) (and l of eqs. 7, 12)")
    l_v: Positive = Field(default=10.0, description="relaxation weight of eq. (13)")
    kappa: float = Field(
        default=1e4, gt=1, allow_inf_nan=False, description="priority ratio of K (eq. 14) and V (eq. 15)"
    )

    def to_qp(self) -> QPWeights:
        """The esb_core.qp.QPWeights of these settings (l = l_delta)."""
        from esb_core.qp import QPWeights

        return QPWeights(l=self.l_delta, l_delta=self.l_delta, l_v=self.l_v, kappa=self.kappa)


class ControllerSettings(Section):
    """The controller service (esb_controller): its QPs, solver, stack transitions and limits."""

    kind: Literal["esb", "hqp"] = Field(
        default="esb", description="esb: one QP (13) per stack (the paper's); hqp: the strict-hierarchy baseline"
    )
    solver: Literal["osqp", "daqp"] = Field(default="osqp", description="primary QP solver (esb_core.solvers)")
    prioritization: Literal["none", "fixed", "relaxed"] = Field(default="relaxed", description="QP (7), (12) or (13)")
    weights: QPWeightsSettings = Field(default_factory=QPWeightsSettings)
    transition_time: float = Field(default=1.5, ge=0, allow_inf_nan=False, description="stack blend T of Prop. 7 [s]")
    vision_max_age: Positive = Field(
        default=0.25, description="oldest usable tag detection [s]; older suspends a vision task"
    )
    max_tasks: int = Field(default=64, ge=1, description="most tasks and limits held (start-up and task.add together)")
    conflict_tol: Positive = Field(default=1e-3, description="slack delta above which a task is reported as yielding")
    torque_damping: float = Field(
        default=50.0,
        ge=0,
        allow_inf_nan=False,
        description="torque mode: nominal torque g(q) - damping qdot [Nm s/rad]",
    )
    torque_gain2: Positive = Field(
        default=4.0, description="torque mode: gamma' of the auxiliary CBF rows, eq. 50 [1/s]"
    )
    tag_source: Literal["vision", "simulator"] | None = Field(
        default=None,
        description="whose tag detections the look-at tasks take; None: vision with the camera on, else the "
        "simulator's true pose",
    )
    lockstep_tag_delay: int = Field(
        default=10, ge=1, description="lockstep: cycles from a frame to its detection's use"
    )
    lockstep_tag_timeout: Positive = Field(
        default=1.0, description="lockstep: longest wait for a detection [s wall time]"
    )


class SimulatorSettings(Section):
    """The simulated driver (esb_simulator): its watchdog and lockstep pacing."""

    watchdog_cycles: int = Field(default=5, ge=1, description="hold after this many cycles without a fresh command")
    lockstep_timeout: Positive = Field(
        default=1.0, description="lockstep: wait for a command before a miss [s wall time]"
    )


class FrankaSettings(Section):
    """The Franka FR3 driver (esb_franka, `driver: franka`): the robot's address and how carefully it is driven."""

    ip: str | None = Field(
        default=None, min_length=1, description="the FR3's (or franka-sim's) address; required with driver franka"
    )
    realtime: Literal["auto", "enforce", "ignore"] = Field(
        default="auto",
        description="libfranka's real-time check: enforce (a real-time kernel is required), ignore, or auto "
        "(ignore for a loopback address, franka-sim; enforce otherwise)",
    )
    speed_fraction: float = Field(
        default=0.9,
        gt=0,
        le=0.9,
        allow_inf_nan=False,
        description="no joint is commanded faster than this fraction of its speed limit (first runs: 0.1)",
    )


class CameraSettings(Section):
    """The wrist camera the simulator renders; off: no images and no vision, the tag's true pose instead."""

    enabled: bool = Field(default=True, description="render images and run vision (False: `esb up --no-camera`)")
    rate_hz: Positive = Field(default=30.0, description="frame rate [Hz of simulation time]")
    width: int = Field(default=320, ge=16, le=1280, description="image width [px]")
    height: int = Field(default=240, ge=16, le=960, description="image height [px]")


class VisionSettings(Section):
    """The tag detector (esb_vision)."""

    tag_id: int = Field(default=0, ge=0, description="tag36h11 id (esb_robots.scene.TAG_ID)")
    tag_size: Positive = Field(default=0.12, description="edge of the tag's outer black square [m]")
    max_rate: Positive = Field(
        default=30.0, description="most frames processed per second [Hz wall time], not in lockstep"
    )
    backend: Literal["aruco", "pupil"] = Field(default="aruco", description="tag detector (esb_vision.detector)")


ObstacleShape = Literal["sphere", "box", "capsule", "cylinder", "plane", "mesh"]  # esb_core.models.collision.SHAPES


class ObstacleSettings(Section):
    """An obstacle in the robot's world (esb_core.obstacles, which checks it as the controller does): the simulator
    shows it, the distance tasks that name it keep the arm away from it; `esb obstacle move` moves it at run time."""

    name: Name = Field(description="its name, which distance tasks give as `obstacle`")
    shape: ObstacleShape = Field(description="sphere, box, capsule, cylinder or plane")
    size: list[Positive] | None = Field(
        default=None, description="[m] sphere [r], box [half x, y, z], capsule, cylinder [r, half length]; plane none"
    )
    position: list[Annotated[float, Field(allow_inf_nan=False)]] | dict[str, object] = Field(
        description="its centre [m]: [x, y, z], or a trajectory {type: linear|sine, ...} as a target's"
    )
    rpy: list[Annotated[float, Field(allow_inf_nan=False)]] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0], min_length=3, max_length=3, description="[roll, pitch, yaw] [rad]"
    )
    mesh: str | None = Field(default=None, description="shape mesh: the file (STL, OBJ, ...) whose convex hull it is")
    scale: Positive | None = Field(default=None, description="shape mesh: its vertices' factor (0.001: mm; None: 1)")

    @model_validator(mode="after")
    def _checked(self) -> ObstacleSettings:
        """What the types do not say (a shape's number of sizes, a trajectory's form): esb_core's checks."""
        from esb_core.obstacles import obstacle_from_spec  # pinocchio and coal: only when a file has obstacles

        obstacle_from_spec(self.spec())
        return self

    def spec(self) -> dict[str, object]:
        """The obstacle's spec (esb_core.obstacles)."""
        return self.model_dump(exclude_none=True)


class Robot(Section):
    """One robot: its arm, its driver and where it runs, its start pose and scenario, and its services' settings."""

    name: Name | None = Field(
        default=None, description="the keys esb/<name>/...; None: the model's own key (iiwa7: iiwa)"
    )
    model: str = Field(
        default=DEFAULT_MODEL, min_length=1, description="a shipped arm (`esb models`) or a .urdf/MJCF path"
    )
    ee_frame: str | None = Field(default=None, description="the description's end-effector frame (required for a path)")
    camera_frame: str | None = Field(
        default=None, description="the frame the wrist camera is fixed to (default: the EE)"
    )
    driver: Literal["simulator", "franka"] = Field(
        default="simulator",
        description="what moves the arm: esb-stack's simulator, or franka: a Franka FR3 (esb_franka, docs/franka.md)",
    )
    host: Name = Field(default="local", description="the host (hosts[].name) its services run on")
    controller_host: Name | None = Field(
        default=None, description="the host its controller runs on, when not its own (a controller across a link)"
    )
    start_pose: list[Annotated[float, Field(allow_inf_nan=False)]] | None = Field(
        default=None, min_length=1, description="start configuration [rad]; None: the arm's own"
    )
    scenario: str | None = Field(default=None, description="scenario file or shipped name; None: the arm's own")
    obstacles: list[ObstacleSettings] = Field(
        default_factory=list, description="the world's obstacles, besides the scenario's (esb_core.obstacles)"
    )
    mode: Literal["velocity", "torque"] = Field(
        default="velocity", description="the joint interface (esb_runtime.modes)"
    )
    camera: CameraSettings = Field(default_factory=CameraSettings)
    controller: ControllerSettings = Field(default_factory=ControllerSettings)
    simulator: SimulatorSettings = Field(default_factory=SimulatorSettings)
    vision: VisionSettings = Field(default_factory=VisionSettings)
    franka: FrankaSettings = Field(default_factory=FrankaSettings)


class RecorderSettings(Section):
    """The recorder (esb_recorder): one MCAP of everything on esb/**, and an optional live Foxglove view."""

    enabled: bool = Field(default=True, description="record (False: `esb up --no-log`)")
    log: Path | None = Field(default=None, description="the MCAP file; None: logs/run-<time>.mcap", strict=False)
    foxglove: bool = Field(default=False, description="serve the live data to Foxglove")
    foxglove_port: int = Field(default=8765, ge=1, le=65535, description="Foxglove WebSocket port")
    foxglove_host: str = Field(
        default="127.0.0.1", min_length=1, description="address it binds (0.0.0.0 in a container)"
    )
    images: Literal["jpeg", "png", "raw"] = Field(default="jpeg", description="how camera images are stored")
    jpeg_quality: int = Field(default=85, ge=0, le=100, description="JPEG quality (libjpeg's 0..100)")
    image_rate: Positive | None = Field(
        default=None, description="most images stored per second [Hz]; None: every frame"
    )
    camera_video: bool = Field(
        default=False, description="also store the camera as H.264 video (foxglove.CompressedVideo), needs PyAV"
    )


class NetworkSettings(Section):
    """The Zenoh network: the router every service connects to, session mode, access control."""

    router: Endpoint = Field(
        default=DEFAULT_ROUTER, description="endpoint the router listens on and every service connects to"
    )
    mode: Literal["peer", "client"] = Field(
        default="peer", description="services' session mode; lockstep and secure runs are clients of the router"
    )
    secure: bool = Field(
        default=False, description="authenticate every service, enforce the access rules (esb up --secure)"
    )
    multicast_scouting: bool = Field(
        default=False, description="Zenoh multicast scouting (off: explicit endpoints only)"
    )
    lease_ms: int = Field(default=1000, ge=100, description="how long a silent link stays up [ms wall time]")


class Host(Section):
    """A machine services run on. With more than one host, `esb up` (as root) runs each as a network namespace
    with a router of its own, the routers a star around the host the most loops run on (System.hub);
    hosts[0] is the operator's, whose router `esb up` and the `esb` commands connect to."""

    name: Name
    address: str = Field(
        default="127.0.0.1",
        min_length=1,
        description="how the other hosts reach it (network namespaces under esb up: an address of their own)",
    )
    link_delay_ms: float = Field(
        default=0.0,
        ge=0,
        le=MAX_LINK_DELAY_MS,
        allow_inf_nan=False,
        description="added delay each way between its router and the hub's [ms] (a relay in its router, this kernel "
        "has no tc netem; esb_supervisor.relay); 0: none",
    )


class RunSettings(Section):
    """How `esb up` runs the system."""

    lockstep: bool = Field(default=False, description="the simulator steps only when the controller has answered")
    until: float | None = Field(
        default=None, ge=0, allow_inf_nan=False, description="stop at this time [s]; None: the end"
    )
    on_failure: Literal["restart", "stop"] = Field(
        default="restart", description="a service that dies: restart it, or stop"
    )
    rt_priority: int | None = Field(
        default=None,
        ge=0,
        le=MAX_RT_PRIORITY,
        description=f"SCHED_FIFO priority of the controller (the simulator one above); None: "
        f"{DEFAULT_RT_PRIORITY}, 0 in lockstep; 0: normal scheduling",
    )


class System(Section):
    """A whole system: its robots, the recorder, the network, the hosts and how `esb up` runs it."""

    robots: list[Robot] = Field(default_factory=lambda: [Robot()], min_length=1)
    recorder: RecorderSettings = Field(default_factory=RecorderSettings)
    network: NetworkSettings = Field(default_factory=NetworkSettings)
    hosts: list[Host] = Field(default_factory=lambda: [Host(name="local")], min_length=1)
    run: RunSettings = Field(default_factory=RunSettings)

    @model_validator(mode="after")
    def _names_refer(self) -> System:
        """Host names and robot names are unique; each robot's host is one of the hosts; no vision without a
        camera."""
        hosts = [h.name for h in self.hosts]
        problems = [f"hosts[{i}].name: a second host of that name, got {n!r}" for i, n in _repeats(hosts)]
        problems += [
            f"robots[{i}].host: must be one of hosts[].name {hosts}, got {r.host!r}"
            for i, r in enumerate(self.robots)
            if r.host not in hosts
        ]
        problems += [
            f"robots[{i}].controller_host: must be one of hosts[].name {hosts}, got {r.controller_host!r}"
            for i, r in enumerate(self.robots)
            if r.controller_host is not None and r.controller_host not in hosts
        ]
        problems += [
            f"robots[{i}].controller.tag_source: 'vision' needs camera.enabled (without a camera: 'simulator', or "
            "leave it out), got 'vision'"
            for i, r in enumerate(self.robots)
            if r.controller.tag_source == "vision" and not r.camera.enabled
        ]
        for i, r in enumerate(self.robots):
            problems += _driver_problems(f"robots[{i}]", r, self.run.lockstep)
        names = [r.name for r in self.robots]
        problems += [f"robots[{i}].name: a second robot of that name, got {n!r}" for i, n in _repeats(names)]
        if not problems:  # hub() needs every robot's host to be one of the hosts
            problems += _delay_problems(self)
        if problems:
            raise ValueError("\n".join(problems))
        return self

    def hub(self) -> str:
        """The host at the centre of the routers' star (esb_supervisor.launcher): the one the most 3 ms loops run
        on (each robot's driver on robots[].host, its controller on robots[].controller_host or there too), the
        first of hosts[] on a tie.

        Every sample between two other hosts crosses the hub's router as well: centred on the loops, a robot whose
        controller is on another host crosses two routers each way, not three (docs/fleet.md has the figures)."""
        loops = {h.name: 0 for h in self.hosts}
        for robot in self.robots:
            loops[robot.host] += 1
            loops[robot.controller_host or robot.host] += 1
        return max(loops, key=lambda name: loops[name])  # max() keeps the first of equals

    def robot(self, name: str | None) -> Robot:
        """The robot called `name`, or the only one (None); KeyError naming the robots otherwise."""
        if name is None and len(self.robots) == 1:
            return self.robots[0]
        for robot in self.robots:
            if robot.name == name:
                return robot
        raise KeyError(f"no robot {name!r} in the system (robots: {', '.join(str(r.name) for r in self.robots)})")


def _delay_problems(system: System) -> list[str]:
    """A link delay is on a link to the hub: the hub's own, or a single host's, has none to delay."""
    delayed = [(i, h) for i, h in enumerate(system.hosts) if h.link_delay_ms > 0]
    if len(system.hosts) == 1:
        return [f"hosts[{i}].link_delay_ms: one host has no link to delay, got {h.link_delay_ms:g}" for i, h in delayed]
    hub = system.hub()
    return [
        f"hosts[{i}].link_delay_ms: {hub} is the routers' hub (the most loops run there) and its link is every "
        f"other host's: put the delay on the others' hosts, got {h.link_delay_ms:g} on {hub}"
        for i, h in delayed
        if h.name == hub
    ]


def _driver_problems(path: str, robot: Robot, lockstep: bool) -> list[str]:
    """What a robot's driver needs of the rest: the FR3 driver an address, the fr3 model and no lockstep."""
    if robot.driver != "franka":
        return []
    problems = []
    if robot.franka.ip is None:
        problems.append(f"{path}.franka.ip: driver franka needs the robot's address (franka-sim: 127.0.0.1)")
    if robot.model != "fr3":
        problems.append(f"{path}.model: driver franka drives a Franka FR3: must be 'fr3', got {robot.model!r}")
    if lockstep:
        problems.append(
            f"run.lockstep: steps esb-stack's simulator; driver franka ({path}) runs on the robot's clock: "
            "must be false, got true"
        )
    return problems


def _repeats(names: Sequence[str | None]) -> list[tuple[int, str | None]]:
    """(index, name) of each name seen before it in the list (None never counts: it is resolved later)."""
    return [(i, n) for i, n in enumerate(names) if n is not None and n in names[:i]]
