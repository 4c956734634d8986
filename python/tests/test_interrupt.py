"""Ctrl-C stops a run from Python: SIGINT to a process running ldem.run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import os, sys, time
import ldem

def tasks():
    return len(os.listdir("/proc/self/task"))

out = sys.argv[1]
case = ldem.Case.default()
# A slow loading: the run to failure takes minutes.
case.set("geometry.modules", [30, 6, 6])
case.set("loading.strain_rate", 0.001)
before = tasks()
try:
    ldem.run(case, threads=2, out=out, progress=True)
    print("finished", flush=True)
except KeyboardInterrupt:
    time.sleep(0.5)
    print("interrupted", before, tasks(), flush=True)
"""


def test_sigint_stops_the_run_and_raises_keyboard_interrupt(tmp_path: Path) -> None:
    out = tmp_path / "run"
    p = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # The first progress line (after two seconds) says the run is under way.
        line = p.stderr.readline()
        assert " steps/s" in line, line + p.stderr.read()
        assert line.startswith("ldem: step"), line + p.stderr.read()
        sent = time.monotonic()
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=120)
        took = time.monotonic() - sent
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, stderr
    words = stdout.split()
    assert words[0] == "interrupted", stdout + stderr
    # No thread of the run is left: as many as before it.
    assert int(words[2]) == int(words[1]), stdout
    assert took < 60
    # The run ended at the signal, long before its end.
    assert "interrupted after" in stderr, stderr
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "interrupted"
    assert (out / "checkpoint.bin").is_file()
    assert (out / "history.csv").is_file()
