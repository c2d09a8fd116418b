"""One shallow hierarchy of errors; the CLI maps each class to an exit code."""

from __future__ import annotations


class SkydesignError(Exception):
    """Base class of every error skydesign raises on purpose."""


class InputError(SkydesignError):
    """Unreadable or invalid input (exit code 2).

    ``problems`` holds every problem found, each a full sentence saying what failed, where and how
    to fix it; validation collects them all before raising.
    """

    def __init__(self, problems: list[str] | str):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class SolverFailure(SkydesignError):
    """The convex solver did not return a trustworthy answer (exit code 3).

    ``status`` names what happened (the cvxpy status, e.g. ``optimal_inaccurate``, ``user_limit``,
    ``solver_error``), or is None.
    """

    def __init__(self, message: str, status: str | None = None):
        super().__init__(message)
        self.status = status
