"""``python -m fauna_usd`` runs the ``fauna-usd`` command."""

import sys

from .cli import main

sys.exit(main())
