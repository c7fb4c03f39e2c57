"""Errors a run raises; each message names what went wrong, where and when."""


class SimulationError(RuntimeError):
    """A run went wrong (NaN, runaway velocity, force out of range); the last state was written to disk."""

    def __init__(self, message: str, step: int, gids=(), path: str | None = None):
        super().__init__(message)
        self.step = step
        self.gids = list(gids)
        self.path = path
