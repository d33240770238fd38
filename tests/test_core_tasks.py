"""Every task type's analytic gradient against finite differences, on planar and 3-D models; the type registry,
the checks of a spec's parameters and text, and input limits."""

import json

import numpy as np
import pinocchio as pin
import pytest

from esb_core.limits import JointVelocityLimit, is_limit_spec, limit_from_spec
from esb_core.models import PinocchioModel, PlanarArm, PointRobot
from esb_core.tasks import TASK_TYPES, LookAtTask, Task, TaskSpecError, load_task_modules, task_from_spec, task_type
from esb_core.tasks import spec as spec_module
from esb_core.tasks.base import positive_param, scalar

RNG = np.random.default_rng(7)


def spatial_arm() -> PinocchioModel:
    """A 6-joint spatial chain with mixed axes and a tool frame offset from the last joint."""
    model = pin.Model()
    parent = 0
    joints = [
        pin.JointModelRZ(),
        pin.JointModelRY(),
        pin.JointModelRZ(),
        pin.JointModelRY(),
        pin.JointModelRX(),
        pin.JointModelRY(),
    ]
    for i, joint in enumerate(joints):
        placement = pin.SE3(np.eye(3), np.array([0.0, 0.05 * (i % 2), 0.3 if i else 0.2]))
        parent = model.addJoint(parent, joint, placement, f"j{i}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    tool = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.5), np.array([0.05, 0.02, 0.1]))
    model.addFrame(pin.Frame("tool", parent, tool, pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("mid", 3, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])), pin.FrameType.OP_FRAME))
    return PinocchioModel(model)


def numeric_gradient(task, model, q, t, eps=1e-6):
    grad = np.zeros((task.evaluate(model, t).h.size, q.size))
    for j in range(q.size):
        dq = np.zeros_like(q)
        dq[j] = eps
        model.update(q + dq)
        hp = task.evaluate(model, t).h
        model.update(q - dq)
        hm = task.evaluate(model, t).h
        grad[:, j] = (hp - hm) / (2 * eps)
    model.update(q)
    dt = (task.evaluate(model, t + eps).h - task.evaluate(model, t - eps).h) / (2 * eps)
    return grad, dt


PLANAR_SPECS = [
    dict(type="position", frame="link2", target=[0.5, 0.5], k=2.0),
    dict(
        type="position",
        frame="ee",
        target={"type": "sine", "center": [0.3, 0.4], "amplitude": [0.1, 0.2], "frequency_hz": 0.5},
    ),
    dict(type="coordinate", frame="ee", axis="y", target={"type": "linear", "start": [0.2], "velocity": [0.1]}),
    dict(type="orientation", frame="ee", angle=np.pi / 6, k=3.0),
    dict(type="look_at", frame="link3", desired=[1, 0], target=[1.0, 0.5], k=1.5),
    dict(
        type="look_at",
        frame="link3",
        desired=[0.6, 0.8],
        target={"type": "sine", "center": [1.0, 0.5], "amplitude": [0.2, 0.1], "frequency_hz": 0.3},
    ),
    dict(type="joint_limits", lower=[-3, -2, -2], upper=[3, 2, 2], k=4),
]

SPATIAL_SPECS = [
    dict(type="position", frame="tool", target=[0.3, 0.2, 0.8]),
    dict(type="position", frame="mid", target={"type": "linear", "start": [0.1, 0, 0.5], "velocity": [0.1, 0.2, 0]}),
    dict(type="coordinate", frame="mid", axis="z", target=0.45, k=100),
    dict(type="orientation", frame="tool", axis=[0, 0, 1], direction=[1, 0, 0], k=2.0),
    dict(type="look_at", frame="tool", desired=[0, 0, 1], target=[0.9, 0.1, 0.6], k=10),
    dict(
        type="look_at",
        frame="tool",
        desired=[0.2, 0, 1],
        target={"type": "sine", "center": [0.9, 0.1, 0.6], "amplitude": [0, 0.2, 0.1], "frequency_hz": 0.2},
    ),
    dict(type="joint_limits", lower_deg=[-165, -115] * 3, upper_deg=[165, 115] * 3, k=4),
]


@pytest.mark.parametrize("spec", PLANAR_SPECS + SPATIAL_SPECS, ids=lambda s: f"{s['type']}-{s.get('frame', '')}")
def test_gradients_match_finite_differences(spec):
    model = PlanarArm() if spec in PLANAR_SPECS else spatial_arm()
    task = task_from_spec({"name": "t", **spec})
    task.validate(model)
    for _ in range(5):
        q = RNG.uniform(-1.5, 1.5, model.nq)
        t = float(RNG.uniform(0, 3))
        model.update(q)
        value = task.evaluate(model, t)
        grad, dt = numeric_gradient(task, model, q, t)
        np.testing.assert_allclose(value.dh_dq, grad, atol=1e-6, rtol=1e-5)
        np.testing.assert_allclose(value.dh_dt, dt, atol=1e-6, rtol=1e-5)


def test_position_task_value_and_target_gives_zero():
    arm = PlanarArm()
    arm.update(np.array([0.0, 0.0, 0.0]))
    task = task_from_spec(dict(name="p", type="position", frame="ee", target=[1.5, 0.0], k=1.0))
    value = task.evaluate(arm, 0.0)
    assert value.h[0] == pytest.approx(0.0)
    np.testing.assert_allclose(value.dh_dq, 0.0)


def test_measured_look_at_equals_geometric():
    model = spatial_arm()
    q = RNG.uniform(-1, 1, model.nq)
    model.update(q)
    geometric = task_from_spec(dict(name="g", type="look_at", frame="tool", desired=[0, 0, 1], target=[0.9, 0.1, 0.6]))
    measured = task_from_spec(dict(name="m", type="look_at", frame="tool", desired=[0, 0, 1], source="vision"))
    assert isinstance(measured, LookAtTask)
    assert not measured.available(0.0)
    measured.set_measurement(geometric.target_in_frame(model, 0.0), t=1.0)
    assert measured.available(1.1) and not measured.available(1.5)  # max_age 0.2 s
    a, b = geometric.evaluate(model, 0.0), measured.evaluate(model, 1.1)
    np.testing.assert_allclose(a.h, b.h)
    np.testing.assert_allclose(a.dh_dq, b.dh_dq, atol=1e-12)
    measured.set_measurement(None, t=1.2)
    assert not measured.available(1.2)
    with pytest.raises(ValueError, match="finite"):
        measured.set_measurement(np.array([np.nan, 0, 1]), t=1.3)


def test_measurement_with_the_model_at_its_q_is_held_in_the_world():
    model = spatial_arm()
    q0 = RNG.uniform(-1, 1, model.nq)
    geometric = task_from_spec(dict(name="g", type="look_at", frame="tool", desired=[0, 0, 1], target=[0.9, 0.1, 0.6]))
    measured = task_from_spec(dict(name="m", type="look_at", frame="tool", desired=[0, 0, 1], source="vision"))
    model.update(q0)
    measured.set_measurement(geometric.target_in_frame(model, 0.0), t=0.0, model=model)
    model.update(q0 + 0.1)  # the frame moved since the image: p follows it, as the geometric task does
    a, b = geometric.evaluate(model, 0.0), measured.evaluate(model, 0.05)
    np.testing.assert_allclose(b.h, a.h)
    np.testing.assert_allclose(b.dh_dq, a.dh_dq, atol=1e-12)


def test_joint_limit_rows_are_interleaved():
    arm = PlanarArm()
    arm.update(np.array([0.5, -0.5, 1.0]))
    task = task_from_spec(dict(name="lim", type="joint_limits", lower=[-1, -1, -1], upper=[1, 2, 3], k=4))
    value = task.evaluate(arm, 0.0)
    np.testing.assert_allclose(value.h, [0.5, 1.5, 2.5, 0.5, 2.0, 2.0])
    assert task.gain == 4


@pytest.mark.parametrize(
    "spec, words",
    [
        (dict(type="position", frame="nowhere", target=[0, 0]), "unknown frame"),
        (dict(type="position", frame="ee", target=[0, 0, 1]), "2-D"),
        (dict(type="joint_limits", lower=[0, 0], upper=[1, 1]), "2 limits given"),
        (dict(type="orientation", frame="ee", axis=[0, 0, 1], direction=[1, 0, 0]), "planar robot needs"),
    ],
)
def test_tasks_that_do_not_fit_the_robot(spec, words):
    task = task_from_spec({"name": "t", **spec})
    with pytest.raises(ValueError, match=words):
        task.validate(PlanarArm())


@pytest.mark.parametrize(
    "spec, words",
    [
        ("not a dict", "mapping"),
        ({"type": "position"}, "needs a `name`"),
        ({"name": "a b", "type": "position"}, "may use only"),
        ({"name": "p", "type": "teleport"}, "unknown type 'teleport'"),
        ({"name": "p", "type": "position", "frame": "ee"}, "^target \\(task 'p'\\): missing; give target"),
        ({"name": "p", "type": "position", "frame": "ee", "target": [0, "x"]}, "list of numbers"),
        ({"name": "p", "type": "position", "frame": "ee", "target": [0, 1], "kk": 2}, "unknown parameter"),
        (
            {"name": "p", "type": "position", "frame": "ee", "target": [0, 1], "gain": -1},
            "^gain \\(task 'p'\\): must be a positive",
        ),
        (
            {"name": "v", "type": "look_at", "frame": "camera", "desired": [0, 0, 1], "source": "radar"},
            "^source \\(task 'v'\\): must be one of geometry, vision",
        ),
        ({"name": "l", "type": "joint_limits", "lower": [1], "upper": [0]}, "lower < upper"),
    ],
)
def test_bad_descriptions_get_clear_errors(spec, words):
    with pytest.raises(TaskSpecError, match=words):
        task_from_spec(spec)


def test_spec_round_trip():
    for spec in PLANAR_SPECS + SPATIAL_SPECS:
        task = task_from_spec({"name": "t", **spec})
        again = task_from_spec(task.spec())
        assert _same(again.spec(), task.spec())


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float):
        return a == pytest.approx(b, rel=1e-12)
    return a == b


def test_point_robot_is_identity():
    robot = PointRobot()
    robot.update(np.array([-2.0, 0.0]))
    np.testing.assert_allclose(robot.position("ee"), [-2, 0])
    np.testing.assert_allclose(robot.jacobian("ee"), np.eye(2))


DRIFT_SPECS = [
    (PlanarArm, dict(type="position", frame="link2", target=[0.5, 0.5])),
    (
        PlanarArm,
        dict(
            type="coordinate",
            frame="ee",
            axis="y",
            target={"type": "sine", "center": [0.2], "amplitude": [0.1], "frequency_hz": 0.3},
        ),
    ),
    (
        spatial_arm,
        dict(
            type="position",
            frame="tool",
            target={"type": "sine", "center": [0.3, 0.2, 0.8], "amplitude": [0.1, 0, 0.1], "frequency_hz": 0.4},
        ),
    ),
    (spatial_arm, dict(type="coordinate", frame="mid", axis="z", target=0.45, k=100)),
]


@pytest.mark.parametrize("make_model, spec", DRIFT_SPECS, ids=lambda x: x["type"] if isinstance(x, dict) else "")
def test_analytic_drift_matches_the_derivative_of_hdot(make_model, spec):
    """d/dt [dh/dq qd + dh/dt] at zero joint acceleration, from J-dot qd, against a central difference."""
    model = make_model()
    task = task_from_spec({"name": "t", **spec})
    for _ in range(5):
        q, qd, t, eps = RNG.uniform(-1.5, 1.5, model.nq), RNG.uniform(-2, 2, model.nq), float(RNG.uniform(0, 3)), 1e-6
        rates = []
        for sign in (1, -1):
            model.update(q + sign * eps * qd)
            v = task.evaluate(model, t + sign * eps)
            rates.append(float(v.dh_dq[0] @ qd + v.dh_dt[0]))
        model.update(q)
        assert task.drift(model, qd, t) == pytest.approx((rates[0] - rates[1]) / (2 * eps), rel=1e-6, abs=1e-7)


# --- the registry: a type is one class, usable by name once it is defined --------------------------------
class _Tilt(Task, type_name="test_tilt"):
    """h = -1/2 k q_0^2: a type defined here, in a test module, and nowhere in the package."""

    def __init__(self, name, k=1.0, gain=1.0):
        super().__init__(name, gain)
        self.k = positive_param(k, "k", name)

    @classmethod
    def from_spec(cls, name, params):
        return cls(name, params.pop("k", 1.0), params.pop("gain", 1.0))

    def evaluate(self, model, t):
        grad = np.zeros(model.nq)
        grad[0] = -self.k * model.q[0]
        return scalar(-0.5 * self.k * model.q[0] ** 2, grad)

    def params(self):
        return {"k": self.k}


def test_a_task_class_defined_anywhere_is_usable_by_name():
    assert task_type("test_tilt") is _Tilt and "test_tilt" in TASK_TYPES.names()
    task = task_from_spec({"name": "tilt", "type": "test_tilt", "k": 3})
    assert isinstance(task, _Tilt) and task.spec() == {"name": "tilt", "type": "test_tilt", "k": 3.0, "gain": 1.0}
    with pytest.raises(TaskSpecError, match=r"unknown parameter.*frame"):
        task_from_spec({"name": "tilt", "type": "test_tilt", "frame": "ee"})


def test_a_type_name_belongs_to_one_class():
    with pytest.raises(TypeError, match=r"'position' is already defined by esb_core\.tasks\.position\.PositionTask"):

        class Other(Task, type_name="position"):
            pass


def test_task_modules_from_the_environment_are_imported_once(tmp_path, monkeypatch):
    (tmp_path / "my_esb_types.py").write_text(
        "from esb_core.limits import JointVelocityLimit\n\n"
        "class CrawlLimit(JointVelocityLimit, type_name='test_crawl'):\n"
        "    '''JointVelocityLimit under another name.'''\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("ESB_TASK_MODULES", " my_esb_types , ")
    monkeypatch.setattr(spec_module, "_modules_loaded", False)
    assert is_limit_spec({"name": "c", "type": "test_crawl"})  # the look-up imports the module first
    assert limit_from_spec({"name": "c", "type": "test_crawl", "max": [1.0, 2.0]}).bounds()[1].tolist() == [1, 2]
    monkeypatch.setenv("ESB_TASK_MODULES", "no_such_esb_module")
    monkeypatch.setattr(spec_module, "_modules_loaded", False)
    with pytest.raises(TaskSpecError, match=r"ESB_TASK_MODULES: cannot import 'no_such_esb_module'.*PYTHONPATH"):
        load_task_modules()


# --- what a spec may hold -----------------------------------------------------------------------------
POSITION = {"name": "p", "type": "position", "frame": "ee", "target": [0.5, 0.5]}


@pytest.mark.parametrize("key", ["k", "gain"])
@pytest.mark.parametrize(
    "value",
    [float("nan"), float("inf"), -float("inf"), 1e300, 10**400, 1e6 * 1.01, 0, -5, True, "2", None, [1.0]],
    ids=lambda v: repr(v)[:12],
)
def test_gains_must_be_finite_positive_and_at_most_the_documented_maximum(key, value):
    with pytest.raises(TaskSpecError, match=f"^{key} \\(task 'p'\\): must be a positive number of at most 1e\\+06"):
        task_from_spec({**POSITION, key: value})


def test_the_largest_gain_is_accepted():
    assert task_from_spec({**POSITION, "k": spec_module.MAX_GAIN, "gain": spec_module.MAX_GAIN}).k == 1e6


@pytest.mark.parametrize(
    "spec_",
    [
        {**POSITION, "target": [True, False]},
        {**POSITION, "target": ["0.5", 0.5]},
        {**POSITION, "target": [[0.5, 0.5]]},
        {**POSITION, "target": []},
        {**POSITION, "target": [10**400, 0]},
        {**POSITION, "target": {"type": "sine", "center": [0, 0], "amplitude": [True, 0]}},
        {"name": "z", "type": "coordinate", "frame": "ee", "axis": "y", "target": True},
        {"name": "l", "type": "joint_limits", "lower": [False] * 3, "upper": [True] * 3},
        {"name": "v", "type": "look_at", "frame": "ee", "desired": [True, 0], "source": "vision"},
    ],
    ids=range(9),
)
def test_targets_must_be_numbers_booleans_are_not(spec_):
    with pytest.raises(TaskSpecError, match=r"list of numbers|too large"):
        task_from_spec(spec_)


@pytest.mark.parametrize(
    "spec_, words",
    [
        ({**POSITION, "target": {"type": "sine", "center": [0, 0], "amplitude": [0, 0], "period": 2}}, "unknown key"),
        (
            {**POSITION, "target": {"type": "sine", "center": [0, 0], "amplitude": [0, 0], "frequency_hz": True}},
            "must be a number",
        ),
        ({**POSITION, "frame": ["ee"]}, "^frame \\(task 'p'\\): must be a non-empty string"),
        (
            {"name": "z", "type": "coordinate", "frame": "ee", "axis": ["z"], "target": 0.4},
            "^axis \\(task 'z'\\): must be one of x, y, z",
        ),
        (
            {"name": "v", "type": "look_at", "frame": "ee", "desired": [1, 0], "source": "vision", "max_age": -1},
            "^max_age \\(task 'v'\\): must be a positive",
        ),
        ({"name": "l", "type": "joint_limits", "lower": [0], "upper": [1], "k": 2, "gain": 2}, "not both"),
        ({"name": "o", "type": "orientation", "frame": "ee", "axis": [0, 0, 0], "direction": [1, 0, 0]}, "non-zero"),
    ],
)
def test_other_bad_parameters(spec_, words):
    with pytest.raises(TaskSpecError, match=words):
        task_from_spec(spec_)


@pytest.mark.parametrize(
    "name, words",
    [
        ("empty", "'empty' is reserved for the empty stack"),
        ("p<1", "may use only"),
        ("p 1", "may use only"),
        ("é", "may use only"),
        ("p\n", "may use only"),
        ("x" * 65, "longer than 64"),
        ("", "needs a `name`"),
        (7, "needs a `name`"),
    ],
)
def test_names_the_stack_syntax_cannot_parse_are_refused(name, words):
    with pytest.raises(TaskSpecError, match=words):
        task_from_spec({**POSITION, "name": name})
    with pytest.raises(TaskSpecError, match=words):
        limit_from_spec({"name": name, "type": "joint_velocity_limits", "max": [1.0]})


def test_nesting_depth_is_counted_without_recursion():
    assert spec_module.nesting_depth('{"a": [1, {"b": "[[[[ not ]]]] counted \\" [["}]}') == 3
    assert spec_module.nesting_depth("[" * 100_000 + "]" * 100_000) == 100_000
    with pytest.raises(TaskSpecError, match="nested 2000 levels deep"):
        spec_module.check_spec_text("[" * 2000 + "]" * 2000)
    with pytest.raises(TaskSpecError, match="more than the 65536"):
        spec_module.check_spec_text(json.dumps({**POSITION, "pad": "x" * 70_000}))
    sine = {"type": "sine", "center": [0, 0], "amplitude": [1, 0]}
    spec_module.check_spec_text(json.dumps([{**POSITION, "target": sine}]))  # a list of specs, as `esb task add`


# --- input limits: not tasks ------------------------------------------------------------------------------
def test_joint_velocity_limits_are_an_input_limit_not_a_task():
    limit = limit_from_spec({"name": "slow", "type": "joint_velocity_limits", "max_deg_s": [90, 180]})
    assert isinstance(limit, JointVelocityLimit) and not isinstance(limit, Task)
    np.testing.assert_allclose(limit.bounds()[1], [np.pi / 2, np.pi])
    np.testing.assert_allclose(limit.bounds()[0], -limit.bounds()[1])
    assert limit_from_spec(limit.spec()).spec() == limit.spec()
    assert is_limit_spec(limit.spec()) and not is_limit_spec(POSITION) and not is_limit_spec("slow")
    with pytest.raises(TaskSpecError, match="unknown type 'joint_velocity_limits'"):
        task_from_spec(limit.spec())
    with pytest.raises(TaskSpecError, match="2 bounds given, the robot has 3 joints"):
        limit.validate(PlanarArm())
