"""The one exception type for bad user input."""


class InputError(Exception):
    """Bad input from the user: a map file, a start, an option value.

    The message is one line that says what is wrong and where
    (``path:line:col: ...`` for files), so the CLI can print it as it is and
    exit with code 2.
    """
