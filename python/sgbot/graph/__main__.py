"""``python -m sgbot.graph COMMAND ...`` (the same commands as ``sgbot graph COMMAND ...``)."""

import sys

from sgbot.graph.cli import main

if __name__ == "__main__":
    sys.exit(main())
