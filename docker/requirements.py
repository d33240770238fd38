"""Print the project's runtime dependencies from pyproject.toml, one a line (for pip download / pip install -r):
the core's and those of the extras the image needs (`all`), each once, the project's own extras
("esb-stack[sim,vision]") expanded into what they name.

    python3 requirements.py [--build] [--extras NAME,NAME] [PYPROJECT]

--build: print the build-system requirements instead (the build backend that pip's isolated build of the
project needs, for an offline wheel folder). --extras: the extras to include (default: all).
Standard library only: the Dockerfile runs it with Debian's python3 before anything is installed."""

from __future__ import annotations

import re
import sys
import tomllib

_NAME = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[([^\]]*)\])?")


def _normalized(name: str) -> str:
    """A distribution name as PEP 503 compares them (esb_stack, ESB.Stack and esb-stack are one)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def runtime_requirements(project: dict, extras: list[str]) -> list[str]:
    """The core's requirements, then those of `extras` (expanding the project's references to its own
    extras), without repeats, in the order pyproject.toml gives them. KeyError for an unknown extra."""
    own = _normalized(project["name"])
    optional = project.get("optional-dependencies", {})
    out: list[str] = []
    seen_extras: set[str] = set()

    def add(requirements: list[str]) -> None:
        for requirement in requirements:
            match = _NAME.match(requirement)
            if match and _normalized(match.group(1)) == own:
                for extra in (match.group(2) or "").split(","):
                    include(extra.strip())
            elif requirement not in out:
                out.append(requirement)

    def include(extra: str) -> None:
        if extra and extra not in seen_extras:
            seen_extras.add(extra)
            if extra not in optional:
                raise KeyError(extra)
            add(optional[extra])

    add(project.get("dependencies", []))
    for extra in extras:
        include(extra)
    return out


def main(argv: list[str]) -> int:
    build = "--build" in argv
    argv = [a for a in argv if a != "--build"]
    extras = ["all"]
    if "--extras" in argv:
        at = argv.index("--extras")
        if at + 1 >= len(argv):
            print("requirements.py: --extras needs a value, e.g. --extras sim,vision", file=sys.stderr)
            return 2
        extras = [e for e in argv[at + 1].split(",") if e]
        del argv[at : at + 2]
    with open(argv[0] if argv else "pyproject.toml", "rb") as f:
        data = tomllib.load(f)
    if build:
        print("\n".join(data["build-system"]["requires"]))
        return 0
    try:
        requirements = runtime_requirements(data["project"], extras)
    except KeyError as exc:
        known = ", ".join(data["project"].get("optional-dependencies", {}))
        print(f"requirements.py: pyproject.toml has no extra {exc.args[0]!r}; it has: {known}", file=sys.stderr)
        return 2
    print("\n".join(requirements))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
