#!/usr/bin/env bash
# Installs the system tools railsteer's tests and load runs use, when they
# are missing: stress-ng (the loaded launch), tmux (the monitor's tests),
# systemd-analyze (the service unit's check; package systemd), ip (the
# bridge's two-namespace test; package iproute2), gdb (the launcher's
# record of a node that does not exit at the stop). Runs apt-get
# only for what is absent; needs root (or sudo) and the distribution's
# package registry.
set -euo pipefail
# command:package
tools=(stress-ng:stress-ng systemd-analyze:systemd tmux:tmux ip:iproute2 gdb:gdb)
need=()
for t in "${tools[@]}"; do
    command -v "${t%%:*}" >/dev/null 2>&1 || need+=("${t##*:}")
done
if [ ${#need[@]} -eq 0 ]; then
    exit 0
fi
echo "installing: ${need[*]}" >&2
sudo=""
if [ "$(id -u)" -ne 0 ]; then
    sudo="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${need[@]}"
for t in "${tools[@]}"; do
    command -v "${t%%:*}" >/dev/null 2>&1 || { echo "could not install ${t##*:} (for ${t%%:*})" >&2; exit 1; }
done
