"""``python -m pushtrack``: the same as the ``pushtrack`` console script."""

import sys

from pushtrack.cli import main

sys.exit(main())
