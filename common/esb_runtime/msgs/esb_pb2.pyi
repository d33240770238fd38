from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class JointMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    JOINT_MODE_UNSPECIFIED: _ClassVar[JointMode]
    JOINT_MODE_VELOCITY: _ClassVar[JointMode]
    JOINT_MODE_TORQUE: _ClassVar[JointMode]

class Relation(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    RELATION_UNSPECIFIED: _ClassVar[Relation]
    RELATION_ORTHOGONAL: _ClassVar[Relation]
    RELATION_INDEPENDENT: _ClassVar[Relation]
    RELATION_DEPENDENT: _ClassVar[Relation]
    RELATION_UNDEFINED: _ClassVar[Relation]

class EventKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    EVENT_KIND_UNSPECIFIED: _ClassVar[EventKind]
    EVENT_KIND_STACK: _ClassVar[EventKind]
    EVENT_KIND_STACK_REJECTED: _ClassVar[EventKind]
    EVENT_KIND_TASK_ADDED: _ClassVar[EventKind]
    EVENT_KIND_TASK_REMOVED: _ClassVar[EventKind]
    EVENT_KIND_RESYNC: _ClassVar[EventKind]
    EVENT_KIND_HOLD: _ClassVar[EventKind]
    EVENT_KIND_OBSTACLE_ADDED: _ClassVar[EventKind]
    EVENT_KIND_OBSTACLE_MOVED: _ClassVar[EventKind]
    EVENT_KIND_OBSTACLE_REMOVED: _ClassVar[EventKind]
    EVENT_KIND_INFEASIBLE: _ClassVar[EventKind]
JOINT_MODE_UNSPECIFIED: JointMode
JOINT_MODE_VELOCITY: JointMode
JOINT_MODE_TORQUE: JointMode
RELATION_UNSPECIFIED: Relation
RELATION_ORTHOGONAL: Relation
RELATION_INDEPENDENT: Relation
RELATION_DEPENDENT: Relation
RELATION_UNDEFINED: Relation
EVENT_KIND_UNSPECIFIED: EventKind
EVENT_KIND_STACK: EventKind
EVENT_KIND_STACK_REJECTED: EventKind
EVENT_KIND_TASK_ADDED: EventKind
EVENT_KIND_TASK_REMOVED: EventKind
EVENT_KIND_RESYNC: EventKind
EVENT_KIND_HOLD: EventKind
EVENT_KIND_OBSTACLE_ADDED: EventKind
EVENT_KIND_OBSTACLE_MOVED: EventKind
EVENT_KIND_OBSTACLE_REMOVED: EventKind
EVENT_KIND_INFEASIBLE: EventKind

class Header(_message.Message):
    __slots__ = ("seq", "stamp", "wall_ns")
    SEQ_FIELD_NUMBER: _ClassVar[int]
    STAMP_FIELD_NUMBER: _ClassVar[int]
    WALL_NS_FIELD_NUMBER: _ClassVar[int]
    seq: int
    stamp: float
    wall_ns: int
    def __init__(self, seq: _Optional[int] = ..., stamp: _Optional[float] = ..., wall_ns: _Optional[int] = ...) -> None: ...

class JointState(_message.Message):
    __slots__ = ("header", "names", "position", "velocity", "effort", "position_desired", "holding", "last_command_seq", "command_state_seq", "command_latency_us")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    NAMES_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    EFFORT_FIELD_NUMBER: _ClassVar[int]
    POSITION_DESIRED_FIELD_NUMBER: _ClassVar[int]
    HOLDING_FIELD_NUMBER: _ClassVar[int]
    LAST_COMMAND_SEQ_FIELD_NUMBER: _ClassVar[int]
    COMMAND_STATE_SEQ_FIELD_NUMBER: _ClassVar[int]
    COMMAND_LATENCY_US_FIELD_NUMBER: _ClassVar[int]
    header: Header
    names: _containers.RepeatedScalarFieldContainer[str]
    position: _containers.RepeatedScalarFieldContainer[float]
    velocity: _containers.RepeatedScalarFieldContainer[float]
    effort: _containers.RepeatedScalarFieldContainer[float]
    position_desired: _containers.RepeatedScalarFieldContainer[float]
    holding: bool
    last_command_seq: int
    command_state_seq: int
    command_latency_us: float
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., names: _Optional[_Iterable[str]] = ..., position: _Optional[_Iterable[float]] = ..., velocity: _Optional[_Iterable[float]] = ..., effort: _Optional[_Iterable[float]] = ..., position_desired: _Optional[_Iterable[float]] = ..., holding: _Optional[bool] = ..., last_command_seq: _Optional[int] = ..., command_state_seq: _Optional[int] = ..., command_latency_us: _Optional[float] = ...) -> None: ...

class RobotStatus(_message.Message):
    __slots__ = ("header", "mode", "lockstep", "holding", "hold_reason", "state", "wrong_mode_commands", "rejected_commands", "camera_every")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    LOCKSTEP_FIELD_NUMBER: _ClassVar[int]
    HOLDING_FIELD_NUMBER: _ClassVar[int]
    HOLD_REASON_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    WRONG_MODE_COMMANDS_FIELD_NUMBER: _ClassVar[int]
    REJECTED_COMMANDS_FIELD_NUMBER: _ClassVar[int]
    CAMERA_EVERY_FIELD_NUMBER: _ClassVar[int]
    header: Header
    mode: JointMode
    lockstep: bool
    holding: bool
    hold_reason: str
    state: str
    wrong_mode_commands: int
    rejected_commands: int
    camera_every: int
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., mode: _Optional[_Union[JointMode, str]] = ..., lockstep: _Optional[bool] = ..., holding: _Optional[bool] = ..., hold_reason: _Optional[str] = ..., state: _Optional[str] = ..., wrong_mode_commands: _Optional[int] = ..., rejected_commands: _Optional[int] = ..., camera_every: _Optional[int] = ...) -> None: ...

class VelocityCommand(_message.Message):
    __slots__ = ("u", "q_d")
    U_FIELD_NUMBER: _ClassVar[int]
    Q_D_FIELD_NUMBER: _ClassVar[int]
    u: _containers.RepeatedScalarFieldContainer[float]
    q_d: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, u: _Optional[_Iterable[float]] = ..., q_d: _Optional[_Iterable[float]] = ...) -> None: ...

class TorqueCommand(_message.Message):
    __slots__ = ("tau",)
    TAU_FIELD_NUMBER: _ClassVar[int]
    tau: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, tau: _Optional[_Iterable[float]] = ...) -> None: ...

class JointCommand(_message.Message):
    __slots__ = ("header", "state_seq", "hold", "reason", "velocity", "torque")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    STATE_SEQ_FIELD_NUMBER: _ClassVar[int]
    HOLD_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    TORQUE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    state_seq: int
    hold: bool
    reason: str
    velocity: VelocityCommand
    torque: TorqueCommand
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., state_seq: _Optional[int] = ..., hold: _Optional[bool] = ..., reason: _Optional[str] = ..., velocity: _Optional[_Union[VelocityCommand, _Mapping]] = ..., torque: _Optional[_Union[TorqueCommand, _Mapping]] = ...) -> None: ...

class TagDetection(_message.Message):
    __slots__ = ("header", "visible", "tag_id", "position", "bearing", "orientation", "image_seq", "latency_ms", "reprojection_error_px", "source")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    VISIBLE_FIELD_NUMBER: _ClassVar[int]
    TAG_ID_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    BEARING_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_FIELD_NUMBER: _ClassVar[int]
    IMAGE_SEQ_FIELD_NUMBER: _ClassVar[int]
    LATENCY_MS_FIELD_NUMBER: _ClassVar[int]
    REPROJECTION_ERROR_PX_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    visible: bool
    tag_id: int
    position: _containers.RepeatedScalarFieldContainer[float]
    bearing: _containers.RepeatedScalarFieldContainer[float]
    orientation: _containers.RepeatedScalarFieldContainer[float]
    image_seq: int
    latency_ms: float
    reprojection_error_px: float
    source: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., visible: _Optional[bool] = ..., tag_id: _Optional[int] = ..., position: _Optional[_Iterable[float]] = ..., bearing: _Optional[_Iterable[float]] = ..., orientation: _Optional[_Iterable[float]] = ..., image_seq: _Optional[int] = ..., latency_ms: _Optional[float] = ..., reprojection_error_px: _Optional[float] = ..., source: _Optional[str] = ...) -> None: ...

class TaskStatus(_message.Message):
    __slots__ = ("name", "type", "h", "delta", "priority", "suspended", "safety")
    NAME_FIELD_NUMBER: _ClassVar[int]
    TYPE_FIELD_NUMBER: _ClassVar[int]
    H_FIELD_NUMBER: _ClassVar[int]
    DELTA_FIELD_NUMBER: _ClassVar[int]
    PRIORITY_FIELD_NUMBER: _ClassVar[int]
    SUSPENDED_FIELD_NUMBER: _ClassVar[int]
    SAFETY_FIELD_NUMBER: _ClassVar[int]
    name: str
    type: str
    h: float
    delta: float
    priority: int
    suspended: bool
    safety: bool
    def __init__(self, name: _Optional[str] = ..., type: _Optional[str] = ..., h: _Optional[float] = ..., delta: _Optional[float] = ..., priority: _Optional[int] = ..., suspended: _Optional[bool] = ..., safety: _Optional[bool] = ...) -> None: ...

class ControllerStatus(_message.Message):
    __slots__ = ("header", "stack", "previous_stack", "transition_progress", "tasks", "v", "joint_limit_h", "velocity", "position_desired", "ee_position", "solve_us", "qp_status", "qp_count", "qp_failures", "dropped_messages", "holding", "hold_reason", "state_seq", "receive_us", "cycle_us", "yielding", "conflict_tol", "relations", "relations_stamp", "controller", "qp_solve_us", "mode", "torque", "torque_limit", "torque_margin", "torque_bound_active", "clearances", "infeasible_rows")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    STACK_FIELD_NUMBER: _ClassVar[int]
    PREVIOUS_STACK_FIELD_NUMBER: _ClassVar[int]
    TRANSITION_PROGRESS_FIELD_NUMBER: _ClassVar[int]
    TASKS_FIELD_NUMBER: _ClassVar[int]
    V_FIELD_NUMBER: _ClassVar[int]
    JOINT_LIMIT_H_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    POSITION_DESIRED_FIELD_NUMBER: _ClassVar[int]
    EE_POSITION_FIELD_NUMBER: _ClassVar[int]
    SOLVE_US_FIELD_NUMBER: _ClassVar[int]
    QP_STATUS_FIELD_NUMBER: _ClassVar[int]
    QP_COUNT_FIELD_NUMBER: _ClassVar[int]
    QP_FAILURES_FIELD_NUMBER: _ClassVar[int]
    DROPPED_MESSAGES_FIELD_NUMBER: _ClassVar[int]
    HOLDING_FIELD_NUMBER: _ClassVar[int]
    HOLD_REASON_FIELD_NUMBER: _ClassVar[int]
    STATE_SEQ_FIELD_NUMBER: _ClassVar[int]
    RECEIVE_US_FIELD_NUMBER: _ClassVar[int]
    CYCLE_US_FIELD_NUMBER: _ClassVar[int]
    YIELDING_FIELD_NUMBER: _ClassVar[int]
    CONFLICT_TOL_FIELD_NUMBER: _ClassVar[int]
    RELATIONS_FIELD_NUMBER: _ClassVar[int]
    RELATIONS_STAMP_FIELD_NUMBER: _ClassVar[int]
    CONTROLLER_FIELD_NUMBER: _ClassVar[int]
    QP_SOLVE_US_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    TORQUE_FIELD_NUMBER: _ClassVar[int]
    TORQUE_LIMIT_FIELD_NUMBER: _ClassVar[int]
    TORQUE_MARGIN_FIELD_NUMBER: _ClassVar[int]
    TORQUE_BOUND_ACTIVE_FIELD_NUMBER: _ClassVar[int]
    CLEARANCES_FIELD_NUMBER: _ClassVar[int]
    INFEASIBLE_ROWS_FIELD_NUMBER: _ClassVar[int]
    header: Header
    stack: str
    previous_stack: str
    transition_progress: float
    tasks: _containers.RepeatedCompositeFieldContainer[TaskStatus]
    v: _containers.RepeatedScalarFieldContainer[float]
    joint_limit_h: _containers.RepeatedScalarFieldContainer[float]
    velocity: _containers.RepeatedScalarFieldContainer[float]
    position_desired: _containers.RepeatedScalarFieldContainer[float]
    ee_position: _containers.RepeatedScalarFieldContainer[float]
    solve_us: float
    qp_status: str
    qp_count: int
    qp_failures: int
    dropped_messages: int
    holding: bool
    hold_reason: str
    state_seq: int
    receive_us: float
    cycle_us: float
    yielding: _containers.RepeatedScalarFieldContainer[str]
    conflict_tol: float
    relations: _containers.RepeatedCompositeFieldContainer[TaskRelation]
    relations_stamp: float
    controller: str
    qp_solve_us: float
    mode: JointMode
    torque: _containers.RepeatedScalarFieldContainer[float]
    torque_limit: _containers.RepeatedScalarFieldContainer[float]
    torque_margin: _containers.RepeatedScalarFieldContainer[float]
    torque_bound_active: _containers.RepeatedScalarFieldContainer[bool]
    clearances: _containers.RepeatedCompositeFieldContainer[Clearance]
    infeasible_rows: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., stack: _Optional[str] = ..., previous_stack: _Optional[str] = ..., transition_progress: _Optional[float] = ..., tasks: _Optional[_Iterable[_Union[TaskStatus, _Mapping]]] = ..., v: _Optional[_Iterable[float]] = ..., joint_limit_h: _Optional[_Iterable[float]] = ..., velocity: _Optional[_Iterable[float]] = ..., position_desired: _Optional[_Iterable[float]] = ..., ee_position: _Optional[_Iterable[float]] = ..., solve_us: _Optional[float] = ..., qp_status: _Optional[str] = ..., qp_count: _Optional[int] = ..., qp_failures: _Optional[int] = ..., dropped_messages: _Optional[int] = ..., holding: _Optional[bool] = ..., hold_reason: _Optional[str] = ..., state_seq: _Optional[int] = ..., receive_us: _Optional[float] = ..., cycle_us: _Optional[float] = ..., yielding: _Optional[_Iterable[str]] = ..., conflict_tol: _Optional[float] = ..., relations: _Optional[_Iterable[_Union[TaskRelation, _Mapping]]] = ..., relations_stamp: _Optional[float] = ..., controller: _Optional[str] = ..., qp_solve_us: _Optional[float] = ..., mode: _Optional[_Union[JointMode, str]] = ..., torque: _Optional[_Iterable[float]] = ..., torque_limit: _Optional[_Iterable[float]] = ..., torque_margin: _Optional[_Iterable[float]] = ..., torque_bound_active: _Optional[_Iterable[bool]] = ..., clearances: _Optional[_Iterable[_Union[Clearance, _Mapping]]] = ..., infeasible_rows: _Optional[_Iterable[str]] = ...) -> None: ...

class TaskRelation(_message.Message):
    __slots__ = ("first", "second", "relation", "angle_deg")
    FIRST_FIELD_NUMBER: _ClassVar[int]
    SECOND_FIELD_NUMBER: _ClassVar[int]
    RELATION_FIELD_NUMBER: _ClassVar[int]
    ANGLE_DEG_FIELD_NUMBER: _ClassVar[int]
    first: str
    second: str
    relation: Relation
    angle_deg: float
    def __init__(self, first: _Optional[str] = ..., second: _Optional[str] = ..., relation: _Optional[_Union[Relation, str]] = ..., angle_deg: _Optional[float] = ...) -> None: ...

class ControllerEvent(_message.Message):
    __slots__ = ("header", "kind", "stack", "previous_stack", "detail")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    STACK_FIELD_NUMBER: _ClassVar[int]
    PREVIOUS_STACK_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    header: Header
    kind: EventKind
    stack: str
    previous_stack: str
    detail: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., kind: _Optional[_Union[EventKind, str]] = ..., stack: _Optional[str] = ..., previous_stack: _Optional[str] = ..., detail: _Optional[str] = ...) -> None: ...

class ServiceStatus(_message.Message):
    __slots__ = ("header", "service", "state", "counters", "message")
    class CountersEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    COUNTERS_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    service: str
    state: str
    counters: _containers.ScalarMap[str, float]
    message: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., service: _Optional[str] = ..., state: _Optional[str] = ..., counters: _Optional[_Mapping[str, float]] = ..., message: _Optional[str] = ...) -> None: ...

class Request(_message.Message):
    __slots__ = ("stack_set", "stack_show", "task_add", "task_remove", "task_list", "status", "rearm", "hold", "recover", "obstacle_add", "obstacle_move", "obstacle_remove", "obstacle_list")
    STACK_SET_FIELD_NUMBER: _ClassVar[int]
    STACK_SHOW_FIELD_NUMBER: _ClassVar[int]
    TASK_ADD_FIELD_NUMBER: _ClassVar[int]
    TASK_REMOVE_FIELD_NUMBER: _ClassVar[int]
    TASK_LIST_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    REARM_FIELD_NUMBER: _ClassVar[int]
    HOLD_FIELD_NUMBER: _ClassVar[int]
    RECOVER_FIELD_NUMBER: _ClassVar[int]
    OBSTACLE_ADD_FIELD_NUMBER: _ClassVar[int]
    OBSTACLE_MOVE_FIELD_NUMBER: _ClassVar[int]
    OBSTACLE_REMOVE_FIELD_NUMBER: _ClassVar[int]
    OBSTACLE_LIST_FIELD_NUMBER: _ClassVar[int]
    stack_set: StackSet
    stack_show: StackShow
    task_add: TaskDescription
    task_remove: TaskRemove
    task_list: TaskList
    status: ControllerSummary
    rearm: Rearm
    hold: Hold
    recover: Recover
    obstacle_add: ObstacleDescription
    obstacle_move: ObstacleDescription
    obstacle_remove: ObstacleRemove
    obstacle_list: ObstacleList
    def __init__(self, stack_set: _Optional[_Union[StackSet, _Mapping]] = ..., stack_show: _Optional[_Union[StackShow, _Mapping]] = ..., task_add: _Optional[_Union[TaskDescription, _Mapping]] = ..., task_remove: _Optional[_Union[TaskRemove, _Mapping]] = ..., task_list: _Optional[_Union[TaskList, _Mapping]] = ..., status: _Optional[_Union[ControllerSummary, _Mapping]] = ..., rearm: _Optional[_Union[Rearm, _Mapping]] = ..., hold: _Optional[_Union[Hold, _Mapping]] = ..., recover: _Optional[_Union[Recover, _Mapping]] = ..., obstacle_add: _Optional[_Union[ObstacleDescription, _Mapping]] = ..., obstacle_move: _Optional[_Union[ObstacleDescription, _Mapping]] = ..., obstacle_remove: _Optional[_Union[ObstacleRemove, _Mapping]] = ..., obstacle_list: _Optional[_Union[ObstacleList, _Mapping]] = ...) -> None: ...

class StackSet(_message.Message):
    __slots__ = ("stack", "at")
    STACK_FIELD_NUMBER: _ClassVar[int]
    AT_FIELD_NUMBER: _ClassVar[int]
    stack: str
    at: float
    def __init__(self, stack: _Optional[str] = ..., at: _Optional[float] = ...) -> None: ...

class StackShow(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class TaskDescription(_message.Message):
    __slots__ = ("type", "name", "params")
    TYPE_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    PARAMS_FIELD_NUMBER: _ClassVar[int]
    type: str
    name: str
    params: str
    def __init__(self, type: _Optional[str] = ..., name: _Optional[str] = ..., params: _Optional[str] = ...) -> None: ...

class TaskRemove(_message.Message):
    __slots__ = ("name",)
    NAME_FIELD_NUMBER: _ClassVar[int]
    name: str
    def __init__(self, name: _Optional[str] = ...) -> None: ...

class ObstacleDescription(_message.Message):
    __slots__ = ("name", "shape", "size", "position", "rpy", "mesh", "scale")
    NAME_FIELD_NUMBER: _ClassVar[int]
    SHAPE_FIELD_NUMBER: _ClassVar[int]
    SIZE_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    RPY_FIELD_NUMBER: _ClassVar[int]
    MESH_FIELD_NUMBER: _ClassVar[int]
    SCALE_FIELD_NUMBER: _ClassVar[int]
    name: str
    shape: str
    size: _containers.RepeatedScalarFieldContainer[float]
    position: str
    rpy: _containers.RepeatedScalarFieldContainer[float]
    mesh: str
    scale: float
    def __init__(self, name: _Optional[str] = ..., shape: _Optional[str] = ..., size: _Optional[_Iterable[float]] = ..., position: _Optional[str] = ..., rpy: _Optional[_Iterable[float]] = ..., mesh: _Optional[str] = ..., scale: _Optional[float] = ...) -> None: ...

class ObstacleRemove(_message.Message):
    __slots__ = ("name",)
    NAME_FIELD_NUMBER: _ClassVar[int]
    name: str
    def __init__(self, name: _Optional[str] = ...) -> None: ...

class ObstacleList(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class TaskList(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ControllerSummary(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class Rearm(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class Hold(_message.Message):
    __slots__ = ("reason",)
    REASON_FIELD_NUMBER: _ClassVar[int]
    reason: str
    def __init__(self, reason: _Optional[str] = ...) -> None: ...

class Recover(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class Reply(_message.Message):
    __slots__ = ("ok", "error", "result")
    OK_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    RESULT_FIELD_NUMBER: _ClassVar[int]
    ok: bool
    error: str
    result: str
    def __init__(self, ok: _Optional[bool] = ..., error: _Optional[str] = ..., result: _Optional[str] = ...) -> None: ...

class Clearance(_message.Message):
    __slots__ = ("task", "distance", "body", "other", "d_min")
    TASK_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_FIELD_NUMBER: _ClassVar[int]
    BODY_FIELD_NUMBER: _ClassVar[int]
    OTHER_FIELD_NUMBER: _ClassVar[int]
    D_MIN_FIELD_NUMBER: _ClassVar[int]
    task: str
    distance: float
    body: str
    other: str
    d_min: float
    def __init__(self, task: _Optional[str] = ..., distance: _Optional[float] = ..., body: _Optional[str] = ..., other: _Optional[str] = ..., d_min: _Optional[float] = ...) -> None: ...
