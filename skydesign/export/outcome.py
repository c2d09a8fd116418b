"""The outcome of checking one file (a certificate, or the error that stopped it) and the exit codes
that CI scripts read from it."""

from __future__ import annotations

from dataclasses import dataclass

from skydesign.certify import (
    Certificate,
)

# --------------------------------------------------------------------------- several files (pre-commit, CI)
EXIT_CODES = {"certified": 0, "not_certified": 1, "input_error": 2, "internal_error": 3}


@dataclass(frozen=True)
class Outcome:
    """What ``certify`` made of one network file: its certificate, or the problems that stopped it.

    ``status`` is ``certified``, ``not_certified``, ``input_error`` (exit 2) or ``internal_error`` (exit 3).
    """

    path: str
    certificate: Certificate | None = None
    problems: tuple = ()
    error_status: str = "input_error"

    @property
    def status(self) -> str:
        return self.error_status if self.certificate is None else self.certificate.status

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.status]


def worst_exit_code(outcomes) -> int:
    """The exit code of several files: the worst of theirs (0 < 1 < 2 < 3)."""
    return max((o.exit_code for o in outcomes), default=0)
