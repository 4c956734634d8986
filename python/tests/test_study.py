"""Studies from Python: Monte Carlo against ldem mc, size and rate effects."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

import ldem
from conftest import ldem_cmd

# A heterogeneous 10 x 2 x 2 bar: a Weibull field of the fracture energy.
RANDOM = {
    "geometry.modules": [10, 2, 2],
    "random.fracture_energy": {"cv": 0.3, "correlation_length": 0.05},
    "random.seed": 3,
}


def random_case() -> ldem.Case:
    case = ldem.Case.default()
    for k, v in RANDOM.items():
        case.set(k, v)
    return case


def test_mc_equals_the_command(ldem_bin: Path, tmp_path: Path) -> None:
    case = random_case()
    m = ldem.mc(case, 3, threads=2)
    g = m["group"]
    assert m["seed"] == 3 and m["n"] == 3
    assert g["seeds"].dtype == np.uint64 and len(set(g["seeds"].tolist())) == 3
    s = g["values"]["sigma_r"]
    assert s.shape == (3,) and np.all(s > 0)
    # Different fields give different strengths.
    assert len(set(s.tolist())) == 3
    assert g["stats"]["sigma_r"]["mean"] == pytest.approx(s.mean(), rel=1e-12)
    curve = m["mean_curve"]
    assert curve["strain"].shape == curve["mean"].shape and curve["strain"][0] == 0
    assert np.nanmax(curve["mean"]) <= s.max()

    f = tmp_path / "case.toml"
    f.write_text(case.to_toml())
    out = tmp_path / "mc"
    r = ldem_cmd(ldem_bin, "mc", str(f), "-n", "3", "--threads", "2", "--quiet", "--out", str(out))
    assert r.returncode == 0, r.stderr
    with open(out / "realizations.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(row["seed"]) for row in rows] == g["seeds"].tolist()
    assert [row["stop_reason"] for row in rows] == g["stop_reasons"]
    for key, values in g["values"].items():
        cells = [row[key] for row in rows]
        assert [float(c) if c else np.nan for c in cells] == pytest.approx(values.tolist(), rel=1e-9, nan_ok=True), key


def test_size_effect_orders_the_sizes() -> None:
    case = random_case()
    d0 = ldem.check(case)["test"]["characteristic_size"]
    s = ldem.size_effect(case, [d0, 2 * d0], 2, threads=2)
    assert s["d"].tolist() == pytest.approx([d0, 2 * d0])
    assert [z["lambda"] for z in s["sizes"]] == pytest.approx([1.0, 2.0])
    assert s["sizes"][0]["strength_ratio"] == pytest.approx(1.0)
    m0, m1 = (z["modules"] for z in s["sizes"])
    assert m1 == [2 * m for m in m0]
    assert np.all(s["sigma_r_mean"] > 0)
    assert set(s["power_laws"]) >= {"sigma_r", "eps_r"}
    with pytest.raises(ldem.CaseError):
        ldem.size_effect(case, [d0], 0)


def test_rate_effect_has_a_dif_of_one_at_the_lowest_rate() -> None:
    case = random_case()
    r = ldem.rate_effect(case, [0.5, 2.0], 2, threads=2)
    assert r["rate"].tolist() == [0.5, 2.0]
    assert r["dif"][0] == pytest.approx(1.0)
    assert [z["theta"] for z in r["rates"]] == pytest.approx([1.0, 4.0])
    assert all(len(z["group"]["values"]["sigma_r"]) == 2 for z in r["rates"])
