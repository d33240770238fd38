#!/usr/bin/env bash
# Set up esb-stack on a fresh Debian or Ubuntu machine, as root or as a user with sudo:
#   1. Debian's packages: python3-venv, OpenMP for pinocchio, Mesa's EGL for MuJoCo's off-screen camera;
#   2. a virtual environment in the checkout (.venv) holding the project (editable) and the test tools;
#   3. an `esb` command on PATH: a link in ~/.local/bin (a normal user) or /usr/local/bin (root).
# Debian 12 and 13 and Ubuntu 23.04 and later refuse `pip install` outside a virtual environment (PEP 668),
# hence the venv. Run twice, it changes nothing the second time: each step checks what is there first.
#
#   bash scripts/setup.sh [--python PYTHON] [--no-link]
#
# --python: the interpreter the venv is made from (default python3; 3.11 to 3.13 are supported).
# --no-link: leave PATH alone (a second checkout beside the one `esb` runs from).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

python=python3
link=1
while [ $# -gt 0 ]; do
    case "$1" in
        --python) python=$2; shift 2 ;;
        --no-link) link=0; shift ;;
        -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
        *) echo "setup.sh: unknown argument '$1' (see: bash scripts/setup.sh --help)" >&2; exit 2 ;;
    esac
done

say() { printf 'setup.sh: %s\n' "$*"; }

# 1. Debian's packages. apt runs only when one is missing, so a second run needs neither sudo nor network.
packages="python3-venv libgomp1 libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libglx-mesa0 ca-certificates"
missing=""
for p in $packages; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
    sudo=""
    if [ "$(id -u)" -ne 0 ]; then
        command -v sudo >/dev/null || { echo "setup.sh: missing Debian packages:$missing; as root: apt-get install$missing" >&2; exit 1; }
        sudo="sudo"
    fi
    say "installing Debian packages:$missing"
    # Through env: sudo drops the caller's environment, and apt must not stop to ask questions.
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq
    # shellcheck disable=SC2086 # one word per package
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing >/dev/null
fi

# 2. The virtual environment, made anew only when it is missing or its Python is not the one asked for.
command -v "$python" >/dev/null || { echo "setup.sh: no '$python' on PATH (try --python python3.11)" >&2; exit 1; }
version=$("$python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
case "$version" in
    3.11|3.12|3.13) ;;
    *) echo "setup.sh: $python is Python $version; esb-stack supports 3.11 to 3.13 (try --python python3.11)" >&2; exit 1 ;;
esac
venv="$root/.venv"
if [ -x "$venv/bin/python" ] && [ "$("$venv/bin/python" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" = "$version" ]; then
    :
else
    say "creating the virtual environment $venv (Python $version)"
    rm -rf "$venv"
    "$python" -m venv "$venv"
fi

# The project and its test tools, reinstalled only when pyproject.toml changed since the last install.
stamp="$venv/.esb-installed"
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ] || ! "$venv/bin/python" -c 'import esb_supervisor' 2>/dev/null; then
    say "installing esb-stack and its test tools into $venv"
    "$venv/bin/python" -m pip install --quiet --upgrade pip
    "$venv/bin/python" -m pip install --quiet -e ".[all,dev]"
    echo "$want" > "$stamp"
fi

# The FR3 side (docs/franka.md): pylibfranka into .venv, franka-sim in a venv of its own; franka-sim's pinned
# numpy has wheels for Python 3.9 to 3.12 only, so on 3.13 it is left out (the FR3 tests then say so and skip).
case "$version" in
    3.11|3.12) bash "$root/scripts/setup-franka-sim.sh" --python "$python" | sed '/: done/d' ;;
    *) say "Python $version: franka-sim (the simulated FR3) needs 3.9 to 3.12, left out; the rest is complete" ;;
esac

# 3. `esb` on PATH: a link, so the command runs the venv's Python without anything being activated.
if [ "$link" = 1 ]; then
    if [ "$(id -u)" -eq 0 ]; then bindir=/usr/local/bin; else bindir="$HOME/.local/bin"; fi
    mkdir -p "$bindir"
    if [ "$(readlink "$bindir/esb" 2>/dev/null)" != "$venv/bin/esb" ]; then
        ln -sfn "$venv/bin/esb" "$bindir/esb"
        say "linked $bindir/esb -> $venv/bin/esb"
    fi
    case ":$PATH:" in
        *":$bindir:"*) ;;
        # Debian's and Ubuntu's ~/.profile add ~/.local/bin to PATH once it exists: a new login shell has it.
        *) say "$bindir is not on PATH in this shell yet: open a new login shell (or run: export PATH=\"$bindir:\$PATH\")" ;;
    esac
fi
say "done. Try: esb --help; esb up; tests: bash scripts/test.sh"
