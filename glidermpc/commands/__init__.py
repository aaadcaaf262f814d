"""The ``glidermpc`` subcommands, one module each.

Each public module here has ``register(subparsers)``, which adds its parser and sets ``run`` (a
function of the parsed arguments returning the exit code). Modules import their heavy
dependencies inside ``run``, so that building the parser stays cheap.
"""
import pkgutil as _pkgutil

#: Subcommand modules, in the order ``--help`` lists them (every public module of this package).
COMMANDS = tuple(sorted(m.name for m in _pkgutil.iter_modules(__path__) if not m.name.startswith("_")))
