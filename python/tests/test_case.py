"""Cases: TOML round trips, set and get by dotted keys, and the errors of invalid cases."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

import ldem
from conftest import ldem_cmd


def test_default_round_trips_through_toml(tmp_path: Path) -> None:
    case = ldem.Case.default()
    text = case.to_toml()
    again = ldem.Case.from_toml(text)
    assert again == case
    assert again.to_toml() == text
    f = tmp_path / "case.toml"
    f.write_text(text)
    assert ldem.Case.from_toml(f) == case  # a pathlib.Path
    assert ldem.Case.from_toml(str(f)) == case  # a string naming a file
    assert ldem.Case.from_toml(f).to_toml() == text


def test_a_changed_case_round_trips_and_differs_from_the_default() -> None:
    case = ldem.Case.default()
    case.set("geometry.modules", [12, 3, 4])
    case.set("material.young_modulus", 31.5e9)
    again = ldem.Case.from_toml(case.to_toml())
    assert again == case
    assert again != ldem.Case.default()
    assert again.get("geometry.modules") == [12, 3, 4]


def test_missing_values_take_their_defaults() -> None:
    case = ldem.Case.from_toml('name = "short"\n[geometry]\nmodules = [6, 2, 2]\n')
    assert case.name == "short"
    assert case.get("geometry.modules") == [6, 2, 2]
    default = ldem.Case.default()
    assert case.get("material.young_modulus") == default.get("material.young_modulus")


def test_set_and_get_convert_python_values() -> None:
    case = ldem.Case.default()
    case.set("geometry.modules", (20, 4, 4))
    assert case.get("geometry.modules") == [20, 4, 4]
    case.set("material.young_modulus", 25e9)
    assert case.get("material.young_modulus") == 25e9
    assert isinstance(case.get("material.young_modulus"), float)
    case.set("geometry.modules", np.array([8, 2, 2]))
    assert case.get("geometry.modules") == [8, 2, 2]
    case.set("material.poisson_ratio", np.float64(0.2))
    assert case.get("material.poisson_ratio") == 0.2
    case.set("random.seed", 7)
    assert case.get("random.seed") == 7
    case.set("random.fracture_energy", {"cv": 0.2, "correlation_length": 0.05})
    fe = case.get("random.fracture_energy")
    assert isinstance(fe, dict) and fe["cv"] == 0.2 and fe["correlation_length"] == 0.05
    assert isinstance(case.get("geometry"), dict)
    case.set("output.vtk", False)
    assert case.get("output.vtk") is False
    case.name = "renamed"
    assert case.name == "renamed" and case.get("name") == "renamed"


def test_none_removes_a_value_and_get_has_a_default() -> None:
    case = ldem.Case.default()
    case.set("random.seed", 11)
    case.set("random.seed", None)
    assert case.get("random.seed", "unset") == "unset"
    with pytest.raises(KeyError):
        case.get("random.seed")
    with pytest.raises(KeyError):
        case.get("material.no_such_value")


def test_a_copy_is_independent() -> None:
    case = ldem.Case.default()
    for other in (case.copy(), copy.copy(case), copy.deepcopy(case)):
        other.set("geometry.modules", [5, 2, 2])
        assert other != case
    assert case == ldem.Case.default()


def test_an_invalid_value_raises_case_error_with_its_key(ldem_bin: Path) -> None:
    case = ldem.Case.default()
    before = case.to_toml()
    with pytest.raises(ldem.CaseError) as e:
        case.set("geometry.modules", [0, 4, 4])
    assert isinstance(e.value, ValueError)
    assert e.value.key == "geometry.modules"
    # The same message as the command's, after its "ldem: ".
    r = ldem_cmd(ldem_bin, "check", "--set", "geometry.modules=[0,4,4]")
    assert r.returncode == 65
    assert r.stderr.strip() == "ldem: " + str(e.value)
    assert str(e.value).startswith("invalid case: geometry.modules")
    # A refused value leaves the case as it was.
    assert case.to_toml() == before


def test_case_errors_from_text_and_unknown_keys() -> None:
    with pytest.raises(ldem.CaseError) as e:
        ldem.Case.from_toml("[material]\nyoung_modulus = -1.0\n")
    assert e.value.key == "material.young_modulus"
    with pytest.raises(ldem.CaseError) as e:
        ldem.Case.from_toml("[geometry\nmodules = 3")
    assert e.value.key is None
    with pytest.raises(ldem.CaseError):
        ldem.Case.default().set("material.no_such_value", 1.0)
    with pytest.raises(ldem.CaseError):
        ldem.Case.default().set("material.young_modulus", "stiff")
    with pytest.raises(TypeError):
        ldem.Case.default().set("material.young_modulus", object())


def test_a_missing_file_is_an_os_error(tmp_path: Path) -> None:
    with pytest.raises(OSError):
        ldem.Case.from_toml(tmp_path / "missing.toml")
    with pytest.raises(OSError):
        ldem.Case.from_toml(str(tmp_path / "missing.toml"))


def test_check_gives_the_figures_of_the_command(ldem_bin: Path) -> None:
    case = ldem.Case.default()
    case.set("geometry.modules", [10, 2, 2])
    c = ldem.check(case)
    # A box of nx*ny*nz modules has (nx+1)(ny+1)(nz+1) corner nodes and one centre node each.
    assert c["nodes"] == 11 * 3 * 3 + 10 * 2 * 2
    r = ldem_cmd(ldem_bin, "check", "--set", "geometry.modules=[10,2,2]")
    assert r.returncode == 0, r.stderr
    lines = dict(l.split(": ", 1) for l in r.stdout.splitlines() if ": " in l and not l.startswith(" "))
    assert int(lines["nodes"]) == c["nodes"]
    assert int(lines["bars"]) == c["bars"]
    assert float(lines["eps_p"]) == pytest.approx(c["eps_p"], rel=1e-6)
    assert float(lines["time step"].split(" s")[0]) == pytest.approx(c["dt"], rel=1e-6)
    assert sum(f["bars"] for f in c["families"]) == c["bars"]
    assert [f["family"] for f in c["families"]] == ["corner-normal", "centre-normal", "diagonal"]
    assert all(f["kr"] >= 1 for f in c["families"])
    # The default step: safety 0.9 on the bar-space bound, below its stability limit.
    assert c["dt"] == pytest.approx(0.9 * 2 / c["omega_bar_space"], rel=1e-12)
    assert c["dt"] < 2 / c["omega_bar_space"]
    assert c["omega_estimate"] <= c["omega_bar_space"] <= c["omega_gershgorin"]
    assert c["total_mass"] > 0 and c["planned"]["to_failure"] is True
    assert c["memory_bytes"] > 0 and c["largest_stable_module"] > case.get("geometry.module_size")
