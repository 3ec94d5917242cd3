"""``python -m geoauv``: the same as the ``geoauv`` command."""

from geoauv.cli import main

raise SystemExit(main())
