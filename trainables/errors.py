"""The one error type users see: its message is one line naming the problem and the fix."""


class UserError(ValueError):
    """Bad input (a config value, a grid file, a dataset folder). The CLI prints it and exits 2."""


class DataError(UserError):
    """A dataset folder, manifest or image that cannot be used; the message names the fix."""
