"""The one exception type that the CLI turns into a one-line message instead of a traceback."""


class UserError(Exception):
    """A problem the user can fix: a bad file, flag, key or value. The message says which."""
