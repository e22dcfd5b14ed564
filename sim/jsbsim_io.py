"""The unit boundary to JSBSim: its units (ft, lbf, slug, lb) in SI, and a guard that keeps the
banners and trim chatter JSBSim prints on the process's stdout out of the sim's output."""
from __future__ import annotations

import os
import sys
import tempfile

__all__ = ["FT", "LBF", "SLUG", "KG_PER_LB", "Silenced"]

FT = 0.3048                     # m per ft
LBF = 4.4482216152605           # N per lbf
SLUG = 14.593902937206364       # kg per slug
KG_PER_LB = 0.45359237


class Silenced:
    """Redirect the process's stdout (fd 1) into a temp file: JSBSim prints banners and trim chatter."""

    def __enter__(self):
        sys.stdout.flush()
        self._tmp = tempfile.TemporaryFile(mode="w+b")
        self._saved = os.dup(1)
        os.dup2(self._tmp.fileno(), 1)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        os.dup2(self._saved, 1)
        os.close(self._saved)
        self._tmp.seek(0)
        self.text = self._tmp.read().decode(errors="replace")
        self._tmp.close()
        return False
