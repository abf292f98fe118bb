#!/bin/sh
# Make sure a Mosquitto broker binary is available for the tests and `reachgate up`.
# Installs Debian's package when missing and we are root; otherwise says what to do.
set -e
if command -v mosquitto >/dev/null 2>&1 || [ -x /usr/sbin/mosquitto ]; then
  exit 0
fi
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
  echo "mosquitto not found: installing it with apt-get"
  DEBIAN_FRONTEND=noninteractive apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mosquitto >/dev/null
  # The package enables a system broker on port 1883; the tests start their own.
  (service mosquitto stop || systemctl stop mosquitto) >/dev/null 2>&1 || true
  exit 0
fi
echo "mosquitto is not installed and this user cannot install it." >&2
echo "Install it (Debian/Ubuntu: sudo apt-get install -y mosquitto; macOS: brew install mosquitto) and rerun." >&2
exit 1
