#!/usr/bin/env bash
# Build the project image without a container registry:
#   1. a base image from Debian's own packages (debootstrap bookworm into a folder, then `docker import`);
#   2. the Python wheels, downloaded on this host for the image's Python (CPython 3.11, manylinux x86_64);
#   3. the project image (Dockerfile) on that base, installing only from the wheel folder.
# Each step is skipped when its output is already there (FORCE=1 redoes all), so repeated runs are quick.
#
# Environment: ESB_BASE_IMAGE (default esb-base:bookworm), ESB_IMAGE (default esb-stack:latest),
# ESB_ROOTFS (debootstrap folder, default /var/tmp/esb-rootfs-bookworm), DEBIAN_MIRROR (optional;
# debootstrap's default otherwise), ESB_SKIP_PROJECT_IMAGE=1 to stop after steps 1 and 2.
# Needs root (debootstrap) and debootstrap itself: apt-get install debootstrap.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
base_image=${ESB_BASE_IMAGE:-esb-base:bookworm}
image=${ESB_IMAGE:-esb-stack:latest}
rootfs=${ESB_ROOTFS:-/var/tmp/esb-rootfs-bookworm}
wheels="$here/wheelhouse"
force=${FORCE:-0}
# One build at a time (.ci/run starts one ahead, in the background; the docker tests then wait for it and reuse
# what it made).
exec 9>"/var/tmp/esb-offline-base.lock"
flock 9
# Python, the Mesa EGL stack MuJoCo renders with (MUJOCO_GL=egl) and OpenMP for pinocchio, all from
# bookworm's main archive; the Dockerfile's system-package list must be a subset of these.
packages=python3,python3-venv,libegl1,libegl-mesa0,libgl1-mesa-dri,libgles2,libgomp1,ca-certificates

step() { printf '== %s\n' "$*"; }
timed() { local t0=$SECONDS; "$@"; printf '   (%ds)\n' $((SECONDS - t0)); }

build_base() {
    # The image and the folder carry the package list they were made from: a changed list rebuilds them.
    if [ "$force" != 1 ] && [ "$(docker image inspect -f '{{index .Config.Labels "esb.packages"}}' \
            "$base_image" 2>/dev/null)" = "$packages" ]; then
        step "base image $base_image: present, reused"; return
    fi
    command -v debootstrap >/dev/null || { echo "debootstrap is missing: apt-get install debootstrap" >&2; exit 1; }
    if [ "$force" = 1 ] || [ "$(cat "$rootfs.packages" 2>/dev/null)" != "$packages" ]; then
        step "debootstrap bookworm into $rootfs"
        rm -rf "$rootfs"
        # shellcheck disable=SC2086 # DEBIAN_MIRROR is optional: an empty word must vanish
        debootstrap --variant=minbase --include="$packages" bookworm "$rootfs" ${DEBIAN_MIRROR:-} \
            > "$rootfs.log" 2>&1 || { tail -20 "$rootfs.log" >&2; exit 1; }
        rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
        echo "$packages" > "$rootfs.packages"
    fi
    step "docker import $rootfs as $base_image"
    tar -C "$rootfs" -c . | docker import \
        -c 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin LANG=C.UTF-8' \
        -c 'CMD ["/bin/bash"]' -c "LABEL esb.packages=$packages" - "$base_image" >/dev/null
}

download_wheels() {
    # The wheel list follows pyproject.toml; a stamp with its hash tells whether the folder is current.
    local stamp="$wheels/.pyproject.sha256" want
    want=$(sha256sum "$root/pyproject.toml" | cut -d' ' -f1)
    if [ "$force" != 1 ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
        step "wheels in $wheels: current, reused"; return
    fi
    step "pip download into $wheels (CPython 3.11, manylinux x86_64)"
    mkdir -p "$wheels"
    python3 "$here/requirements.py" "$root/pyproject.toml" > "$wheels/requirements.txt"
    # The project's build backend (build-system.requires), for pip's isolated build in the image.
    python3 "$here/requirements.py" --build "$root/pyproject.toml" >> "$wheels/requirements.txt"
    python3 -m pip download --quiet --dest "$wheels" --only-binary=:all: \
        --python-version 3.11 --implementation cp --abi cp311 --abi abi3 --abi none \
        --platform manylinux_2_36_x86_64 --platform manylinux_2_35_x86_64 --platform manylinux_2_34_x86_64 \
        --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_24_x86_64 \
        --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 --platform manylinux1_x86_64 \
        --platform linux_x86_64 --platform any \
        -r "$wheels/requirements.txt"
    echo "$want" > "$stamp"
}

build_project() {
    # The image carries a digest of what goes into it (sources, Dockerfile, helpers, wheels, base image):
    # an unchanged digest skips even the build-context upload.
    local inputs
    inputs=$( (cd "$root" && git ls-files -co --exclude-standard Dockerfile .dockerignore pyproject.toml \
                  common services docker/requirements.py docker/healthcheck.py docker/entrypoint.py \
                  | sort | xargs sha256sum;
               cat "$wheels/.pyproject.sha256"; docker image inspect -f '{{.Id}}' "$base_image") | sha256sum | cut -c1-16)
    if [ "$force" != 1 ] && [ "$(docker image inspect -f '{{index .Config.Labels "esb.inputs"}}' \
            "$image" 2>/dev/null)" = "$inputs" ]; then
        step "project image $image: inputs unchanged, reused"; return
    fi
    step "docker build $image on $base_image (offline: wheels from docker/wheelhouse only)"
    docker build --quiet --build-arg BASE_IMAGE="$base_image" --build-arg PIP_OFFLINE=1 \
        --label esb.inputs="$inputs" -t "$image" -f "$root/Dockerfile" "$root" >/dev/null
}

timed build_base
timed download_wheels
[ "${ESB_SKIP_PROJECT_IMAGE:-0}" = 1 ] || timed build_project
step "done: $image"
