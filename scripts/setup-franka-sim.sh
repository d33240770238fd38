#!/usr/bin/env bash
# The Franka FR3 side of esb-stack, after scripts/setup.sh:
#   1. the driver's dependency (pylibfranka, the `franka` extra) into the project's .venv;
#   2. franka-sim, a simulation server that speaks the FR3's network protocol, into a virtual environment of its
#      own, .venv-franka-sim: it pins numpy 1.26 and MuJoCo < 3.3, which esb-stack's environment cannot share.
# `esb franka-sim` then starts it on loopback (docs/franka.md). Run twice, it changes nothing the second time.
#
#   bash scripts/setup-franka-sim.sh [--python PYTHON]
#
# --python: the interpreter franka-sim's venv is made from (default python3; franka-sim's numpy 1.26 has wheels
# for 3.9 to 3.12).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

python=python3
while [ $# -gt 0 ]; do
    case "$1" in
        --python) python=$2; shift 2 ;;
        -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
        *) echo "setup-franka-sim.sh: unknown argument '$1' (see: bash scripts/setup-franka-sim.sh --help)" >&2; exit 2 ;;
    esac
done

say() { printf 'setup-franka-sim.sh: %s\n' "$*"; }

[ -x .venv/bin/python ] || { echo "setup-franka-sim.sh: no .venv here: run bash scripts/setup.sh first" >&2; exit 1; }

# 1. pylibfranka into the project's venv (the `franka` extra of pyproject.toml).
if ! .venv/bin/python -c 'import pylibfranka' 2>/dev/null; then
    say "installing the driver's dependency (esb-stack[franka]: pylibfranka) into .venv"
    .venv/bin/python -m pip install --quiet -e ".[franka]"
fi

# 2. franka-sim in .venv-franka-sim.
command -v "$python" >/dev/null || { echo "setup-franka-sim.sh: no '$python' on PATH (try --python python3.11)" >&2; exit 1; }
version=$("$python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
case "$version" in
    3.9|3.10|3.11|3.12) ;;
    *) echo "setup-franka-sim.sh: $python is Python $version; franka-sim needs 3.9 to 3.12 (try --python python3.11)" >&2; exit 1 ;;
esac
venv="$root/.venv-franka-sim"
want="franka-sim==1.1.7"
if [ "$("$venv/bin/python" -c 'import importlib.metadata as m; print("franka-sim==" + m.version("franka-sim"))' 2>/dev/null)" != "$want" ]; then
    say "installing $want into $venv (Python $version)"
    rm -rf "$venv"
    "$python" -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet --upgrade pip
    "$venv/bin/python" -m pip install --quiet "$want"
fi
# The model check: the FR3 MJCF franka-sim will be given builds from the project's URDF.
"$venv/bin/python" -c 'import sys; sys.path.insert(0, "services/franka/esb_franka"); import sim_server, pathlib; sim_server.fr3_mjcf(sim_server.DEFAULT_URDF)' 2>/dev/null \
    || { echo "setup-franka-sim.sh: franka-sim's MuJoCo cannot build the FR3 model from common/esb_robots/model/fr3.urdf" >&2; exit 1; }
say "done. Try: esb franka-sim (then, in another shell: esb up --model fr3 --driver franka --robot-ip 127.0.0.1)"
