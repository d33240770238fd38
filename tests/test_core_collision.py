"""The collision tasks (distance, self_collision): h = d - d_min and its gradients against finite differences, for
every obstacle shape, a moving obstacle's dh/dt, the closest pair's switch, and the specs' one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.tasks import TaskKind, TaskSpecError, task_from_spec
from esb_robots.catalog import load_arm
from esb_robots.pinocchio_arm import arm_geometry, arm_model


@pytest.fixture(scope="module")
def iiwa() -> tuple[PinocchioModel, np.ndarray]:
    arm = load_arm("iiwa7")
    return PinocchioModel(arm_model(arm), geometry=arm_geometry(arm), home=arm.q0), arm.q0.copy()


def fd_dq(model: PinocchioModel, task, q: np.ndarray, t: float = 0.0, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for j in range(q.size):
        dq = np.zeros(q.size)
        dq[j] = eps
        model.update(q + dq)
        up = task.evaluate(model, t).h
        model.update(q - dq)
        cols.append((up - task.evaluate(model, t).h) / (2 * eps))
    model.update(q)
    return np.array(cols).T


SHAPES = {
    "sphere": [0.05],
    "box": [0.05, 0.08, 0.1],
    "capsule": [0.04, 0.1],
    "cylinder": [0.04, 0.1],
    "plane": None,
}


@pytest.mark.parametrize("shape", SHAPES)
def test_distance_gradient_matches_finite_differences(iiwa, shape):
    model, q0 = iiwa
    model.update(q0)
    ee = model.position("ee")
    spec = {"name": "obs", "type": "distance", "shape": shape, "rpy": [0.3, -0.2, 0.5], "detect": 10.0}
    if SHAPES[shape] is None:  # a tilted floor under the arm's hand
        spec["position"] = (ee - [0.0, 0.0, 0.25]).tolist()
    else:
        spec["position"] = (ee + np.array([0.18, 0.05, -0.1])).tolist()
        spec["size"] = SHAPES[shape]
    task = task_from_spec(spec)
    task.validate(model)
    value = task.evaluate(model, 0.0)
    assert task.kind is TaskKind.SAFETY and value.h.size == value.dh_dq.shape[0] > 1
    # coal's GJK (every pair but sphere-capsule) ends within ~1e-9 m of the distance here: 1e-4 of 0.1-0.5 entries
    np.testing.assert_allclose(value.dh_dq, fd_dq(model, task, q0), atol=1e-4)


def test_moving_obstacle_dh_dt_matches_finite_differences(iiwa):
    model, q0 = iiwa
    model.update(q0)
    start = model.position("ee") + np.array([0.2, 0.0, 0.0])
    task = task_from_spec(
        {"name": "ball", "type": "distance", "shape": "sphere", "size": [0.05],
         "position": {"type": "sine", "center": start.tolist(), "amplitude": [0.05, 0.1, 0.0], "frequency_hz": 0.3}}
    )  # fmt: skip
    task.validate(model)
    t, eps = 0.7, 1e-6
    numeric = (task.evaluate(model, t + eps).h - task.evaluate(model, t - eps).h) / (2 * eps)
    np.testing.assert_allclose(task.evaluate(model, t).dh_dt, numeric, atol=1e-6)
    assert np.abs(numeric).max() > 0.01  # the obstacle does move


def test_closest_pair_switch_gradient_is_the_closest_pairs_on_each_side(iiwa):
    """One row (hard: false) = the closest pair; along a joint path the closest body changes: h is continuous
    there and on each side its gradient is the one-sided finite difference."""
    model, q0 = iiwa
    model.update(q0)
    task = task_from_spec(
        {"name": "wall", "type": "distance", "shape": "box", "size": [0.02, 0.5, 0.5], "hard": False,
         "position": (model.position("ee") + np.array([0.25, 0.0, 0.0])).tolist()}
    )  # fmt: skip
    task.validate(model)
    assert task.kind is TaskKind.STABILITY
    direction = np.zeros(q0.size)
    direction[3] = 1.0  # the elbow: the hand and the forearm trade places as the closest body
    closest = []
    for s in np.linspace(-1.0, 1.0, 81):
        model.update(q0 + s * direction)
        task.evaluate(model, 0.0)
        closest.append(task.closest.body)
    switches = [k for k in range(1, len(closest)) if closest[k] != closest[k - 1]]
    assert switches, f"no switch of the closest body along the path: {set(closest)}"
    grid = np.linspace(-1.0, 1.0, 81)
    lo, hi = grid[switches[0] - 1], grid[switches[0]]
    for _ in range(40):  # the switch, by bisection
        mid = 0.5 * (lo + hi)
        model.update(q0 + mid * direction)
        task.evaluate(model, 0.0)
        lo, hi = (mid, hi) if task.closest.body == closest[switches[0] - 1] else (lo, mid)
    s_star, eps, step = 0.5 * (lo + hi), 1e-3, 1e-6

    def h(s: float) -> float:
        model.update(q0 + s * direction)
        return float(task.evaluate(model, 0.0).h[0])

    for side in (-1.0, 1.0):
        s = s_star + side * eps
        model.update(q0 + s * direction)
        analytic = float(task.evaluate(model, 0.0).dh_dq[0] @ direction)
        assert analytic == pytest.approx((h(s + step) - h(s - step)) / (2 * step), abs=1e-5)
    assert abs(h(s_star - 1e-9) - h(s_star + 1e-9)) < 1e-7  # continuous across the switch
    model.update(q0)


@pytest.mark.parametrize("name", ["iiwa7", "panda", "ur5", "xarm7", "fr3"])
def test_self_collision_gradient_and_default_pairs(name):
    arm = load_arm(name)
    model = PinocchioModel(arm_model(arm), geometry=arm_geometry(arm), home=arm.q0)
    task = task_from_spec({"name": "self", "type": "self_collision", "detect": 10.0})  # every pair computed
    task.validate(model)
    pairs = task.pair_names()
    assert pairs and len(pairs) == len(set(pairs))
    q = arm.q0 + 0.1 * np.sin(np.arange(arm.q0.size))
    model.update(q)
    value = task.evaluate(model, 0.0)
    assert np.all(value.h > -task.d_min), "a default pair touches at (near) the start posture"
    # GJK ends within ~1e-9 m of the distance (on the meshes' qhull hulls too): 1e-4 of 0.1-0.5 entries
    np.testing.assert_allclose(value.dh_dq, fd_dq(model, task, q), atol=1e-4)


S = {"shape": "sphere", "size": [1.0], "position": [0, 0, 0]}


def test_pairs_beyond_detect_are_constant_rows_below_their_true_h(iiwa):
    """A pair whose bounding spheres are farther apart than `detect` gives h = detect - d_min and no gradient: at
    most its true h (conservative) and a row the QP never meets; the near pairs are as with every pair computed."""
    model, q0 = iiwa
    model.update(q0)
    spec = {"name": "ball", "type": "distance", "shape": "sphere", "size": [0.05], "d_min": 0.02,
            "position": (model.position("ee") + np.array([0.15, 0.0, 0.0])).tolist()}  # fmt: skip
    full, cut = task_from_spec({**spec, "detect": 10.0}), task_from_spec({**spec, "detect": 0.1})
    for task in (full, cut):
        task.validate(model)
    every, some = full.evaluate(model, 0.0), cut.evaluate(model, 0.0)
    far = np.all(some.dh_dq == 0.0, axis=1) & np.isclose(some.h, 0.1 - 0.02)
    assert far.any() and not far.all()
    assert np.all(some.h[far] <= every.h[far])
    np.testing.assert_array_equal(some.h[~far], every.h[~far])
    np.testing.assert_array_equal(some.dh_dq[~far], every.dh_dq[~far])
    assert cut.closest == full.closest
    with pytest.raises(TaskSpecError, match=r"detect \(task 'ball'\): must be more than d_min"):
        task_from_spec({**spec, "detect": 0.01})


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({"shape": "sphere", "position": [1, 0, 0]}, "size (task 'obs'): a sphere needs a size of 1 entry [m], got 0"),
        ({"shape": "plane", "position": [0, 0, 0], "size": [1]}, "size (task 'obs'): a plane takes no size, got 1"),
        ({"shape": "cone", "size": [1], "position": [0, 0, 0]}, "shape (task 'obs'): must be one of sphere, box"),
        ({"shape": "sphere", "size": [-1], "position": [0, 0, 0]}, "size (task 'obs'): every entry must be a positive"),
        ({"shape": "sphere", "size": [0.1], "position": [0, 0]}, "position (task 'obs'): must have 3 entries"),
        (
            {"shape": "sphere", "size": [1], "position": [0, 0, 0], "d_min": -0.1},
            "d_min (task 'obs'): must be at least",
        ),
        (
            {"shape": "sphere", "size": [1], "position": [0, 0, 0], "links": "link3"},
            "links (task 'obs'): must be a list",
        ),
    ],
)
def test_distance_spec_errors_say_what_is_wrong(spec, message):
    with pytest.raises(TaskSpecError) as err:
        task_from_spec({"name": "obs", "type": "distance", **spec})
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_unknown_link_and_bad_pair_are_one_line_errors(iiwa):
    model, _ = iiwa
    task = task_from_spec({"name": "o", "type": "distance", "shape": "sphere", "size": [0.1],
                           "position": [1, 0, 0], "links": ["link9"]})  # fmt: skip
    with pytest.raises(TaskSpecError, match=r"links \(task 'o'\): no collision body on link9; the links with one"):
        task.validate(model)
    with pytest.raises(TaskSpecError, match=r'pairs\[0\] \(task \'s\'\): must be "link_a:link_b"'):
        task_from_spec({"name": "s", "type": "self_collision", "pairs": ["link1"]})
    bad = task_from_spec({"name": "s", "type": "self_collision", "pairs": ["link1:nolink"]})
    with pytest.raises(TaskSpecError, match=r"pairs\[0\] \(task 's'\): no collision body on nolink"):
        bad.validate(model)


_VALUES = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=8,
)


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from(["distance", "self_collision"]),
    st.dictionaries(
        st.sampled_from(["shape", "size", "position", "rpy", "links", "pairs", "d_min", "hard", "gain", "extra"]),
        _VALUES | st.sampled_from(["sphere", "box", "plane"]),
        max_size=6,
    ),
)
def test_collision_specs_either_build_or_say_why(type_name, params):
    try:
        task = task_from_spec({"name": "c", "type": type_name, **params})
    except TaskSpecError as exc:
        assert str(exc) and "\n" not in str(exc)
    else:
        assert task.d_min >= 0.0
