#!/usr/bin/env bash
# Install headless Chromium and ChromeDriver for the inspection page's browser test (tests/test_inspect.py).
#
#   bash scripts/install_chromium.sh        # idempotent; run as root (CI runs as root)
#
# Does nothing when /usr/bin/chromium and /usr/bin/chromedriver both run. Otherwise installs Debian's
#   apt-get install -y chromium chromium-driver
# (the test drives them with selenium, the [inspect] extra, at /usr/bin/chromium and /usr/bin/chromedriver).
set -euo pipefail

log() { echo "install_chromium: $*"; }

have_chromium() {
    [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ] || return 1
    /usr/bin/chromedriver --version >/dev/null 2>&1 || return 1
    /usr/bin/chromium --version >/dev/null 2>&1
}

if have_chromium; then
    log "$(/usr/bin/chromium --version 2>/dev/null | head -1) and chromedriver present: nothing to do"
    exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
    SUDO=sudo
    command -v sudo >/dev/null 2>&1 || { log "not root and no sudo: run this script as root"; exit 1; }
else
    SUDO=
fi
command -v apt-get >/dev/null 2>&1 || {
    log "no apt-get: install Chromium and ChromeDriver (/usr/bin/chromium, /usr/bin/chromedriver) with your"
    log "distribution's package manager"
    exit 1
}

log "apt-get update"
$SUDO apt-get update -qq
log "apt-get install -y chromium chromium-driver"
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium chromium-driver >/dev/null

if have_chromium; then
    log "installed $(/usr/bin/chromium --version 2>/dev/null | head -1)"
else
    log "chromium or chromedriver still missing (or not runnable) after the install"
    exit 1
fi
