"""``python -m reformation``: the command line, as ``reformation``."""

import sys

from reformation.cli.main import main

sys.exit(main())
