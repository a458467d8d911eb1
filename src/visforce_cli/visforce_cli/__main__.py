import sys

from visforce_cli.cli import main

sys.exit(main())
