"""One status vocabulary for every result of the package, and the exit code of each."""
from __future__ import annotations

import enum

__all__ = ["Status", "EXIT_CODES", "exit_code"]


class Status(enum.StrEnum):
    """Where a solve stands; a finished result carries any value but ``RUNNING``.

    A ``StrEnum``: it compares equal to its value (``Status.CONVERGED == "converged"``) and
    writes as that value in JSON and CSV.
    """

    RUNNING = "running"              # the state machine has not finished
    CONVERGED = "converged"          # the tolerances were met (or, the message says, the QPs' accuracy)
    MAX_ITERATIONS = "max_iterations"  # stopped at the iteration limit, not converged
    INFEASIBLE = "infeasible"        # the constraints cannot be met; the least violation is reported
    SOLVER_FAILED = "solver_failed"  # the QP solver failed, or the trust region collapsed short of a verdict
    INTERRUPTED = "interrupted"      # the user interrupted (Ctrl-C)

    @property
    def success(self) -> bool:
        """True for ``CONVERGED`` only."""
        return self is Status.CONVERGED


#: Exit code of the command line for each status: 0 success; 1 a well-formed request that
#: failed (infeasible, not converged, solver failure, a closed loop that missed its targets);
#: 2 bad input (argparse's own code); 130 interrupted (128 + SIGINT).
EXIT_CODES = {Status.CONVERGED: 0, Status.MAX_ITERATIONS: 1, Status.INFEASIBLE: 1,
              Status.SOLVER_FAILED: 1, Status.INTERRUPTED: 130}
EXIT_BAD_INPUT = 2


def exit_code(status) -> int:
    """The command line's exit code for ``status`` (a :class:`Status` or its value)."""
    return EXIT_CODES[Status(status)]
