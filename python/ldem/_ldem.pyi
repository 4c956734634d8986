"""The extension module of ldem (Rust): cases, their figures and runs. Use it through ``ldem``."""

import os
from typing import Any, Dict, List, Optional, Tuple, Union

__version__: str
HISTORY_COLUMNS: List[str]
"""The common columns of ``history.csv``, in order (a test's own columns follow them)."""

TomlValue = Union[bool, int, float, str, List[Any], Dict[str, Any]]

class Case:
    """A case of the lattice discrete element method: geometry, material, loading, test,
    random fields, run and output settings, every default filled in and validated.

    A case is changed with :meth:`set` and read with :meth:`get`, by the dotted keys of the
    case file (``geometry.modules``, ``material.young_modulus``); every change is validated
    at once, as ``ldem run --set KEY=VALUE`` validates it.
    """

    @staticmethod
    def default() -> "Case":
        """The default case (``ldem init`` writes it, commented)."""
    @staticmethod
    def from_toml(source: Union[str, "os.PathLike[str]"]) -> "Case":
        """A case from a file or from TOML text.

        ``source`` is read as a file when it is an ``os.PathLike`` or a string naming an
        existing file (``geometry.voxels`` then relative to the file's folder), else as TOML
        text (voxel paths relative to the working directory). Missing values take their
        defaults.

        Raises CaseError (invalid TOML or values, with ``key``), OSError (a file that cannot
        be read, or a string that looks like a file name but names none).
        """
    def set(self, key: str, value: Optional[TomlValue]) -> None:
        """Sets the value of a dotted key, e.g. ``case.set("geometry.modules", [40, 8, 8])``.

        Python values become TOML values: bool, int, float, str, lists or tuples, dicts with
        str keys (tables), numpy scalars and arrays. None removes the key (its default
        applies). The case is validated; on a CaseError it is left unchanged.
        """
    def get(self, key: str, default: Any = None) -> Any:
        """The value of a dotted key as a Python value (tables as dicts, arrays as lists).

        A key that is not set (an optional value such as ``random.seed``) or not a key of the
        case gives ``default`` when one is given, else raises KeyError.
        """
    def to_toml(self) -> str:
        """The case as TOML text with every default filled in (what ``case.toml`` of a run
        directory holds); ``Case.from_toml`` reads it back to an equal case."""
    def to_dict(self) -> Dict[str, Any]:
        """The whole case as nested dicts."""
    def copy(self) -> "Case":
        """An independent copy."""
    def warnings(self) -> List[str]:
        """Warnings that do not stop a run, as ``ldem check`` prints them."""
    @property
    def name(self) -> str:
        """The case's name (``runs/NAME`` is the default folder of ``ldem run``)."""
    @name.setter
    def name(self, value: str) -> None: ...
    def __eq__(self, other: object) -> bool:
        """Cases are equal when their TOML texts are."""
    def __copy__(self) -> "Case": ...
    def __deepcopy__(self, memo: Any) -> "Case": ...

def check(case: Case) -> Dict[str, Any]:
    """The derived figures of a case (see ``ldem.check``)."""

def run(
    case: Case,
    threads: Optional[int] = None,
    out: Union[str, "os.PathLike[str]", None] = None,
    progress: bool = False,
    force: bool = False,
) -> Dict[str, Any]:
    """Runs a case and returns its raw result (``history`` as (name, dtype, bytes), ``final``
    as (name, dtype, shape, bytes), ``summary``, ``stop_reason``, ``failure``, ``out``);
    ``ldem.run`` wraps it in an ``ldem.Run``."""

def version() -> str:
    """The version and the commit, as ``ldem --version`` prints them."""

def scale_groups(case: Case) -> Dict[str, Any]:
    """The dimensionless groups of a case (see ``ldem.scale.groups``)."""

def scale_compare(a: Case, b: Case, tolerance: float = 1e-9) -> Dict[str, Any]:
    """Two cases compared by their groups and settings (see ``ldem.scale.compare``)."""

def scale_make_similar(case: Case, length: float = 1.0, time: float = 1.0, mass: float = 1.0) -> Case:
    """The case exactly similar to ``case`` (see ``ldem.scale.make_similar``)."""

def study_mc(case: Case, n: int, threads: Optional[int] = None) -> Dict[str, Any]:
    """A Monte Carlo study as plain lists and dicts (see ``ldem.mc``)."""

def study_size_effect(
    case: Case, sizes: List[float], n: int, round: bool = False, threads: Optional[int] = None
) -> Dict[str, Any]:
    """A size-effect study as plain lists and dicts (see ``ldem.size_effect``)."""

def study_rate_effect(case: Case, rates: List[float], n: int, threads: Optional[int] = None) -> Dict[str, Any]:
    """A rate-effect study as plain lists and dicts (see ``ldem.rate_effect``)."""
