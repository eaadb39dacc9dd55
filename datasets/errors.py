"""The one exception type for user mistakes: the CLI prints its message on one line and exits non-zero."""


class InputError(Exception):
    """Bad input a user can fix (a missing file, a wrong topic, a corrupt bag). The message names the culprit."""
