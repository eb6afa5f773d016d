"""The user-error types: the CLI prints the message on one line and exits with status 2."""


class UserError(Exception):
    """A mistake in what the user asked for (a bad name, file, value or option combination).

    Library code raises it with a message that names the problem; ``cewrite`` prints
    ``error: <message>`` on stderr and exits with status 2, without a traceback.
    """


class DivergenceError(UserError):
    """A run that a physical check stopped: the simulated time and the check's name.

    Attributes:
        t: simulated time [s] at which the check fired.
        check: the check's name (e.g. ``pen_depth``, ``joint_limits``, ``pen_force``).
    """

    def __init__(self, t: float, check: str, detail: str):
        super().__init__(f"simulation diverged at t = {t:.3f} s: {detail} (check '{check}')")
        self.t = float(t)
        self.check = check
