"""``python -m sgbot``: the same command line as ``sgbot``."""

import sys

from sgbot.cli.main import main

sys.exit(main())
