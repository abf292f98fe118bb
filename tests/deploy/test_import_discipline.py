"""The import discipline CI enforces (`make lint` runs tools/check_imports.py, issue 15).

The project is clean: no import cycle, no module reaching another module's underscore
names, and every function-level import of a project module says why it is lazy. A small
package written here with one of each violation shows the check fails on them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CHECK = ROOT / "tools" / "check_imports.py"


def _check(root: Path, *packages: str) -> subprocess.CompletedProcess[str]:
    args = [sys.executable, str(CHECK), "--root", str(root)]
    if packages:
        args += ["--packages", ",".join(packages)]
    return subprocess.run(args, capture_output=True, text=True, timeout=120)


def test_the_project_has_no_cycle_no_private_reach_in_and_no_unexplained_lazy_import() -> None:
    proc = _check(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def _write(root: Path, rel: str, text: str) -> None:
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_a_cycle_a_private_import_and_an_unexplained_lazy_import_each_fail(tmp_path: Path) -> None:
    _write(tmp_path, "pkg/__init__.py", "")
    _write(tmp_path, "pkg/a.py", "from pkg.b import helper\n")
    # b imports a back only inside a function: still a cycle, and a lazy import with no reason.
    _write(tmp_path, "pkg/b.py", "def helper():\n    from pkg import a\n    return a\n")
    _write(tmp_path, "pkg/c.py", "from pkg.d import _secret\n")
    _write(tmp_path, "pkg/d.py", "_secret = 1\n")
    proc = _check(tmp_path, "pkg")
    out = proc.stdout
    assert proc.returncode == 1, out
    assert "cycle: cycle pkg.a pkg.b" in out
    assert "private: pkg.c -> pkg.d._secret" in out
    assert "function-import: pkg.b:helper -> pkg.a" in out


def test_a_lazy_import_that_says_why_is_accepted(tmp_path: Path) -> None:
    _write(tmp_path, "pkg/__init__.py", "")
    _write(tmp_path, "pkg/plot.py", "X = 1\n")
    _write(tmp_path, "pkg/cli.py", "def main():\n    from pkg.plot import X  # lazy-import: matplotlib (extra sim)\n    return X\n")
    proc = _check(tmp_path, "pkg")
    assert proc.returncode == 0, proc.stdout + proc.stderr
