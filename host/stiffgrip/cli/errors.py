"""The one exception a CLI handler raises for a user-facing failure: what happened, what to do."""


class CliError(Exception):
    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


# A command that did its work on a damaged input (a log cut short): its files hold what the
# input held, and the status says it was not all.
EXIT_DAMAGED_LOG = 1

# A procedure that ran and refused its result (a calibration whose readings or fit failed its
# checks): nothing was changed, and the report says why.
EXIT_REFUSED = 3

# An emulator that ended without being asked to (its device stopped, or it failed).
EXIT_STOPPED_BY_ITSELF = 1
