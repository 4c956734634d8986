"""The scale law from Python: groups, comparisons and similar cases, against ldem scale."""

from __future__ import annotations

from pathlib import Path

import pytest

import ldem
from conftest import ldem_cmd


def test_a_similar_case_has_the_same_groups() -> None:
    case = ldem.Case.default()
    case.set("geometry.modules", [10, 2, 2])
    big = ldem.scale.make_similar(case, length=10.0, time=10.0, mass=1000.0)
    assert big.get("geometry.modules") == [10, 2, 2]
    assert big.get("geometry.module_size") == pytest.approx(10 * case.get("geometry.module_size"))
    assert big.name == case.name
    c = ldem.scale.compare(case, big)
    assert c["similar"] is True and c["settings"] == []
    assert c["groups"] and all(g["agrees"] for g in c["groups"])
    ga, gb = ldem.scale.groups(case), ldem.scale.groups(big)
    assert [g["name"] for g in ga["pi"]] == [g["name"] for g in gb["pi"]]
    for x, y in zip(ga["pi"], gb["pi"]):
        assert y["value"] == pytest.approx(x["value"], rel=1e-9)
    assert ga["eps_p"] == pytest.approx(ldem.check(case)["eps_p"])


def test_a_changed_input_breaks_similarity_and_is_named() -> None:
    a = ldem.Case.default()
    b = a.copy()
    b.set("material.fracture_energy", 2 * a.get("material.fracture_energy"))
    c = ldem.scale.compare(a, b)
    assert c["similar"] is False
    broken = [g for g in c["groups"] if not g["agrees"]]
    assert broken and all(g["relative_difference"] > 0.1 for g in broken)
    assert any(f["variable"] == "Gf" and f["restoring"] == pytest.approx(a.get("material.fracture_energy"))
               for f in c["single_input_fixes"]), c["single_input_fixes"]


def test_make_similar_refuses_a_zero_factor() -> None:
    with pytest.raises(ldem.CaseError):
        ldem.scale.make_similar(ldem.Case.default(), length=0.0)


def test_make_similar_equals_the_command(ldem_bin: Path, tmp_path: Path) -> None:
    case = ldem.Case.default()
    src = tmp_path / "a.toml"
    src.write_text(case.to_toml())
    out = tmp_path / "b.toml"
    r = ldem_cmd(ldem_bin, "scale", "make", str(src), "--length", "2", "--time", "3", "--mass", "5",
                 "--name", case.name, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert ldem.scale.make_similar(case, 2.0, 3.0, 5.0) == ldem.Case.from_toml(out)
