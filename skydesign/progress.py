"""How far a long step is: at most one message every `EVERY_S` seconds.

Long steps (a check built in pieces, the design's rounds, the stages of `prepare`) say how far they
are through a callback or the ``skydesign`` logger, which the command line prints on stderr unless
``--quiet``. `Every` keeps them to one message every `EVERY_S` seconds, the first that long after
the step began, so that a step of a second says nothing.
"""

from __future__ import annotations

import time

#: Seconds between two messages of one long step, and before its first.
EVERY_S = 2.0


class Every:
    """A clock for one step's messages: `due` once `EVERY_S` seconds have passed since it was made or
    was last due."""

    def __init__(self) -> None:
        self.said_s = time.monotonic()

    def due(self) -> bool:
        """Whether a message is due now (the wait for the next one starts when it is)."""
        now = time.monotonic()
        if now - self.said_s < EVERY_S:
            return False
        self.said_s = now
        return True
