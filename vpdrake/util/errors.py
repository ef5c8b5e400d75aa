"""The one exception type for errors a user can cause (bad file, bad option, unreachable part)."""


class VpdrakeError(Exception):
    """A problem the user can fix; the message names the problem and the fix in one line.

    The CLI prints it as a single line and exits with status 2.
    """
