#!/usr/bin/env bash
# The tests, as CI runs them (the README's test command): `bash scripts/test.sh [PYTEST ARGS...]`.
#
# Three pytest runs of the project's venv, so that the suite takes less wall time on a small machine without a
# timing check sharing it:
#   1. the docker tests (mostly waiting: image builds, containers, health checks) beside
#   2. the unit tests (no service started, no wall-clock timing), then
#   3. the integration tests and the unit tests that time the wall clock (marker `realtime`), with the machine
#      to themselves.
# The docker run's output follows the unit tests'. Arguments go to every run (e.g. -x, or test files: a run that
# selects none of them says so and counts as passed). Exit status: 0 when all three passed.
set -uo pipefail
cd "$(dirname "$0")/.."
py=.venv/bin/python
if [[ ! -x $py ]]; then
    echo "scripts/test.sh: no .venv here: run \`bash scripts/setup.sh\` first" >&2
    exit 2
fi
docker_log=$(mktemp)
# The docker run's temporary folders and no cache of its own, apart from the unit run's: neither run then cleans
# up or rewrites what the other is using.
docker_tmp=$(mktemp -d)
trap 'rm -rf "$docker_log" "$docker_tmp"' EXIT

passed() {  # pytest's exit status 5 is "no test selected": nothing failed
    [[ $1 -eq 0 || $1 -eq 5 ]]
}

echo "scripts/test.sh: the docker tests (in the background) and the unit tests"
PYTEST_DEBUG_TEMPROOT=$docker_tmp $py -m pytest -q -p no:cacheprovider -m "docker" "$@" >"$docker_log" 2>&1 &
docker_pid=$!
$py -m pytest -q -m "not docker and not integration and not realtime" "$@"
unit=$?
wait "$docker_pid"
docker=$?
echo "scripts/test.sh: the docker tests' output"
cat "$docker_log"
echo "scripts/test.sh: the integration tests and the wall-clock timing tests, alone"
$py -m pytest -q -m "(integration or realtime) and not docker" "$@"
integration=$?
echo "scripts/test.sh: unit $unit, docker $docker, integration $integration (pytest exit statuses; 5: none selected)"
passed "$unit" && passed "$docker" && passed "$integration"
