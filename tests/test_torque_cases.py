"""Every claim of the torque-mode reproduction cases holds with the default parameters."""

import pytest

from esb_common.reproduce import CASES, merge_params


@pytest.mark.slow
@pytest.mark.parametrize("name", ["torque", "saturation", "hqp"])
def test_case_claims(name):
    case = CASES[name]
    result = case.run(merge_params(case, {}))
    claims = result.summary["claims"]
    assert claims and all(claims.values()), {k: v for k, v in claims.items() if not v}
    for key in ("case", "params", "q_final", "h_final", "v_final_norm", "min_safety_h", "u_max_abs", "qp_per_cycle",
                "solve_us_median", "solve_us_p99"):
        assert key in result.summary
    assert "t" in result.series and "u_bound" in result.series
