"""Robot and scene descriptions shared by the simulator, the controller and vision: model files, joint
names, limits, frames and the AprilTag."""

from pathlib import Path

SCENARIO_DIR = Path(__file__).parent / "scenarios"  # the shipped scenarios (paper.yaml, paper_short.yaml)


def scenario_path(path_or_name: str | Path) -> Path | None:
    """A scenario file: the path itself when it exists, else the shipped scenario of that name ("paper",
    "paper_short.yaml"); None when neither exists. (An arm's own default scenario is the system file's:
    esb_config.resolve.)"""
    path = Path(path_or_name)
    if path.exists():
        return path
    for candidate in (SCENARIO_DIR / path.name, SCENARIO_DIR / f"{path.name}.yaml"):
        if candidate.exists():
            return candidate
    return None


def arm_scenario(name: str, model: str) -> str:
    """The shipped variant of scenario `name` for the arm `model`: `NAME_MODEL` where it is shipped (obstacle_ur5
    for obstacle on the ur5, as paper_ur5 is paper's), else `name` itself (a path, a name without a variant: the
    iiwa 7's are the plain names)."""
    path = Path(name)
    if path.exists() or path.suffix:
        return name
    variant = f"{name}_{model}"
    return variant if (SCENARIO_DIR / f"{variant}.yaml").exists() else name


def shipped_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
