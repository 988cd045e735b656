"""The documentation site builds, with every warning an error (Sphinx, numpydoc, the pydata theme)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent.parent / "docs"


def test_the_sphinx_site_builds_without_a_warning(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS), str(tmp_path / "html")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    page = (tmp_path / "html" / "api" / "optimize.html").read_text(encoding="utf-8")
    assert "globalcoop.optimize.minimize" in page and "Parameters" in page  # numpydoc rendered the API
    assert (tmp_path / "html" / "architecture.html").exists()


def test_the_problem_contract_pages_examples_run():
    import re

    text = (DOCS / "problems.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 2
    for block in blocks:  # each block stands alone, as a reader would paste it
        exec(compile(block, str(DOCS / "problems.md"), "exec"), {})
