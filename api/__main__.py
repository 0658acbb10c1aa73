"""``python -m api`` runs the ``impactlab`` command."""

import sys

from api.cli import main

sys.exit(main())
