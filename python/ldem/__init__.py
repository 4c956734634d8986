"""ldem: lattice discrete element method (LDEM) simulations of fracture in quasi-brittle solids.

A case is read from TOML (or taken as the default) and changed by dotted keys; a run gives
its history as numpy arrays keyed by the columns of ``history.csv``, its summary as
``summary.json`` holds it, and its final state::

    import ldem
    case = ldem.Case.default()
    case.set("geometry.modules", [10, 2, 2])
    run = ldem.run(case)
    print(run.summary["sigma_r"], run.history["stress"].max())
"""

from __future__ import annotations

import os
from typing import Any, Dict, List, Optional, Union

import numpy as np

from . import _ldem, scale
from ._errors import CaseError, NumericalError
from ._study import mc, rate_effect, size_effect
from ._ldem import HISTORY_COLUMNS, Case, version

__version__: str = _ldem.__version__

__all__ = [
    "Case",
    "CaseError",
    "Final",
    "HISTORY_COLUMNS",
    "NumericalError",
    "Run",
    "check",
    "mc",
    "rate_effect",
    "run",
    "scale",
    "size_effect",
    "version",
]


def _array(dtype: str, data: bytes, shape: Any = None) -> np.ndarray:
    a = np.frombuffer(data, dtype=np.dtype(dtype)).copy()
    return a.reshape(shape) if shape is not None else a


class Final:
    """The final state of a run: the state of its last step, as ``final.vtu`` holds it.

    Attributes (numpy arrays; n nodes, m bars):
        positions: (n, 3) float64, node positions [m].
        reference_positions: (n, 3) float64, node positions before loading [m].
        displacements: (n, 3) float64, ``positions - reference_positions`` [m].
        velocities: (n, 3) float64 [m/s].
        bar_ends: (m, 2) int64, the two node indices of each bar.
        bar_family: (m,) int64, 0 corner normal, 1 centre normal, 2 diagonal.
        bar_damage: (m,) float64, damage in [0, 1].
        bar_strain: (m,) float64, strain from the positions.
        bar_force: (m,) float64, axial force [N].
        broken: (m,) bool, bars that carry no more tension.
    """

    positions: np.ndarray
    reference_positions: np.ndarray
    displacements: np.ndarray
    velocities: np.ndarray
    bar_ends: np.ndarray
    bar_family: np.ndarray
    bar_damage: np.ndarray
    bar_strain: np.ndarray
    bar_force: np.ndarray
    broken: np.ndarray

    def __init__(self, arrays: Dict[str, np.ndarray]) -> None:
        self._names = list(arrays)
        for k, v in arrays.items():
            setattr(self, k, v)

    def as_dict(self) -> Dict[str, np.ndarray]:
        """The arrays by name."""
        return {k: getattr(self, k) for k in self._names}

    def __repr__(self) -> str:
        return f"Final(nodes={len(self.positions)}, bars={len(self.bar_ends)}, broken={int(self.broken.sum())})"


class Run:
    """A finished (or stopped) run.

    Attributes:
        history: dict of numpy arrays keyed by the columns of ``history.csv``, in its order
            (float64; the counts ``damaged_bars``, ``broken_bars`` and ``step`` int64); the
            test's own columns (CMOD, lateral strain, ...) follow the common ones.
        summary: dict with the keys and values of ``summary.json`` (None where a response
            was not reached).
        final: :class:`Final`, the state of the last step.
        stop_reason: how the run ended: ``"specimen-failed"``, ``"end-time"``,
            ``"end-strain"``, ``"interrupted"`` or ``"numerical-failure"``.
        failure: what failed for a numerical failure, else None.
        out: the run directory written (``out=``), else None.
    """

    history: Dict[str, np.ndarray]
    summary: Dict[str, Any]
    final: Final
    stop_reason: str
    failure: Optional[str]
    out: Optional[str]

    def __init__(self, raw: Dict[str, Any]) -> None:
        self.history = {name: _array(dt, data) for name, dt, data in raw["history"]}
        self.summary = raw["summary"]
        self.final = Final({name: _array(dt, data, shape) for name, dt, shape, data in raw["final"]})
        self.stop_reason = raw["stop_reason"]
        self.failure = raw["failure"]
        self.out = raw["out"]

    @property
    def columns(self) -> List[str]:
        """The history's column names, in the order of ``history.csv``."""
        return list(self.history)

    def to_pandas(self) -> Any:
        """The history as a ``pandas.DataFrame`` (columns in the order of ``history.csv``).

        Raises ImportError when pandas is not installed.
        """
        try:
            import pandas as pd
        except ImportError as e:
            raise ImportError(
                "Run.to_pandas() needs pandas: pip install pandas (run.history is the same data as a dict of numpy arrays)"
            ) from e
        return pd.DataFrame(self.history)

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"Run(name={s.get('name')!r}, stop_reason={self.stop_reason!r}, steps={s.get('steps')}, "
            f"sigma_r={s.get('sigma_r')}, broken_bars={s.get('broken_bars')})"
        )


def check(case: Case) -> Dict[str, Any]:
    """The figures that follow from a case without running it, as ``ldem check`` prints them.

    The same library call as the command (``ldem_run::check``), as a dict: ``nodes``,
    ``bars``, ``total_mass``, ``test`` (a dict), ``eps_p``, ``families`` (a list of dicts with
    ``family``, ``bars``, ``ea``, ``kr``, ``fracture_area``), ``largest_stable_module``,
    ``omega_gershgorin`` and ``omega_bar_space`` (bounds), ``omega_estimate`` (from below),
    ``dt``, ``dt_source``,
    ``length_rf`` (1/Rf^2), ``length_gf_e`` (Gf/E), ``memory_bytes``, ``warnings``,
    ``fields`` (lines on the random fields), ``lattice_strength``, ``crack_energy``, and the
    output sizes ``final_vtu_bytes`` and ``frames_bytes`` (upper bounds: the VTK files are
    compressed); None where a figure was not
    computed. ``python/README.md`` lists every key.

    Raises CaseError when the case cannot be prepared (kr < 1, a lattice too large for this
    machine's memory).
    """
    return _ldem.check(case)


def run(
    case: Case,
    threads: Optional[int] = None,
    out: Union[str, "os.PathLike[str]", None] = None,
    progress: bool = False,
    force: bool = False,
) -> Run:
    """Runs a case and returns its :class:`Run`.

    The solver runs on ``threads`` worker threads (None: the case's ``run.threads``; 0: one
    per core) with the GIL released. With ``out``, the run directory is written exactly as
    ``ldem run --out OUT`` writes it (refused if not empty, unless ``force``). ``progress``
    prints a line to ``sys.stderr`` every two seconds. A case that draws at random and has no
    ``random.seed`` takes one from the clock, recorded in the summary's case.

    Ctrl-C (SIGINT) stops the run at its next step: the run directory, if any, is left as
    interrupted (``ldem run --resume`` continues it) and KeyboardInterrupt is raised.

    Raises CaseError for an invalid case, OSError when the run directory cannot be written,
    and NumericalError for a numerical failure (its ``run`` attribute holds the results up to
    that step, which ``out`` has written too).
    """
    raw = _ldem.run(case, threads, None if out is None else os.fspath(out), progress, force)
    result = Run(raw)
    if result.stop_reason == "numerical-failure":
        raise NumericalError(f"numerical failure: {result.failure}", result)
    return result
