#!/usr/bin/env bash
# A fresh Debian machine as a container image, for proving the README's set-up (tests/test_fresh_setup.py):
# debootstrap minbase of SUITE (bookworm = Debian 12, trixie = Debian 13) plus sudo, then `docker import`, then a
# normal user `esb` (uid 1000) who may sudo without a password, as on a machine whose admin set that user up.
# Nothing else: no Python packages, no esb-stack; the set-up script must bring all of that itself.
#
#   bash docker/build-fresh-debian.sh SUITE      # prints the image name (esb-fresh:SUITE)
#
# The root file system (/var/tmp/esb-fresh-SUITE) and the image are reused when present (FORCE=1 rebuilds).
# DEBIAN_MIRROR: optional, debootstrap's default otherwise. Needs root, debootstrap and a Docker engine.
set -euo pipefail
suite=${1:?usage: build-fresh-debian.sh bookworm|trixie}
image="esb-fresh:$suite"
rootfs="/var/tmp/esb-fresh-$suite"
force=${FORCE:-0}
packages=sudo,ca-certificates

# One builder per suite at a time: a second caller (.ci/run builds ahead in the background) waits, then reuses.
exec 9>"$rootfs.lock"
flock 9

if [ "$force" != 1 ] && [ "$(docker image inspect -f '{{index .Config.Labels "esb.packages"}}' "$image" 2>/dev/null)" = "$packages" ]; then
    echo "$image"; exit 0
fi
command -v debootstrap >/dev/null || { echo "debootstrap is missing: apt-get install debootstrap" >&2; exit 1; }
[ "$(id -u)" -eq 0 ] || { echo "build-fresh-debian.sh needs root (debootstrap)" >&2; exit 1; }
if [ "$force" = 1 ] || [ "$(cat "$rootfs.packages" 2>/dev/null)" != "$packages" ]; then
    rm -rf "$rootfs"
    # shellcheck disable=SC2086 # DEBIAN_MIRROR is optional: an empty word must vanish
    debootstrap --variant=minbase --include="$packages" "$suite" "$rootfs" ${DEBIAN_MIRROR:-} \
        > "$rootfs.log" 2>&1 || { tail -20 "$rootfs.log" >&2; exit 1; }
    chroot "$rootfs" useradd --uid 1000 --create-home --shell /bin/bash esb
    echo 'esb ALL=(ALL) NOPASSWD:ALL' > "$rootfs/etc/sudoers.d/esb"
    chmod 0440 "$rootfs/etc/sudoers.d/esb"
    rm -rf "$rootfs"/var/cache/apt/archives/*.deb
    echo "$packages" > "$rootfs.packages"
fi
tar -C "$rootfs" -c . | docker import \
    -c 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin LANG=C.UTF-8' \
    -c 'CMD ["/bin/bash"]' -c "LABEL esb.packages=$packages" - "$image" >/dev/null
echo "$image"
