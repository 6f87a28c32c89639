"""The docs site builds strictly: `mkdocs build --strict` over mkdocs.yml (the pages and the API
reference generated from the docstrings) with no warning: a broken link, a missing
cross-reference or a docstring griffe cannot read fails the build.

The `docs` extra (mkdocs, mkdocstrings[python]) is installed by `make test`; without it the
test is skipped, except under CI=true, where it fails. The site goes to a temporary folder
(site/ is not committed).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_the_site_builds_strictly_without_a_warning(tmp_path):
    """`mkdocs build --strict` exits 0 and prints no WARNING line (griffe's included)."""
    missing = [m for m in ("mkdocs", "mkdocstrings", "mkdocstrings_handlers.python")
               if importlib.util.find_spec(m.split(".")[0]) is None]
    if missing:
        if os.environ.get("CI") == "true":
            pytest.fail(f"the docs extra is not installed ({missing}): pip install -e '.[docs]'")
        pytest.skip(f"the docs extra is not installed ({missing}): pip install -e '.[docs]'")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    output = proc.stdout + proc.stderr
    warnings = [line for line in output.splitlines() if "WARNING" in line]
    assert proc.returncode == 0 and not warnings, output
    assert (tmp_path / "site" / "api" / "model" / "index.html").exists()
    assert "load_robot" in (tmp_path / "site" / "api" / "model" / "index.html").read_text()
