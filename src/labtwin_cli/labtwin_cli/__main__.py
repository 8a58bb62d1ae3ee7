"""`python -m labtwin_cli`: what the `labtwin` launcher (scripts/labtwin) starts."""

import sys

from labtwin_cli.cli import main

sys.exit(main())
