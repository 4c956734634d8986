"""Runs from Python against the ldem command on the same case: the same history, summary and
run directory; the final state; threads; the errors of runs."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Dict, List

import numpy as np
import pytest

import ldem
from conftest import SMALL

# Fields of summary.json that measure the machine, not the run.
TIMING = {"wall_seconds", "bar_steps_per_second"}
COUNTS = {"damaged_bars", "broken_bars", "step"}


def small_case() -> ldem.Case:
    case = ldem.Case.default()
    for o in SMALL:
        key, value = o.split("=", 1)
        case.set(key, json.loads(value))
    return case


@pytest.fixture(scope="module")
def py_run() -> ldem.Run:
    return ldem.run(small_case(), threads=1)


def read_csv(path: Path) -> Dict[str, List[str]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {name: [r[k] for r in body] for k, name in enumerate(header)}


def test_history_equals_the_commands_csv(py_run: ldem.Run, cli_run: Path) -> None:
    table = read_csv(cli_run / "history.csv")
    assert list(py_run.history) == list(table)
    assert list(py_run.history)[: len(ldem.HISTORY_COLUMNS)] == list(ldem.HISTORY_COLUMNS)
    assert len(py_run.history["time"]) > 10
    for name, text in table.items():
        a = py_run.history[name]
        if name in COUNTS:
            assert a.dtype == np.int64
            expected = np.array([int(t) for t in text], dtype=np.int64)
        else:
            assert a.dtype == np.float64
            expected = np.array([float(t) for t in text], dtype=np.float64)
        # Exactly: the file holds the shortest text that reads back to the same f64.
        assert np.array_equal(a, expected), name


def test_summary_equals_summary_json(py_run: ldem.Run, cli_run: Path) -> None:
    on_disk = json.loads((cli_run / "summary.json").read_text())
    assert list(py_run.summary) == list(on_disk)
    for k, v in on_disk.items():
        if k not in TIMING:
            # "commit" differs when the command and the package were built from different
            # commits: rebuild the older one.
            assert py_run.summary[k] == v, k
    assert py_run.stop_reason == on_disk["stop_reason"] == "specimen-failed"
    assert py_run.summary["sigma_r"] > 0 and py_run.summary["broken_bars"] > 0


def test_final_state(py_run: ldem.Run) -> None:
    f = py_run.final
    n, m = py_run.summary["nodes"], py_run.summary["bars"]
    assert f.positions.shape == (n, 3) and f.displacements.shape == (n, 3)
    assert f.velocities.shape == (n, 3) and f.reference_positions.shape == (n, 3)
    assert f.bar_ends.shape == (m, 2) and f.bar_ends.dtype == np.int64
    assert f.bar_damage.shape == (m,) and f.bar_strain.shape == (m,) and f.bar_force.shape == (m,)
    assert f.broken.dtype == np.bool_ and f.broken.shape == (m,)
    assert int(f.broken.sum()) == py_run.summary["broken_bars"]
    assert int(f.broken.sum()) == py_run.history["broken_bars"][-1]
    assert np.array_equal(f.displacements, f.positions - f.reference_positions)
    assert f.bar_ends.min() >= 0 and f.bar_ends.max() < n
    assert np.all((f.bar_damage >= 0) & (f.bar_damage <= 1))
    assert np.all(f.bar_damage[f.broken] == 1)
    assert np.all(f.bar_force[f.broken] <= 0)
    # The specimen was pulled apart along x: the far end moved in +x.
    assert f.displacements[:, 0].max() > 0
    assert set(f.as_dict()) >= {"positions", "bar_damage", "broken"}


def test_threads_give_identical_results(py_run: ldem.Run) -> None:
    two = ldem.run(small_case(), threads=2)
    assert two.summary["threads"] == 2 and py_run.summary["threads"] == 1
    for k in py_run.history:
        assert np.array_equal(py_run.history[k], two.history[k]), k
    for k, v in py_run.final.as_dict().items():
        assert np.array_equal(v, getattr(two.final, k)), k


def test_out_writes_the_commands_run_directory(tmp_path: Path, cli_run: Path) -> None:
    out = tmp_path / "py"
    r = ldem.run(small_case(), threads=1, out=out)
    assert r.out == str(out)
    assert (out / "history.csv").read_bytes() == (cli_run / "history.csv").read_bytes()
    assert (out / "case.toml").read_bytes() == (cli_run / "case.toml").read_bytes()
    cli_files = sorted(p.relative_to(cli_run).as_posix() for p in cli_run.rglob("*"))
    py_files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))
    assert py_files == cli_files
    on_disk = json.loads((out / "summary.json").read_text())
    assert {k: v for k, v in on_disk.items() if k not in TIMING} == {
        k: v for k, v in r.summary.items() if k not in TIMING
    }
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "finished"
    # A directory that is not empty is refused, unless forced.
    with pytest.raises(OSError):
        ldem.run(small_case(), out=out)
    ldem.run(small_case(), out=out, force=True)


def test_out_writes_the_commands_events(tmp_path: Path, ldem_bin: Path) -> None:
    # With output.events, the run directory's events.csv (every bar's peak and break) is the
    # command's, byte for byte.
    from conftest import ldem_cmd, sets

    cli = tmp_path / "cli"
    r = ldem_cmd(ldem_bin, "run", "--quiet", "--threads", "1", "--out", str(cli),
                 *sets(SMALL + ["output.events=true"]))
    assert r.returncode == 0, r.stderr
    case = small_case()
    case.set("output.events", True)
    out = tmp_path / "py"
    ldem.run(case, threads=1, out=out)
    events = (cli / "events.csv").read_bytes()
    assert events.count(b"\n") > 10, "the small case must break bars"
    assert (out / "events.csv").read_bytes() == events


def test_to_pandas(py_run: ldem.Run) -> None:
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pip install pandas"):
            py_run.to_pandas()
        return
    df = py_run.to_pandas()
    assert list(df.columns) == list(py_run.history)
    assert np.array_equal(df["stress"].to_numpy(), py_run.history["stress"])


def test_a_case_refused_by_its_preparation_raises_case_error(tmp_path: Path) -> None:
    # Perturbed coordinates near the largest stable module: some bars get kr < 1.
    case = small_case()
    case.set("geometry.module_size", 0.95 * ldem.check(case)["largest_stable_module"])
    case.set("random.coordinate_cv", 0.2)
    case.set("random.seed", 1)
    with pytest.raises(ldem.CaseError) as e:
        ldem.run(case, out=tmp_path / "refused")
    assert "kr < 1" in str(e.value) and e.value.key is None
    status = json.loads((tmp_path / "refused" / "status.json").read_text())
    assert status["status"] == "error"
    case.set("random.unstable_bars", "clip")
    assert ldem.run(case).stop_reason == "specimen-failed"


def test_a_numerical_failure_raises_with_the_run(tmp_path: Path) -> None:
    case = small_case()
    c = ldem.check(case)
    # Ten times the stability limit 2 / omega_max.
    case.set("run.time_step", 20.0 / c["omega_gershgorin"])
    with pytest.raises(ldem.NumericalError) as e:
        ldem.run(case, out=tmp_path / "failed")
    assert isinstance(e.value, RuntimeError)
    run = e.value.run
    assert run.stop_reason == "numerical-failure" and run.failure
    status = json.loads((tmp_path / "failed" / "status.json").read_text())
    assert status["status"] == "error"
