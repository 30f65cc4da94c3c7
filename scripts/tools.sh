#!/usr/bin/env bash
# Installs the system tools railsteer's tests and load runs use, when they
# are missing: stress-ng (the loaded launch). Runs apt-get only for what is
# absent; needs root (or sudo) and the distribution's package registry.
set -euo pipefail
need=()
command -v stress-ng >/dev/null 2>&1 || need+=(stress-ng)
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
for t in "${need[@]}"; do
    command -v "$t" >/dev/null 2>&1 || { echo "could not install $t" >&2; exit 1; }
done
