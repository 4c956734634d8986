"""The studies of ldem: Monte Carlo, size effect and rate effect (``ldem mc``,
``ldem size-effect``, ``ldem rate-effect``), their realizations as numpy arrays."""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from . import _ldem
from ._ldem import Case


def _floats(values: List[Optional[float]]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def _group(g: Dict[str, Any]) -> Dict[str, Any]:
    g["seeds"] = np.array(g["seeds"], dtype=np.uint64)
    g["values"] = {k: _floats(v) for k, v in g["values"].items()}
    return g


def mc(case: Case, n: int, threads: Optional[int] = None) -> Dict[str, Any]:
    """A Monte Carlo study: ``n`` realizations of a heterogeneous case (``ldem mc``).

    Realization k has its own seed from the case's ``random.seed`` (one from the clock when
    it is not set). Realizations run in parallel on ``threads`` threads (None: the case's
    ``run.threads``). Returns a dict: ``seed``, ``n``, ``group`` (``seeds`` uint64 array,
    ``stop_reasons``, ``values``: per response ``sigma_f``, ``sigma_r``, ``eps_r``,
    ``eps_max``, the energies and ``broken_bars``, a float64 array over the realizations,
    NaN where a response was not reached; ``stats``: per response ``mean``, ``sd`` and the
    rest of ``ldem mc``'s statistics) and ``mean_curve`` (float64 arrays ``strain``, ``mean``,
    ``sd`` and int64 ``realizations``).

    Ctrl-C stops the study and raises KeyboardInterrupt; CaseError for an invalid case or n.
    """
    r = _ldem.study_mc(case, n, threads)
    r["group"] = _group(r["group"])
    pts = r["mean_curve"]
    r["mean_curve"] = {
        "strain": _floats([p["strain"] for p in pts]),
        "mean": _floats([p["mean"] for p in pts]),
        "sd": _floats([p["sd"] for p in pts]),
        "realizations": np.array([p["realizations"] for p in pts], dtype=np.int64),
    }
    return r


def size_effect(
    case: Case,
    sizes: Sequence[float],
    n: int,
    round: bool = False,
    threads: Optional[int] = None,
) -> Dict[str, Any]:
    """A size-effect study: geometrically similar specimens of the characteristic sizes
    ``sizes`` [m] at the case's module size, ``n`` realizations each (``ldem size-effect``).

    ``round``: sizes that are not whole module counts are rounded to them (``notes`` says
    how), as ``--round`` does; else such sizes are refused.
    Returns a dict: ``seed``, ``n``, ``notes``, ``ft``, ``bazant`` (Bažant's law through the
    mean strengths, or None), ``power_laws`` (per response, the fit of Y = Ya lambda^r or
    None), ``sizes`` (per size, smallest first: ``d``, ``lambda``, ``modules``,
    ``section_area``, ``strength_ratio``, ``energy_per_area`` and ``group`` as in
    :func:`mc`), and the float64 arrays ``d`` and ``sigma_r_mean`` over the sizes.
    """
    r = _ldem.study_size_effect(case, [float(s) for s in sizes], n, round, threads)
    for s in r["sizes"]:
        s["group"] = _group(s["group"])
    r["d"] = _floats([s["d"] for s in r["sizes"]])
    r["sigma_r_mean"] = _floats([s["group"]["stats"]["sigma_r"]["mean"] for s in r["sizes"]])
    return r


def rate_effect(
    case: Case,
    rates: Sequence[float],
    n: int,
    threads: Optional[int] = None,
) -> Dict[str, Any]:
    """A rate-effect study: one specimen at the overall strain rates ``rates`` [1/s], ``n``
    realizations each (``ldem rate-effect``).

    Returns a dict: ``seed``, ``n``, ``power_laws`` (per response, the fit over theta, or
    None), ``rates`` (per rate, lowest first: ``rate``, ``theta``, ``dif`` with ``value``,
    ``ci_low``, ``ci_high``, and ``group`` as in :func:`mc`), and the float64 arrays ``rate``
    and ``dif`` over the rates.
    """
    r = _ldem.study_rate_effect(case, [float(x) for x in rates], n, threads)
    for s in r["rates"]:
        s["group"] = _group(s["group"])
    r["rate"] = _floats([s["rate"] for s in r["rates"]])
    r["dif"] = _floats([s["dif"]["value"] for s in r["rates"]])
    return r
