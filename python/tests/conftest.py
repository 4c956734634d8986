"""Fixtures of the ldem Python tests.

Several tests compare the package with the ``ldem`` command on the same case. The command is
found, in this order: the path in the environment variable ``LDEM_BIN``; the newer of
``target/release/ldem`` and ``target/debug/ldem`` of the workspace this folder belongs to;
else it is built with ``cargo build -p ldem-cli`` (into ``target/debug``). When none of these
works, the tests that need it are skipped.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from typing import List, Optional

import pytest

ROOT = Path(__file__).resolve().parents[2]

# A small case: a 10 x 2 x 2 bar of the default material in tension, run to failure.
SMALL = ["geometry.modules=[10,2,2]"]


def _find_ldem() -> Optional[Path]:
    env = os.environ.get("LDEM_BIN")
    if env:
        return Path(env)
    found = [ROOT / "target" / p / "ldem" for p in ("release", "debug")]
    found = [p for p in found if p.is_file()]
    if found:
        return max(found, key=lambda p: p.stat().st_mtime)
    if shutil.which("cargo") and (ROOT / "Cargo.toml").is_file():
        r = subprocess.run(["cargo", "build", "--quiet", "-p", "ldem-cli"], cwd=ROOT)
        if r.returncode == 0:
            return ROOT / "target" / "debug" / "ldem"
    return None


@pytest.fixture(scope="session")
def ldem_bin() -> Path:
    p = _find_ldem()
    if p is None:
        pytest.skip("the ldem command was not found (set LDEM_BIN, or build it with cargo build -p ldem-cli)")
    return p


def ldem_cmd(ldem_bin: Path, *args: str) -> subprocess.CompletedProcess:
    """Runs the ldem command; returns the completed process (text output)."""
    return subprocess.run([str(ldem_bin), *args], capture_output=True, text=True, timeout=600)


def sets(overrides: List[str]) -> List[str]:
    out: List[str] = []
    for o in overrides:
        out += ["--set", o]
    return out


@pytest.fixture(scope="session")
def cli_run(ldem_bin: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run directory of ``ldem run --threads 1`` on the small case."""
    out = tmp_path_factory.mktemp("cli") / "run"
    r = ldem_cmd(ldem_bin, "run", "--quiet", "--threads", "1", "--out", str(out), *sets(SMALL))
    assert r.returncode == 0, r.stderr
    return out
