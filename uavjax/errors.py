"""The one error class of bad input: what a user can fix, said in one line."""


class UsageError(ValueError):
    """Bad input a user can fix: an unknown name, an impossible size or combination, an
    unusable path, a missing, corrupt or mismatched file (config, MJCF, checkpoint). Its
    message is one line; the scripts print it and exit with code 2 (uavjax.cli)."""
