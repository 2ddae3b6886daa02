"""``python -m gui [GRAPH] [--screenshot FILE.png]``: the studio."""
import sys

from gui.app import main

sys.exit(main())
