"""``python -m sgbot.data COMMAND ...`` (the same commands as ``sgbot dataset COMMAND ...``)."""

import sys

from sgbot.data.cli import main

if __name__ == "__main__":
    sys.exit(main())
