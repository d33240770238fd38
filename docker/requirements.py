"""Print the project's runtime dependencies from pyproject.toml, one a line (for pip download / pip install -r)."""

import sys
import tomllib

with open(sys.argv[1] if len(sys.argv) > 1 else "pyproject.toml", "rb") as f:
    print("\n".join(tomllib.load(f)["project"]["dependencies"]))
