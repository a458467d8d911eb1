import sys

from visforce_tools.cli import main

sys.exit(main())
