"""``python -m api`` runs the ``impactlab`` command."""

import sys

from ._cli import main

sys.exit(main())
