"""The layout's rules, read from the sources: where each package lives, and who may import what.

* Every first-party package resolves to the folder of its import name in this checkout (the editable
  install is a plain .pth path install that Python and static tools follow alike).
* No product package imports esb_testing (synthetic logs and tag images are test fixtures).
* esb_core does no I/O: it imports neither the transport and log libraries nor esb_runtime nor a service.
* No common package imports a service: what the services and the tools share lives in common/.
* No service imports another, but for two exceptions: the in-process runner, esb_inprocess, which composes the
  services' cycles (and esb_supervisor, which starts it for `esb up --in-process` and `esb sweep`), and the
  `esb` command (esb_supervisor.cli), which lists the tools' subcommands (esb_tools); the tools import nothing of
  the supervisor's: launching a system and looking at one are apart.
"""

from __future__ import annotations

import ast
import importlib.util
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {
    "esb_config": "common/esb_config",
    "esb_core": "common/esb_core",
    "esb_runtime": "common/esb_runtime",
    "esb_robots": "common/esb_robots",
    "esb_testing": "common/esb_testing",
    "esb_simulator": "services/simulator/esb_simulator",
    "esb_vision": "services/vision/esb_vision",
    "esb_controller": "services/controller/esb_controller",
    "esb_recorder": "services/recorder/esb_recorder",
    "esb_supervisor": "services/supervisor/esb_supervisor",
    "esb_tools": "services/tools/esb_tools",
    "esb_franka": "services/franka/esb_franka",
    "esb_inprocess": "services/inprocess/esb_inprocess",
}
PRODUCT = [name for name in PACKAGES if name != "esb_testing"]
COMMON = [name for name, folder in PACKAGES.items() if folder.startswith("common/")]
SERVICES = [
    "esb_simulator",
    "esb_vision",
    "esb_controller",
    "esb_recorder",
    "esb_supervisor",
    "esb_tools",
    "esb_franka",
    "esb_inprocess",
]
# The one exception to "no service imports another": the in-process runner (esb_inprocess) composes the cycles of
# the services it runs in one process (and reads their logs with esb_tools, for `esb sweep`'s summary), and
# `esb up --in-process` / `esb sweep` (esb_supervisor) start it by import.
COMPOSED = {"esb_simulator", "esb_vision", "esb_controller", "esb_recorder", "esb_supervisor", "esb_tools"}
# And the `esb` command names the tools' command modules (esb_supervisor.cli.COMMAND_MODULES).
EXCEPTIONS = {"esb_inprocess": COMPOSED, "esb_supervisor": {"esb_inprocess", "esb_tools"}}
# What "no I/O" keeps out of esb_core: transport, log and live-view libraries, the runtime, the services.
NOT_IN_CORE = {
    "zenoh",
    "mcap",
    "mcap_protobuf",
    "foxglove",
    "foxglove_schemas_protobuf",
    "esb_runtime",
    "esb_testing",
    *SERVICES,
}


def _imports(path: Path) -> Iterator[tuple[int, str]]:
    """(line, top-level module) of every absolute import in a file, function-level ones and
    importlib.import_module("...") with a literal name included."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.lineno, node.module.split(".")[0]
        elif isinstance(node, ast.Call) and (module := _literal_import(node)):
            yield node.lineno, module.split(".")[0]


def _literal_import(call: ast.Call) -> str | None:
    """The module that importlib.import_module("x.y") or __import__("x.y") names, if it is a literal."""
    func = call.func
    name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else None
    if name in ("import_module", "__import__") and call.args and isinstance(call.args[0], ast.Constant):
        value = call.args[0].value
        return value if isinstance(value, str) else None
    return None


def _sources(package: str) -> list[Path]:
    files = sorted((ROOT / PACKAGES[package]).rglob("*.py"))
    assert files, f"no sources found for {package} in {PACKAGES[package]}"
    return files


def _offending(package: str, forbidden: set[str]) -> list[str]:
    return [
        f"{path.relative_to(ROOT)}:{line}: imports {module}"
        for path in _sources(package)
        for line, module in _imports(path)
        if module in forbidden
    ]


@pytest.mark.parametrize("package", PACKAGES)
def test_package_resolves_to_its_folder_in_this_checkout(package):
    spec = importlib.util.find_spec(package)
    assert spec is not None and spec.origin is not None, f"{package} is not importable: pip install -e ."
    origin = Path(spec.origin).resolve()
    assert origin == ROOT / PACKAGES[package] / "__init__.py", (
        f"{package} resolves to {origin}, not to this checkout's {PACKAGES[package]} ({ROOT}): "
        "install this checkout with pip install -e ."
    )


def test_package_list_matches_the_build_and_the_type_check():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert sorted(config["tool"]["hatch"]["build"]["targets"]["wheel"]["packages"]) == sorted(PACKAGES.values())
    assert set(PACKAGES.values()) <= set(config["tool"]["mypy"]["files"])


@pytest.mark.parametrize("package", PRODUCT)
def test_product_does_not_import_the_test_fixtures(package):
    assert _offending(package, {"esb_testing"}) == []


def test_core_does_no_io():
    assert _offending("esb_core", NOT_IN_CORE) == []


@pytest.mark.parametrize("package", COMMON)
def test_common_imports_no_service(package):
    assert _offending(package, set(SERVICES)) == []


@pytest.mark.parametrize("package", SERVICES)
def test_no_service_imports_another_service(package):
    """Each service (and the esb tools) is a shell around common/: what two of them share lives there."""
    assert _offending(package, set(SERVICES) - {package} - EXCEPTIONS.get(package, set())) == []


def test_only_the_in_process_runner_composes_services():
    """The exception is esb_inprocess's alone: it imports the services it runs, and only the `esb` command imports
    it (and lists the tools)."""
    assert set(EXCEPTIONS) == {"esb_inprocess", "esb_supervisor"}
    assert EXCEPTIONS["esb_supervisor"] == {"esb_inprocess", "esb_tools"}
    assert "esb_franka" not in EXCEPTIONS["esb_inprocess"]
    for package in set(SERVICES) - set(EXCEPTIONS):
        assert _offending(package, {"esb_inprocess"}) == [], package


def test_the_import_scan_sees_every_form(tmp_path):
    source = tmp_path / "sample.py"
    source.write_text(
        "import zenoh.ext\nfrom mcap.reader import x\nfrom . import near\n"
        "def f():\n    import esb_runtime\n    importlib.import_module('esb_testing.tag_images')\n"
    )
    assert sorted(module for _, module in _imports(source)) == ["esb_runtime", "esb_testing", "mcap", "zenoh"]
