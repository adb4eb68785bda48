"""Errors that reach the user as one line (the CLI prints them without a traceback)."""


class MonoNavError(Exception):
    """Base of user-facing errors: the message is the whole story."""

    exit_code = 1


class ConfigError(MonoNavError):
    """A config file, key or value is wrong; exit status 2."""

    exit_code = 2


class PluginError(MonoNavError):
    """A plugin is missing, broken or of the wrong kind."""

    exit_code = 2


class InputError(MonoNavError):
    """Bad input data (a file, an image, a pose): names it and says what was expected."""

    exit_code = 2
