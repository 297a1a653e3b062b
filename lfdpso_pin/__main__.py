"""``python -m lfdpso_pin ...``: the ``lfdpso-pin`` command."""

from .app.cli import main

raise SystemExit(main())
