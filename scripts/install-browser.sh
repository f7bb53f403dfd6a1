#!/usr/bin/env bash
# Install headless Chromium and its WebDriver (Debian packages `chromium` and
# `chromium-driver`) for the dashboard's browser tests, when they are missing.
# Needs root; non-interactive. Does nothing when both binaries are present; exits
# non-zero when they are missing and cannot be installed (scripts/test.sh then stops).
set -euo pipefail
if [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ]; then
  exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "install-browser.sh: chromium/chromedriver missing and not root; run as root:" >&2
  echo "  apt-get update && apt-get install -y chromium chromium-driver" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q chromium chromium-driver
/usr/bin/chromium --version
/usr/bin/chromedriver --version
[ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ]
