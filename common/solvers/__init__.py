from esb_common.solvers.base import QPResult, QPSolver
from esb_common.solvers.daqp_solver import DaqpSolver
from esb_common.solvers.osqp_solver import OsqpSolver

SOLVERS = {"osqp": OsqpSolver, "daqp": DaqpSolver}


def make_solver(name: str) -> QPSolver:
    try:
        return SOLVERS[name]()
    except KeyError:
        raise ValueError(f"unknown QP solver {name!r}; available: {', '.join(SOLVERS)}") from None


__all__ = ["SOLVERS", "DaqpSolver", "OsqpSolver", "QPResult", "QPSolver", "make_solver"]
