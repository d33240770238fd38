"""`esb config show` and `esb config check`: the resolved default, one line per problem with its path, exit codes."""

from __future__ import annotations

import json

import yaml

from esb_config.load import load
from esb_config.models import System
from esb_config.resolve import resolve
from esb_supervisor.cli import main


def esb(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_show_json_prints_the_resolved_default(capsys, tmp_path):
    code, out, _ = esb(capsys, "config", "show", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["robots"][0]["name"] == "iiwa" and data["robots"][0]["scenario"] == "paper"
    assert data["robots"][0]["controller"]["weights"] == {"l_delta": 300.0, "l_v": 10.0, "kappa": 10000.0}
    (tmp_path / "system.json").write_text(out)
    assert load(tmp_path / "system.json") == resolve(System())


def test_show_yaml_of_a_file_fills_in_its_defaults(capsys, tmp_path):
    path = tmp_path / "system.yaml"
    path.write_text("robots:\n  - model: panda\n    controller: {solver: daqp}\n")
    code, out, _ = esb(capsys, "config", "show", "-f", str(path))
    (robot,) = yaml.safe_load(out)["robots"]
    assert code == 0 and (robot["name"], robot["controller"]["solver"], robot["scenario"]) == (
        "panda",
        "daqp",
        "paper_panda",
    )


def test_check_reports_each_problem_on_one_line_and_fails(capsys, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("robots:\n  - controller: {weights: {kappa: -5}, bogus: 1}\n    mode: position\n")
    code, out, err = esb(capsys, "config", "check", str(path))
    assert code == 1 and out == ""
    assert sorted(err.splitlines()) == sorted(
        [
            f"{path}: robots[0].controller.weights.kappa: must be > 1, got -5",
            f"{path}: robots[0].controller.bogus: unknown key (a typo? `esb config show` lists every key)",
            f"{path}: robots[0].mode: must be one of 'velocity' or 'torque', got 'position'",
        ]
    )
    assert "Traceback" not in err


def test_check_of_a_good_file_says_what_it_describes(capsys, tmp_path):
    path = tmp_path / "good.yaml"
    path.write_text("network: {router: tcp/127.0.0.1:17448}\n")
    code, out, _ = esb(capsys, "config", "check", str(path))
    assert (
        code == 0
        and out.strip() == f"{path}: ok: 1 robot(s): iiwa (iiwa7, simulator, on local); router tcp/127.0.0.1:17448"
    )


def test_show_of_a_bad_file_is_a_user_error(capsys, tmp_path):
    code, _, err = esb(capsys, "config", "show", "-f", str(tmp_path / "missing.yaml"))
    assert code == 2 and err.splitlines()[-1] == f"{tmp_path / 'missing.yaml'}: no such file"
