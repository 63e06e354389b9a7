"""The project's error types: each names what was wrong and how to fix it."""


class InputError(ValueError):
    """A parameter, scene, file or option that cannot be used as given.

    The message names the field, the value and the limit. The CLI prints it as one
    line and exits with status 2.
    """


class StabilityError(InputError):
    """A time step above the critical step of the scene."""


class MemoryLimitError(InputError):
    """A scene or run that would not fit in memory: the message names the estimate,
    the memory available and how to shrink the scene (``dshaft.memory``)."""


class SimulationError(RuntimeError):
    """A run that blew up (NaN/Inf) or could not continue.

    ``partial`` holds the result recorded before the failure, when there is one.
    """

    def __init__(self, message, partial=None):
        super().__init__(message)
        self.partial = partial
