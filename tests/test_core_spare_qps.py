"""Spare QPs: prepared ahead of need (the service's idle time), taken at a stack change, same answers."""

import numpy as np

from esb_core.controller import SPARE_QPS, ControllerConfig, EsbController
from esb_core.models import PlanarArm
from esb_core.qp import QPWeights
from esb_core.tasks import task_from_spec

DT = 0.01


def _controller() -> EsbController:
    tasks = [
        task_from_spec(dict(name=n, type="position", frame="ee", target=p))
        for n, p in (("a", [0.5, 1.0]), ("b", [-0.2, -1.2]), ("c", [-0.25, 0.0]))
    ]
    return EsbController(PlanarArm(), tasks, ControllerConfig(weights=QPWeights(kappa=1e3), transition_time=0.5))


def _run(ctl: EsbController, spares: bool) -> tuple[np.ndarray, list[int]]:
    q, us, built = np.array([0.3, 0.4, 0.5]), [], []
    for k in range(300):
        t = k * DT
        if k in (20, 120, 200):
            ctl.set_stack({20: "a < b", 120: "b < a < c", 200: "c < a"}[k], t)
        step = ctl.step(q, t)
        us.append(step.u)
        q = q + step.u * DT
        while spares and ctl.prepare_step():  # as the service does while it waits for the next state
            built.append(k)
    return np.array(us), built


def test_spares_give_the_same_commands_and_are_refilled_after_use():
    plain, _ = _run(_controller(), spares=False)
    ctl = _controller()
    spared, built = _run(ctl, spares=True)
    np.testing.assert_array_equal(spared, plain)  # a spare is a fresh QP: bit for bit the same answers
    assert 0 in built  # all prepared after the first cycle...
    assert {20, 120, 200} <= set(built)  # ...and each one taken by a stack change is replaced
    assert not ctl.prepare_step()  # nothing missing now
    sizes = len(ctl.tasks) + 1  # stacks of 0..3 tasks
    assert sum(len(s) for s in ctl._spares.values()) == sizes * SPARE_QPS


def test_a_new_safety_task_discards_the_spares():
    ctl = _controller()
    while ctl.prepare_step():
        pass
    ctl.add_task(task_from_spec(dict(name="limits", type="joint_limits", lower=[-2.0] * 3, upper=[2.0] * 3)))
    assert ctl.prepare_step()  # the old ones had no rows for the new safety task
    ctl.set_stack("a < b", 0.0)
    step = ctl.step(np.array([0.3, 0.4, 0.5]), 0.0)
    assert step.ok and len(step.safety["limits"].h) == 6
