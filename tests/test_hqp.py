"""The HQP baseline: strict priorities and hard box bounds."""

import numpy as np
import pytest

from esb_core.hqp import HierarchicalQP, hqp_torque_controller
from esb_core.models import PlanarArm
from esb_core.qp import Prioritization, PrioritizedQP, QPWeights
from esb_core.reproduce.torque_cases import TORQUE_DEFAULTS, _halves, _max_step, _run_swap, _top_task_claims, _window
from esb_core.tasks.position import PositionTask
from esb_core.tasks.trajectory import trajectory_from_spec
from esb_core.torque import TorqueBound, TorqueConfig


@pytest.mark.parametrize("solver", ["osqp", "daqp"])
def test_a_feasible_top_level_is_not_disturbed_by_a_conflicting_lower_one(solver):
    hqp = HierarchicalQP(2, 2, 0, -np.full(2, 5.0), np.full(2, 5.0), solver)
    a = np.array([[1.0, 0.0], [-1.0, 0.0]])  # u_x >= 1, then u_x <= -2: they conflict
    b = np.array([1.0, 2.0])
    sol = hqp.solve(a, b)
    assert sol.ok
    assert sol.u[0] == pytest.approx(1.0, abs=1e-5)  # the top level is met exactly
    assert sol.delta == pytest.approx([0.0, 3.0], abs=1e-5)
    # ESB's relaxed QP (13) on the same rows lets the top slack grow a little: the difference HQP removes
    esb = PrioritizedQP(2, 2, 0, Prioritization.RELAXED, QPWeights(kappa=10.0), solver=solver).solve(a, b)
    assert esb.delta[0] > 1e-3


def test_box_bounds_are_hard_and_the_last_level_minimises_the_input():
    hqp = HierarchicalQP(2, 1, 1, -np.full(2, 5.0), np.full(2, 5.0), "daqp")
    sol = hqp.solve(np.array([[1.0, 0.0]]), np.array([10.0]), np.array([[0.0, 1.0]]), np.array([-1.0]))
    assert sol.ok
    np.testing.assert_allclose(sol.u, [5.0, 0.0], atol=1e-6)  # box-limited; u_y free, so 0
    assert sol.delta[0] == pytest.approx(5.0, abs=1e-5)
    assert [s[0] for s in hqp.sizes()] == [3, 2]  # one QP per level plus the final one


def test_hqp_torques_on_the_torque_swap_are_as_smooth_as_esb():
    # Undamped lower levels jumped between vertices of the joint-limit rows: 17 Nm per cycle in the blend,
    # 53 Nm outside it, and 6 infeasible last levels; ESB's largest steps are 0.006 / 0.04 Nm.
    p = dict(TORQUE_DEFAULTS)
    _, esb = _run_swap(p)
    _, hqp = _run_swap(p, hqp_torque_controller, TorqueBound.NONE)
    window = _window(p, esb)
    assert np.all(hqp["ok"] == 1)
    for mask in (window, ~window):
        assert _max_step(hqp["tau"], mask) < 2.0 * _max_step(esb["tau"], mask)
    assert all(_top_task_claims(_halves(p, hqp)).values())  # strict priority kept


def test_the_hqp_controller_bounds_torques_in_its_qps_only():
    """Its boxes are the bound: a configured integral bound is not applied on top (the baseline's definition)."""
    task = PositionTask("p", 2.0, frame="ee", target=trajectory_from_spec([0.8, 0.8], "p"))
    ctl = hqp_torque_controller(PlanarArm(), [task], TorqueConfig(u_max=5.0))
    ctl.set_stack("p", 0.0)
    step = ctl.step(np.array([0.5, 0.3, 0.3]), 0.0, np.zeros(3))
    assert step.ok and np.array_equal(step.command, step.u) and np.abs(step.u).max() <= 5.0 + 1e-6
