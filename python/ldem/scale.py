"""The scale law of ldem: the dimensionless groups of a case, two cases compared by them, and
the case exactly similar to one (``ldem scale groups``, ``compare`` and ``similar``)."""

from __future__ import annotations

from typing import Any, Dict

from . import _ldem
from ._ldem import Case

__all__ = ["DEFAULT_TOLERANCE", "compare", "groups", "make_similar"]

DEFAULT_TOLERANCE: float = 1e-9
"""The relative difference under which two group values agree (that of ``ldem scale compare``)."""


def groups(case: Case) -> Dict[str, Any]:
    """The dimensionless groups of a case.

    Returns a dict: ``pi`` (the Buckingham groups), ``paper`` (the paper's named groups) and
    ``characteristic`` (characteristic values), each a list of dicts with ``name``, ``value``
    and ``expression``; ``module_over_length`` and ``eps_p``.
    """
    return _ldem.scale_groups(case)


def compare(a: Case, b: Case, tolerance: float = DEFAULT_TOLERANCE) -> Dict[str, Any]:
    """Two cases compared by their groups and their dimensionless settings.

    Returns a dict: ``similar`` (every group agrees within ``tolerance`` and every setting is
    equal), ``groups`` (per group: ``group``, its values ``a`` and ``b``,
    ``relative_difference``, ``agrees``, and ``restore``: the input of b and the value that
    restores that group alone, or None), ``single_input_fixes`` (inputs of b each of which,
    changed alone, makes every group agree), ``settings`` (the settings that differ: ``key``,
    ``a``, ``b``) and ``tolerance``.
    """
    return _ldem.scale_compare(a, b, tolerance)


def make_similar(case: Case, length: float = 1.0, time: float = 1.0, mass: float = 1.0) -> Case:
    """The case exactly similar to ``case`` with lengths x ``length``, times x ``time`` and
    masses x ``mass``: every dimensional input scaled by its dimension, the module counts and
    dimensionless settings unchanged, the name kept.

    Raises CaseError when the similar case is not valid.
    """
    return _ldem.scale_make_similar(case, length, time, mass)
