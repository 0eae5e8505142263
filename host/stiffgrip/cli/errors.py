"""The one exception a CLI handler raises for a user-facing failure: what happened, what to do."""


class CliError(Exception):
    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code
