# One image for every esb service; each service is a command of it (see docker-compose.yml).
# The default base is the standard Python 3.11 slim image. Without a registry, build a local base from
# Debian's packages and a wheel folder first: docker/build-offline-base.sh (it then builds this file with
# BASE_IMAGE=esb-base:bookworm PIP_OFFLINE=1).
ARG BASE_IMAGE=python:3.11-slim-bookworm

FROM ${BASE_IMAGE} AS system
# MuJoCo renders the wrist camera off-screen through EGL on Mesa (CPU, no GPU needed); pinocchio needs OpenMP.
ENV MUJOCO_GL=egl PYOPENGL_PLATFORM=egl PYTHONUNBUFFERED=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PATH=/opt/esb/bin:$PATH HOME=/home/esb MPLCONFIGDIR=/tmp/matplotlib
# The offline base already holds these packages (and python3-venv); a stock base installs them here.
RUN set -eu; pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libgomp1"; \
    if ! dpkg -s $pkgs >/dev/null 2>&1; then \
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $pkgs \
        && rm -rf /var/lib/apt/lists/*; \
    fi; \
    useradd --uid 1000 --create-home --home-dir /home/esb --shell /bin/bash esb

# The build stage holds the wheels; the final image gets only the virtual environment and the project wheel.
FROM system AS build
# PIP_OFFLINE=1: only the wheels in docker/wheelhouse (with the build backend that pyproject.toml names).
# The bracket glob lets the COPY succeed when that folder does not exist (a registry-backed build).
ARG PIP_OFFLINE=0
COPY pyproject.toml docker/requirements.py docker/wheelhous[e] /tmp/build/
RUN set -eu; cd /tmp/build; \
    if [ "$PIP_OFFLINE" = 1 ]; then set -- --no-index --find-links /tmp/build; else set --; fi; \
    python3 -m venv /opt/esb; \
    python3 requirements.py pyproject.toml > requirements.txt; \
    pip install --quiet "$@" -r requirements.txt
COPY common /src/common
COPY services /src/services
COPY pyproject.toml /src/
RUN set -eu; if [ "$PIP_OFFLINE" = 1 ]; then set -- --no-index --find-links /tmp/build; else set --; fi; \
    pip wheel --quiet --no-deps "$@" --wheel-dir /tmp/dist /src

FROM system
# Dependencies first: this layer is reused as long as they do not change.
COPY --from=build /opt/esb /opt/esb
COPY --from=build /tmp/dist /tmp/dist
RUN pip install --quiet --no-deps --no-index /tmp/dist/*.whl && rm -rf /tmp/dist /root/.cache

COPY docker/healthcheck.py docker/entrypoint.py /opt/esb-docker/

USER esb
WORKDIR /home/esb
CMD ["esb", "--help"]
