import sys

from reformation.cli.main import main

sys.exit(main())
