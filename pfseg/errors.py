"""The one exception type that means "the user must change something"."""


class PfsegError(Exception):
    """Bad input, config or usage; the CLI prints it as one ``error:`` line, exit 2."""
