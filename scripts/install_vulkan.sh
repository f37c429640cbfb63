#!/usr/bin/env bash
# Install a Vulkan driver that SAPIEN (ManiSkill3's renderer) accepts, for the pipe-inspection env.
#
#   bash scripts/install_vulkan.sh          # idempotent; run as root (CI runs as root)
#
# Does nothing when a usable driver is already present:
#   * an NVIDIA GPU with its driver (nvidia-smi works, or an NVIDIA Vulkan ICD file is installed), or
#   * Mesa's lavapipe (llvmpipe) Vulkan driver version >= 24 (mesa-vulkan-drivers installed).
# Otherwise, on Debian bookworm: adds bookworm-backports as a deb822 source (same URIs and Signed-By as
# the Debian entry of /etc/apt/sources.list.d/debian.sources) and installs
#   apt-get install -y -t bookworm-backports mesa-vulkan-drivers libvulkan1 vulkan-tools
# Bookworm's own mesa-vulkan-drivers (22.3) is too old: SAPIEN fails with ErrorFeatureNotPresent.
# (shared/notes/maniskill-cpu.md has the facts.)
set -euo pipefail

MIN_MESA_MAJOR=24
SOURCES=/etc/apt/sources.list.d/bookworm-backports.sources

log() { echo "install_vulkan: $*"; }

have_nvidia() {
    if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi >/dev/null 2>&1; then return 0; fi
    compgen -G "/usr/share/vulkan/icd.d/nvidia*.json" >/dev/null 2>&1 && return 0
    compgen -G "/etc/vulkan/icd.d/nvidia*.json" >/dev/null 2>&1 && return 0
    return 1
}

mesa_major() {  # major version of the installed mesa-vulkan-drivers, or 0
    local v
    v=$(dpkg-query -W -f='${Status} ${Version}\n' mesa-vulkan-drivers 2>/dev/null \
        | awk '$3 == "installed" {print $4}') || true
    v=${v#*:}            # drop an epoch
    echo "${v%%.*}" | grep -E '^[0-9]+$' || echo 0
}

lavapipe_ok() {
    [ "$(mesa_major)" -ge "$MIN_MESA_MAJOR" ] || return 1
    dpkg-query -W -f='${Status}\n' libvulkan1 2>/dev/null | grep -q "install ok installed" || return 1
    compgen -G "/usr/share/vulkan/icd.d/lvp_icd*.json" >/dev/null 2>&1
}

if have_nvidia; then
    log "NVIDIA driver present: nothing to do"
    exit 0
fi
if lavapipe_ok; then
    log "lavapipe Vulkan (mesa-vulkan-drivers $(mesa_major).x >= $MIN_MESA_MAJOR) present: nothing to do"
    exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
    SUDO=sudo
    command -v sudo >/dev/null 2>&1 || { log "not root and no sudo: run this script as root"; exit 1; }
else
    SUDO=
fi

codename=$(. /etc/os-release 2>/dev/null && echo "${VERSION_CODENAME:-}")
if [ "$codename" != "bookworm" ]; then
    log "this is not Debian bookworm (VERSION_CODENAME=${codename:-?}); install a Mesa >= $MIN_MESA_MAJOR"
    log "lavapipe Vulkan driver (mesa-vulkan-drivers, libvulkan1) with your distribution's package manager"
    exit 1
fi

if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
    uris="http://deb.debian.org/debian"
    signed="/usr/share/keyrings/debian-archive-keyring.gpg"
    if [ -f /etc/apt/sources.list.d/debian.sources ]; then
        # the first stanza whose Suites name bookworm (not bookworm-security)
        read -r u s < <(awk -v RS= '/Suites:[^\n]*bookworm( |\n|$)/ && !/bookworm-security/ {
            u = ""; s = ""
            n = split($0, L, "\n")
            for (i = 1; i <= n; i++) {
                if (L[i] ~ /^URIs:/) { sub(/^URIs:[ \t]*/, "", L[i]); u = L[i] }
                if (L[i] ~ /^Signed-By:/) { sub(/^Signed-By:[ \t]*/, "", L[i]); s = L[i] }
            }
            print u, s; exit }' /etc/apt/sources.list.d/debian.sources) || true
        [ -n "${u:-}" ] && uris=$u
        [ -n "${s:-}" ] && signed=$s
    fi
    log "adding $SOURCES (URIs: $uris)"
    printf 'Types: deb\nURIs: %s\nSuites: bookworm-backports\nComponents: main\nSigned-By: %s\n' \
        "$uris" "$signed" | $SUDO tee "$SOURCES" >/dev/null
fi

log "apt-get update"
$SUDO apt-get update -qq
log "apt-get install -y -t bookworm-backports mesa-vulkan-drivers libvulkan1 vulkan-tools"
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq -t bookworm-backports \
    mesa-vulkan-drivers libvulkan1 vulkan-tools >/dev/null

if lavapipe_ok; then
    log "installed mesa-vulkan-drivers $(mesa_major).x"
    if command -v vulkaninfo >/dev/null 2>&1; then
        vulkaninfo --summary 2>/dev/null | grep -E "deviceName|apiVersion|driverInfo" | head -3 || true
    fi
else
    log "mesa-vulkan-drivers is still older than $MIN_MESA_MAJOR after the install"
    exit 1
fi
