#!/bin/sh
# Make sure a Mosquitto broker binary is available for the tests and `reachgate up`.
# Installs Debian's package when missing and we are root; otherwise says, in one line,
# what to install, and fails (the broker tests would fail without it: nothing is skipped).
# MOSQUITTO_PATHS (space-separated) overrides where to look besides $PATH (for tests).
set -e
for candidate in $(command -v mosquitto 2>/dev/null) ${MOSQUITTO_PATHS-/usr/sbin/mosquitto /usr/local/sbin/mosquitto}; do
  if [ -x "$candidate" ]; then
    exit 0
  fi
done
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
  echo "mosquitto not found: installing it with apt-get"
  DEBIAN_FRONTEND=noninteractive apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mosquitto >/dev/null
  # The package enables a system broker on port 1883; the tests start their own.
  (service mosquitto stop || systemctl stop mosquitto) >/dev/null 2>&1 || true
  exit 0
fi
echo "mosquitto is not installed (the broker tests and 'reachgate up' run it): install it with 'sudo apt-get install -y mosquitto' (macOS: 'brew install mosquitto') and rerun." >&2
exit 1
