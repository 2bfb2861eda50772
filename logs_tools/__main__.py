"""`python -m logs_tools SUBCOMMAND ...` (the same commands as `riskpilot log ...`)."""

import sys

from logs_tools.cli import main

sys.exit(main())
