"""``python -m aanexo`` runs the command line."""

import sys

from aanexo.cli import main

sys.exit(main())
