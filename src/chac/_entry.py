"""The ``chac`` command's entry point: ``chac.cli`` imports torch, which takes a second or two,
and a Ctrl-C in that time must end in one line (exit 130), not an import traceback."""

from __future__ import annotations

import sys


def run() -> None:
    try:
        from chac.cli import main
    except KeyboardInterrupt:
        print("chac: interrupted while starting", file=sys.stderr)
        sys.exit(130)
    sys.exit(main())
