"""``python -m espp_traffic.cli``: the ``espp-traffic`` command."""

import sys

from espp_traffic.cli import main

sys.exit(main())
