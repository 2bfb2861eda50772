import sys

from riskpilot.cli import main

sys.exit(main())
