"""``python -m graph_engine`` is the ``hyparflow`` command."""
from .cli import main

raise SystemExit(main())
