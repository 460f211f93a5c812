import sys

from sgbot.evaluation.cli import main

sys.exit(main())
