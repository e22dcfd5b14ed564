"""Errors that are the user's to fix: the CLIs print them as one line and exit 2."""


class UserError(Exception):
    """A mistake in what the user gave us (a file, a flag, a scenario): printed as one line."""


class ParamsError(UserError, ValueError):
    """A parameter file is malformed or holds an impossible value: ``file: key: reason``."""
