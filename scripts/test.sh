#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite: lint, format, types, then pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# headless Chromium for the dashboard's browser tests (Debian packages; needs root);
# the browser tests fail without it, so a browser that cannot be installed stops the run
if ! bash scripts/install-browser.sh; then
  echo "error: Chromium could not be installed; the browser tests need it" >&2
  exit 1
fi
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy
set +e
.venv/bin/python -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "pytest collected no tests" >&2
  exit 1
fi
exit "$rc"
