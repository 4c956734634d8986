"""The exceptions of ldem."""

from __future__ import annotations

from typing import Any, Optional


class CaseError(ValueError):
    """An invalid case, or an invalid value given to one.

    ``str(error)`` is the message ``ldem`` prints for it (``invalid case: ...``), and
    ``error.key`` the dotted key it is about (``"geometry.modules"``), or None when the
    message names none.
    """

    def __init__(self, message: str, key: Optional[str] = None) -> None:
        super().__init__(message)
        self.message: str = message
        self.key: Optional[str] = key


class NumericalError(RuntimeError):
    """A run failed numerically (a NaN, or an energy residual that runs away).

    ``error.run`` is the :class:`ldem.Run` up to that step (its ``stop_reason`` is
    ``"numerical-failure"``); with ``out=``, the run directory holds the same, as
    ``ldem run`` leaves it.
    """

    def __init__(self, message: str, run: Any = None) -> None:
        super().__init__(message)
        self.message: str = message
        self.run: Any = run
