"""Stopping a run cleanly on SIGINT/SIGTERM: the run driver (:mod:`disph.driver`) finishes the current step, writes
a checkpoint and raises :class:`RunInterrupted`, whose ``exit_status`` (128 + signal) the CLI returns."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Self

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class RunInterrupted(Exception):
    """A run stopped by SIGINT or SIGTERM after writing its checkpoint.

    ``exit_status`` is 128 + the signal number, the convention shells and batch systems read.
    """

    def __init__(self, signum: int, checkpoint: Path, hint: str = "continue with --restart"):
        self.signum = int(signum)
        self.checkpoint = Path(checkpoint)
        self.exit_status = 128 + self.signum
        name = signal.Signals(self.signum).name
        super().__init__(f"stopped by {name}; checkpoint {self.checkpoint} written, {hint}")


class StopRequest(Exception):
    """Raised from a step callback to leave the run loop once a stop signal has arrived."""


class SignalStop:
    """Context manager: SIGINT/SIGTERM set :attr:`signum` instead of ending the process; the
    previous handlers come back on exit."""

    def __init__(self):
        self.signum: int | None = None
        self._previous: dict = {}

    def _handler(self, signum, _frame) -> None:
        self.signum = signum

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def __enter__(self) -> Self:
        self._previous = {sig: signal.signal(sig, self._handler) for sig in STOP_SIGNALS}
        return self

    def __exit__(self, *exc) -> bool:
        for sig, old in self._previous.items():
            signal.signal(sig, old)
        return False
