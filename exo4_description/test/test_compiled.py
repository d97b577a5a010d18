"""Layer 1: the disk cache of exo4's kernels follows the files of the functions they call."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from exo4_description.compiled import COMPILED

pytestmark = pytest.mark.skipif(not COMPILED, reason="numba is not installed")

DEP = "from exo4_description.compiled import njit\n@njit\ndef f(x):\n    return x + {n}\n"
USER = ("{imp}\nfrom kdep import f\n@{deco}\ndef g(x):\n    return f(x) * 2\n")


def _g_of_1(folder: Path, user: str) -> int:
    out = subprocess.run([sys.executable, "-c", f"import {user}; print({user}.g(1))"],
                         cwd=folder, capture_output=True, text=True, timeout=300, check=True)
    return int(out.stdout.split()[-1])


def _tree(folder: Path) -> None:
    (folder / "kdep.py").write_text(DEP.format(n=1))
    (folder / "kuser.py").write_text(USER.format(
        imp="from exo4_description.compiled import njit", deco="njit"))
    (folder / "plain.py").write_text(USER.format(imp="import numba",
                                                 deco="numba.njit(cache=True)"))


@pytest.mark.slow
def test_a_changed_callee_in_another_file_recompiles_the_kernel(tmp_path: Path) -> None:
    """g (cached) calls f from another file; after f changes, a new process runs the new
    f through exo4's njit, while plain numba.njit(cache=True) keeps the stale one (the
    reason for the dependency stamp)."""
    _tree(tmp_path)
    assert _g_of_1(tmp_path, "kuser") == 4
    assert _g_of_1(tmp_path, "plain") == 4
    (tmp_path / "kdep.py").write_text(DEP.format(n=2))
    assert _g_of_1(tmp_path, "kuser") == 6
    assert _g_of_1(tmp_path, "plain") == 4          # numba's own stamp: g's file only

