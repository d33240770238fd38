"""README.md and docs/*.md against the checkout: the blocks marked runnable run as written and exit 0,
README.md stays short, every relative link resolves, and no command runs the system's bare Python.

A block is runnable when its fence's info string is `sh runnable` (GitHub highlights it as `sh`). Each such
block runs as one bash script in the checkout, with the venv's bin first on PATH and a router port of its
own (a system file naming it, in ESB_CONFIG), so that it can run beside other systems on the machine."""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shlex
import subprocess
import sys
import unicodedata
from dataclasses import dataclass
from pathlib import Path

import pytest
from supervisor_support import free_port

from esb_supervisor.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
README_MAX_LINES = 300
RUNNABLE = "runnable"  # the info string's word that marks a block: ```sh runnable
BLOCK_TIMEOUT_S = 300
# Pages other branches add; README links them before they exist. Only these may be missing.
PENDING_PAGES: frozenset[Path] = frozenset()  # every page the README links exists now
# The one command the pages may show on the system's python3: it needs the standard library only.
STDLIB_COMMANDS = ("python3 docker/gen_credentials.py",)

_FENCE = re.compile(r"^ {0,3}(?P<fence>`{3,}|~{3,})(?P<info>[^`]*)$")
_LINK = re.compile(r"!?\[[^\]]*\]\((?P<target><[^>]*>|[^)\s]+)(?:\s+\"[^\"]*\")?\)")
# A command on the bare python: at the start of a command (after VAR=value prefixes), in a code block's line
# or an inline code span.
_BARE_PYTHON = re.compile(r"^\s*(?:[A-Za-z_][A-Za-z0-9_]*=\S*\s+)*(?P<command>python3?\s.*)$")
# An esb command line in a code block (after VAR=value prefixes); blocks of output or usage say `text`.
_ESB_COMMAND = re.compile(r"^\s*(?:[A-Za-z_][A-Za-z0-9_]*=\S*\s+)*esb\s+(?P<args>.*)$")
COMMAND_BLOCKS = frozenset({"", "sh", "bash", "console"})
_CODE_SPAN = re.compile(r"(`+)(?P<code>.+?)\1")


def pages() -> list[Path]:
    """README.md and every page in docs/."""
    return [README, *sorted((ROOT / "docs").glob("*.md"))]


@dataclass(frozen=True)
class Block:
    """A fenced code block: where it starts (1-based line of its opening fence), its info words and text."""

    path: Path
    line: int
    info: tuple[str, ...]
    text: str

    @property
    def runnable(self) -> bool:
        return RUNNABLE in self.info[1:]

    def __str__(self) -> str:
        path = self.path.relative_to(ROOT) if self.path.is_relative_to(ROOT) else self.path
        return f"{path}:{self.line}"


def _closes(line: str, fence: str) -> bool:
    """Whether `line` closes a block opened by `fence`: the same character, at least as many, no info."""
    closing = _FENCE.match(line)
    return (
        closing is not None
        and closing["fence"][0] == fence[0]
        and len(closing["fence"]) >= len(fence)
        and (not closing["info"].strip())
    )


def fenced_blocks(path: Path) -> list[Block]:
    """The fenced code blocks of a Markdown file (CommonMark fences: a block closes only at a fence of its
    own character at least as long as the one that opened it, so a ```` block may show a ``` block)."""
    blocks: list[Block] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        opening = _FENCE.match(lines[i])
        if not opening:
            i += 1
            continue
        fence, start, body = opening["fence"], i + 1, []
        i += 1
        while i < len(lines) and not _closes(lines[i], fence):
            body.append(lines[i])
            i += 1
        blocks.append(Block(path, start, tuple(opening["info"].split()), "\n".join(body) + "\n"))
        i += 1
    return blocks


def prose(path: Path) -> str:
    """The file's text outside fenced code blocks (links in code are not links)."""
    out: list[str] = []
    inside: str | None = None  # the fence of the block we are in
    for line in path.read_text(encoding="utf-8").splitlines():
        if inside is not None:
            inside = None if _closes(line, inside) else inside
        elif fence := _FENCE.match(line):
            inside = fence["fence"]
        else:
            out.append(line)
    return "\n".join(out)


def heading_anchors(path: Path) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation dropped, spaces as hyphens, repeats
    numbered (-1, -2, ...)."""
    anchors: set[str] = set()
    for line in prose(path).splitlines():
        heading = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not heading:
            continue
        text = re.sub(r"[*_`]|\[([^\]]*)\]\([^)]*\)", r"\1", heading[1]).strip().lower()
        slug = "".join(c for c in text if c in " -_" or unicodedata.category(c)[0] in "LN").replace(" ", "-")
        anchor, n = slug, 0
        while anchor in anchors:
            n += 1
            anchor = f"{slug}-{n}"
        anchors.add(anchor)
    return anchors


def broken_links(path: Path) -> list[str]:
    """The relative links of a page whose file (or, with a #fragment, heading) does not exist, each as
    "TARGET: what is missing"; the pages of PENDING_PAGES may be missing."""
    broken = []
    for match in _LINK.finditer(prose(path)):
        target = match["target"].strip("<>")
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:, ...
            continue
        file_part, _, fragment = target.partition("#")
        linked = (path.parent / file_part).resolve() if file_part else path
        if not linked.exists():
            if linked not in PENDING_PAGES:
                broken.append(f"{target}: no such file")
        elif fragment and linked.suffix == ".md" and fragment not in heading_anchors(linked):
            broken.append(f"{target}: no heading with this anchor")
    return broken


def runnable_blocks() -> list[Block]:
    return [block for path in pages() for block in fenced_blocks(path) if block.runnable]


def _starts_a_system(block: Block) -> bool:
    """Whether a block runs `esb up` for real (seconds of start-up and stop: marked slow)."""
    return any(re.search(r"\besb up\b(?!.*--dry-run)", line) for line in block.text.splitlines())


def runnable_params() -> list[object]:
    return [
        pytest.param(block, id=str(block), marks=[pytest.mark.slow] if _starts_a_system(block) else [])
        for block in runnable_blocks()
    ]


def test_readme_is_at_most_300_lines():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES}): move details to docs/"


@pytest.mark.parametrize("path", pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(path):
    assert broken_links(path) == [], f"{path.relative_to(ROOT)}: broken links"


def bare_python_commands(path: Path) -> list[str]:
    """The commands a page shows (code blocks' lines, inline code) that run the system's python or python3
    on anything but STDLIB_COMMANDS."""
    candidates = [line for block in fenced_blocks(path) for line in block.text.splitlines()]
    candidates += [span["code"] for span in _CODE_SPAN.finditer(prose(path))]
    bare = []
    for candidate in candidates:
        for command in re.split(r"&&|\|\||[;|]", candidate):
            match = _BARE_PYTHON.match(command)
            if match and not match["command"].startswith(STDLIB_COMMANDS):
                bare.append(match["command"].strip())
    return bare


@pytest.mark.parametrize("path", pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_commands_use_the_venv_python(path):
    """A command that needs the project runs .venv/bin/python: the system's python has no esb packages."""
    assert bare_python_commands(path) == [], f"{path.relative_to(ROOT)}: use .venv/bin/python for these"


def test_bare_python_check_finds_commands(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "Run `python3 -m pytest -q` or `X=1 python bench/loop.py`; `python3 docker/gen_credentials.py` is fine,\n"
        "as is `setup.sh: python3 is Python 3.10` and `.venv/bin/python -m mypy`.\n"
        "```\ncd x && python -m mypy\n.venv/bin/python bench/vision.py\n```\n"
    )
    assert bare_python_commands(page) == ["python -m mypy", "python3 -m pytest -q", "python bench/loop.py"]


def unparsable_esb_commands(path: Path) -> list[str]:
    """The `esb ...` lines of a page's command blocks that esb's own argument parser refuses, each with
    the parser's message: an unknown command or flag, a missing argument, a bad choice."""
    refused, parser = [], build_parser()
    for block in fenced_blocks(path):
        if (block.info[0] if block.info else "") not in COMMAND_BLOCKS:
            continue
        for line in block.text.splitlines():
            command = _ESB_COMMAND.match(line)
            if not command:
                continue
            stderr = io.StringIO()
            try:
                with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
                    parser.parse_args(shlex.split(command["args"], comments=True))
            except SystemExit as exit_:
                if exit_.code:
                    refused.append(f"{block}: {line.strip()}: {stderr.getvalue().strip().splitlines()[-1]}")
    return refused


@pytest.mark.parametrize("path", pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_esb_commands_parse(path):
    """Every esb command a page shows is one esb accepts (the runnable ones also run, below)."""
    assert unparsable_esb_commands(path) == []


def test_esb_command_check_finds_a_bad_flag(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "```\nesb up --lockstep   # fine\nesb up --lockstpe\nESB_MODEL=ur5 esb stack sett x\n```\n"
        "```text\nesb up: output, not a command\n```\n"
    )
    refused = unparsable_esb_commands(page)
    assert [entry.split(": ")[1] for entry in refused] == ["esb up --lockstpe", "ESB_MODEL=ur5 esb stack sett x"]


def test_readme_shows_runnable_commands():
    readme = [block for block in runnable_blocks() if block.path == README]
    assert readme, "README.md marks none of its commands `sh runnable`"
    assert any("esb up" in block.text for block in readme), "README.md runs no `esb up`"


def test_link_check_finds_a_broken_link(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "[a](missing.md) [b](page.md#nowhere) [c](page.md#a-heading) [d](https://example.org) [e](#a-heading)\n"
        "# A heading\n```\n[f](not-a-link-in-code.md)\n```\n"
    )
    assert [entry.split(": ")[0] for entry in broken_links(page)] == ["missing.md", "page.md#nowhere"]


def test_fences_nest_by_length(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("````\n```sh runnable\nfalse\n```\n````\n\n```sh runnable\ntrue\n```\n")
    blocks = fenced_blocks(page)
    assert [(b.line, b.runnable, b.text) for b in blocks] == [
        (1, False, "```sh runnable\nfalse\n```\n"),
        (7, True, "true\n"),
    ]


@pytest.mark.integration
@pytest.mark.parametrize("block", runnable_params())
def test_runnable_block_exits_0(block, tmp_path):
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    system = tmp_path / "system.json"
    system.write_text(json.dumps({"network": {"router": f"tcp/127.0.0.1:{free_port()}"}}))
    env["ESB_CONFIG"] = str(system)  # `esb up` and every `esb` command read the system file from it
    env.pop("ESB_ZENOH_CONFIG", None)
    done = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", block.text],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=BLOCK_TIMEOUT_S,
    )
    assert done.returncode == 0, (
        f"{block}: exit {done.returncode}\n--- block\n{block.text}--- stdout (end)\n{done.stdout[-3000:]}"
        f"--- stderr (end)\n{done.stderr[-3000:]}"
    )
