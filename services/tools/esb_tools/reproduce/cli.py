"""`esb reproduce`: run the paper's simulations (esb_core.reproduce cases), check their claims, write json/png.

    esb reproduce --list
    esb reproduce CASE [--json FILE] [--plot FILE.png] [--set KEY=VALUE ...]
    esb reproduce all --out DIR

Exit code 0 when every claim holds, 1 otherwise, 2 for bad input (unknown case or parameter).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from esb_runtime.commands import CliError

if TYPE_CHECKING:
    from esb_core.reproduce import Case, CaseResult

# esb_core.reproduce (its cases load the controller, scipy and OSQP: about a second) is imported by the
# functions that run a case, not here: every `esb` command builds its parser from this module.


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="run the paper's simulations and check their claims",
        description="Run a simulation of the paper (Sections VI, Example 2); "
        "exit 0 when all its claims hold, 1 when one fails.",
    )
    p.add_argument("case", nargs="?", help="case name (see --list), or 'all' with --out")
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    p.add_argument("--json", metavar="FILE", help="write the summary as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="draw the paper's figure for the case")
    p.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="override a parameter (value parsed as JSON when possible, e.g. dt=0.005 q0=[0,1,0])",
    )
    p.add_argument("--out", metavar="DIR", help="with 'all': write CASE.json and CASE.png for every case here")
    p.set_defaults(func=run)


def parse_overrides(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise CliError(f"--set {item!r}: write KEY=VALUE, e.g. --set dt=0.005")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        out[key.strip()] = value
    return out


def _check_types(case: Case, params: dict[str, Any], overrides: dict[str, Any]) -> None:
    from esb_core.reproduce import ParamError

    for key, value in overrides.items():
        default = case.defaults[key]
        number = (int, float)
        if (
            isinstance(default, number)
            and not isinstance(default, bool)
            and (not isinstance(value, number) or isinstance(value, bool))
        ):
            raise ParamError(f"parameter {key!r} of case {case.name!r} must be a number, got {value!r}")
        if isinstance(default, list | tuple) and not isinstance(value, list):
            raise ParamError(
                f"parameter {key!r} of case {case.name!r} must be a list like {json.dumps(default)}, got {value!r}"
            )
        if isinstance(default, dict) and not isinstance(value, dict):
            raise ParamError(f"parameter {key!r} of case {case.name!r} must be a JSON object, got {value!r}")


def run_case(name: str, overrides: dict[str, Any]) -> CaseResult:
    from esb_core.reproduce import CASES, ParamError, merge_params

    case = CASES.get(name)
    if case is None:
        raise CliError(f"unknown case {name!r}; cases: {', '.join(CASES)} (esb reproduce --list)")
    try:
        params = merge_params(case, overrides)
        _check_types(case, params, overrides)
    except ParamError as exc:
        raise CliError(str(exc)) from None
    try:
        return case.run(params)
    except (ValueError, TypeError, KeyError, IndexError) as exc:
        # A value of the right type that the case cannot use (dt <= 0, a q0 of the wrong length, a bad stack).
        raise CliError(f"case {name!r} cannot run with {json.dumps(overrides)}: {exc}") from None


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(result: CaseResult, path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_jsonable(result.summary), indent=2) + "\n")


def report(case: Case, result: CaseResult) -> bool:
    s = result.summary
    claims = s.get("claims", {})
    print(f"{case.name}: {case.title}")
    median, p99 = s.get("solve_us_median", float("nan")), s.get("solve_us_p99", float("nan"))
    timing = f"solve {median:.0f} us median, {p99:.0f} p99"
    print(f"  {s.get('iterations', '?')} iterations, {timing}, QP failures {s.get('qp_failures', 0)}")
    if isinstance(s.get("h_final"), list) and "tasks" in s:
        print("  h_final: " + ", ".join(f"{n} {h:.3g}" for n, h in zip(s["tasks"], s["h_final"], strict=True)))
    for key in ("v_final_norm", "max_du_transition", "max_du_hard_switch", "rank_loss_at", "min_safety_h"):
        if s.get(key) is not None:
            value = s[key]
            shown = {k: f"{v:.3g}" for k, v in value.items()} if isinstance(value, dict) else value
            print(f"  {key}: {shown if not isinstance(shown, float) else f'{shown:.4g}'}")
    for name, ok in claims.items():
        print(f"  [{'ok' if ok else 'FAILED'}] {name}")
    return bool(claims) and all(claims.values())


def run(args: argparse.Namespace) -> int:
    from esb_core.reproduce import CASES

    if args.list:
        width = max(map(len, CASES), default=0)
        for name, case in CASES.items():
            print(f"{name:<{width}}  {case.title}")
        return 0
    if not args.case:
        raise CliError("name a case (esb reproduce --list), or 'all --out DIR'")
    overrides = parse_overrides(args.set)
    if args.case == "all":
        if not args.out:
            raise CliError("'esb reproduce all' needs --out DIR (it writes CASE.json and CASE.png there)")
        if overrides or args.json or args.plot:
            raise CliError("'esb reproduce all' takes only --out; run one case for --set/--json/--plot")
        return _run_all(Path(args.out))
    if args.out:
        raise CliError("--out is for 'esb reproduce all'; for one case use --json FILE and --plot FILE.png")
    result = run_case(args.case, overrides)
    ok = report(CASES[args.case], result)
    if args.json:
        write_json(result, args.json)
    if args.plot:
        from esb_tools.reproduce.plots import plot_case

        plot_case(args.case, result, args.plot)
    return 0 if ok else 1


def _run_all(out: Path) -> int:
    from esb_core.reproduce import CASES
    from esb_tools.reproduce.plots import plot_case

    out.mkdir(parents=True, exist_ok=True)
    failed = []
    for name, case in CASES.items():
        result = run_case(name, {})
        if not report(case, result):
            failed.append(name)
        write_json(result, out / f"{name}.json")
        plot_case(name, result, out / f"{name}.png")
    if failed:
        print(f"claims failed in: {', '.join(failed)}")
    return 1 if failed else 0
