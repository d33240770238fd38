"""Robot and scene descriptions shared by the simulator, the controller and vision: model files, joint
names, limits, frames and the AprilTag."""

from pathlib import Path

SCENARIO_DIR = Path(__file__).parent / "scenarios"  # the shipped scenarios (paper.yaml, paper_short.yaml)


DEFAULT_SCENARIO_NAME = "default"  # the default scenario of ESB_MODEL's arm (paper for the iiwa 7)


def scenario_path(path_or_name: str | Path) -> Path | None:
    """A scenario file: the path itself when it exists, else the shipped scenario of that name ("paper",
    "paper_short.yaml", or "default": the default scenario of the arm ESB_MODEL names); None when neither
    exists."""
    if str(path_or_name) == DEFAULT_SCENARIO_NAME:
        from esb_robots.catalog import default_scenario_from_env  # the catalog reads the arms' files

        path_or_name = default_scenario_from_env()
    path = Path(path_or_name)
    if path.exists():
        return path
    for candidate in (SCENARIO_DIR / path.name, SCENARIO_DIR / f"{path.name}.yaml"):
        if candidate.exists():
            return candidate
    return None


def shipped_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
