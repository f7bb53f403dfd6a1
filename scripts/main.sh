#!/usr/bin/env bash
# Set up (if needed) and run the main job on the embedded defaults: the paper's
# scene (four planners x four speeds) through the batch layer, printed beside the
# paper's Table III. Extra arguments go to `espp-traffic paper-table`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/espp-traffic paper-table "$@"
