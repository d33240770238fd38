"""The product reads at most six ESB_* environment variables (docs/configuration.md says which and why); every
other setting is a field of the system file. A scan of the product's sources: any ESB_ name in them is one."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PRODUCT = [ROOT / "common", ROOT / "services", ROOT / "docker"]
REMAINING = {"ESB_CONFIG", "ESB_ZENOH_CONFIG", "ESB_TASK_MODULES", "ESB_PARENT_PID", "ESB_UID", "ESB_GID"}


def test_at_most_six_esb_names_remain_and_the_docs_list_them():
    names: dict[str, set[str]] = {}
    for folder in PRODUCT:
        for path in folder.rglob("*.py"):
            for name in re.findall(r"\bESB_[A-Z0-9_]+", path.read_text()):
                names.setdefault(name, set()).add(str(path.relative_to(ROOT)))
    assert set(names) <= REMAINING, {n: sorted(p) for n, p in names.items() if n not in REMAINING}
    assert len(REMAINING) <= 6
    docs = (ROOT / "docs" / "configuration.md").read_text()
    assert all(f"`{name}`" in docs for name in REMAINING)
