"""The one user-error type: the CLI prints its message on one line and exits non-zero."""


class UserError(Exception):
    """A mistake in what the user asked for (a bad name, file, value or option combination).

    Library code raises it with a message that names the problem; ``cewrite`` prints
    ``error: <message>`` on stderr and exits with status 2, without a traceback.
    """
