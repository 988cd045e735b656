"""Shared by every test folder: the helper modules beside this file, on ``sys.path``.

The tests mirror the packages (``optimize/``, ``experiment/``, ``report/``,
``robots/``; the cross-cutting ones here). Their helpers stay in this
folder: ``oracle.py`` (the paper's equations step by step), and
``scenario_files.py`` (scenario files as text); ``data/`` holds the files
they read.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:  # `import oracle` from any folder
    sys.path.insert(0, str(TESTS))

# the tests point numba at empty caches on purpose (the compile notice); no background compilation then
# (tests/robots/test_evaluator.py tests it with this switch on)
os.environ.setdefault("GLOBALCOOP_BACKGROUND_COMPILE", "0")
