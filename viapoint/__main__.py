"""``python -m viapoint``: the same command line as the ``viapoint`` script."""

from viapoint.cli import main

raise SystemExit(main())
