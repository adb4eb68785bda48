"""Built-in CLI subcommands.

Every module in this package that defines ``add_command(subparsers)`` is a subcommand; the
CLI finds them with pkgutil, so adding a command is adding a module. Plugins add commands
through the ``mononav_add_commands`` hook instead.
"""
