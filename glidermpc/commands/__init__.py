"""The ``glidermpc`` subcommands, one module each.

Each module has ``register(subparsers)``, which adds its parser and sets ``run`` (a function of
the parsed arguments returning the exit code). Modules import their heavy dependencies inside
``run``, so that building the parser stays cheap.
"""
#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ("steady", "pullup")
