"""``python -m sgbot.baselines baseline-train structformer ...`` (the same as ``sgbot baseline-train ...``)."""

import sys

from sgbot.baselines.cli import main

sys.exit(main())
