"""``python -m hphjax.cli ...`` (the ``hphjax`` console script)."""

from __future__ import annotations

import sys

try:
    from hphjax.cli import main
except KeyboardInterrupt:  # Ctrl-C while the modules load: one line, as `main` does
    sys.stderr.write("hphjax: interrupted\n")
    raise SystemExit(130) from None

raise SystemExit(main())
