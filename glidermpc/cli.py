"""The glidermpc command: steady glides, optimal pull-ups and their checks from the shell.

Each subcommand lives in its own module of :mod:`glidermpc.commands`. :func:`main` owns the
exit codes: it never lets a traceback out; it checks every output path before a command does
any work; and it turns Ctrl-C into exit 130 with nothing half-written.
"""
from __future__ import annotations

import argparse
import importlib
import os
import re
import sys

__all__ = ["main", "build_parser", "GliderArgumentParser", "EXIT_CODE_TABLE", "output_paths"]

#: The exit codes of every ``glidermpc`` command (docs/architecture.md#exit-codes), as ``--help`` shows them.
EXIT_CODE_TABLE = """exit codes:
  0    success
  1    infeasible, not converged, solver failed, or the closed loop failed its success test
  2    bad input (flags, files, output paths), refused before any work
  130  interrupted (Ctrl-C); nothing half-written"""

# a negative number as argparse should take it: a value, not a flag (-1e9, -.5, -inf, -nan)
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class GliderArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors, exit code 2 and negative numbers taken as values.

    ``--alpha-deg -1e9`` passes ``-1e9`` to ``--alpha-deg`` (argparse alone only takes ``-1``).
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)
        # argparse decides "looks like a negative number" with this private pattern; widen it
        # to floats in exponent form and to inf/nan (no flag of ours looks like a number)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):
        """Print one line (the error and where to get help) and exit 2."""
        message = re.sub(r"^argument (--[\w-]+)(/-\w)?: (\1 )", r"\1 ", message)   # "argument --x: --x ..."
        raise _UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")


class _UsageError(Exception):
    """A parse error, already formatted as one line."""


_PARSERS = {}


def _parser(argv):
    """The parser for ``argv``, built once a process (a parse never changes it): with the named
    subcommand alone when ``argv`` starts with one (the other nine cost a tenth of a second to
    build), else with all of them."""
    from glidermpc.commands import COMMANDS

    only = argv[0] if argv and argv[0] in COMMANDS else None
    if only not in _PARSERS:
        _PARSERS[only] = build_parser(None if only is None else (only,))
    return _PARSERS[only]


def build_parser(commands=None) -> argparse.ArgumentParser:
    """The argument parser of the ``glidermpc`` command.

    Parameters
    ----------
    commands : sequence of str, optional
        The subcommands to register (default all of them).
    """
    from glidermpc import __version__
    from glidermpc.commands import COMMANDS

    p = GliderArgumentParser(prog="glidermpc", description=__doc__.splitlines()[0], epilog=EXIT_CODE_TABLE)
    p.add_argument("--version", action="version", version=f"glidermpc {__version__}")
    p.add_argument("--quiet", "-q", action="store_true",
                   help="print only errors (the files asked for are still written)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=GliderArgumentParser)
    for name in COMMANDS if commands is None else commands:
        importlib.import_module(f"glidermpc.commands.{name}").register(sub)
    for sp in sub.choices.values():
        if not sp.epilog:
            sp.epilog = EXIT_CODE_TABLE
        if not any("--quiet" in a.option_strings for a in sp._actions):
            sp.add_argument("--quiet", "-q", action="store_true", default=argparse.SUPPRESS,
                            help="print only errors")
    return p


#: Commands that run one solve of a tenth of a second: they run on numpy, since numba's start-up
#: (about a second to import it and load its cache) would cost more than it saves.
ONE_SHOT_COMMANDS = frozenset({"pullup", "steady"})
#: Destinations of flags that name a file the command writes.
OUTPUT_DESTS = ("json", "csv", "plot", "out", "output", "nc", "og1", "png", "report")


def output_paths(parser: argparse.ArgumentParser, args, folders=False) -> dict:
    """The output files (or with ``folders`` the output folders, metavar ``DIR``) the parsed
    ``args`` ask for: ``{flag: path}``.

    An output flag is one whose destination is in :data:`OUTPUT_DESTS` or whose help begins
    with "write"; a flag of another command is covered once it follows either convention.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``glidermpc`` parser.
    args : argparse.Namespace
        Its parsed arguments.
    folders : bool
        List the output folders instead of the files.
    """
    out = {}
    for a in _actions(parser, args):
        if not a.option_strings or a.nargs == 0:
            continue
        value = getattr(args, a.dest, None)
        if not isinstance(value, (str, os.PathLike)):
            continue
        if (a.metavar == "DIR") != folders:
            continue
        if a.dest in OUTPUT_DESTS or (a.help or "").lower().startswith("write"):
            out[a.option_strings[-1]] = os.fspath(value)
    return out


def _input_paths(parser, args, outputs) -> dict:
    """Other string values of ``args`` that name an existing file: inputs, never to be overwritten."""
    found = {}
    for a in _actions(parser, args):
        if not a.option_strings and a.dest in ("command", "help"):
            continue
        flag = a.option_strings[-1] if a.option_strings else a.dest
        value = getattr(args, a.dest, None)
        values = value if isinstance(value, (list, tuple)) else [value]
        for v in values:
            if isinstance(v, (str, os.PathLike)) and flag not in outputs and a.metavar != "DIR" \
                    and os.path.isfile(v):
                found[flag] = os.fspath(v)
    return found


def _actions(parser, args):
    sub = _subparser(parser, args)
    return sub._actions if sub is not None else []


def _subparser(parser, args):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return a.choices.get(getattr(args, "command", None))
    return None


def check_outputs(parser, args) -> None:
    """Refuse (``ValueError``, one line naming the flag and path) outputs that cannot be written.

    Checked before any work: a directory given as a file, a folder that does not exist or is
    not a folder or not writable, an existing file that is not writable, two outputs on one
    file, an output on an input.
    """
    from glidermpc.files import check_output_dir, check_output_path, same_file

    for flag, path in output_paths(parser, args, folders=True).items():
        check_output_dir(path, flag)
    outputs = output_paths(parser, args)
    inputs = _input_paths(parser, args, outputs)
    for flag, path in outputs.items():
        check_output_path(path, flag)
    flags = list(outputs)
    for i, a in enumerate(flags):
        for b in flags[i + 1:]:
            if same_file(outputs[a], outputs[b]):
                raise ValueError(f"{a} and {b} name the same file {outputs[a]!r}: give each output its own path")
        for b, path in inputs.items():
            if same_file(outputs[a], path):
                raise ValueError(f"{a} {outputs[a]!r} is the input of {b}: it would be overwritten; "
                                 f"write elsewhere")


def _one_line(exc) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _one_shot(args) -> bool:
    """Whether the command is one short solve (then numba's start-up would not pay back): a
    one-shot command, unless it asks for the compiled method or its strategy runs several
    starts (--multistart; a point mass whose pump rate is bounded: 40 cc/s, tf = 90 s took
    11.1 s on numpy alone, 3.0 s compiled) or walks tf down (the rigid body, pump held, at
    30 s: 6.1 s on numpy and OSQP, 1.8 s compiled)."""
    from glidermpc.glider.start_rule import several_solves, starts_walking_down

    strategy = "multistart" if getattr(args, "multistart", False) else (getattr(args, "strategy", None) or "auto")
    rigid = getattr(args, "model", "point-mass") == "rigid-body"
    many = several_solves(strategy, not rigid, bool(getattr(args, "pump_max_ccps", None)),
                          getattr(args, "fixed_pump", False))
    tf = getattr(args, "tf", None)
    many = many or (tf is not None and starts_walking_down(
        strategy, rigid, not getattr(args, "free_pump", False), tf, bool(getattr(args, "xcm_rate_max_mmps", None))))
    return args.command in ONE_SHOT_COMMANDS and getattr(args, "solver", None) != "ipm" and not many


def _run(args) -> int:
    """The command's run, silenced by ``--quiet``."""
    if getattr(args, "quiet", False):
        with open(os.devnull, "w") as devnull:
            saved, sys.stdout = sys.stdout, devnull
            try:
                return args.run(args)
            finally:
                sys.stdout = saved
    return args.run(args)


def main(argv=None) -> int:
    """Run the ``glidermpc`` command and return its exit code (see :data:`EXIT_CODE_TABLE`).

    Never raises (but ``SystemExit`` from nothing) and never prints a traceback.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).
    """
    from glidermpc.ocp.status import EXIT_BAD_INPUT, EXIT_CODES, Status

    argv = list(sys.argv[1:] if argv is None else argv)
    name = "glidermpc"
    try:
        parser = _parser(argv)
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:            # --help, --version: argparse exits 0 after printing
            return 0 if exc.code in (None, 0) else EXIT_BAD_INPUT
        if args.command is None:
            parser.print_help()
            return 0
        name = f"glidermpc {args.command}"
        check_outputs(parser, args)
        if not _one_shot(args):
            return _run(args)
        if "numpy" not in sys.modules:
            # its QPs are small and dense: OpenBLAS's second thread only spins, and on a busy
            # machine loses its core (a solve then takes seconds); numpy reads this as it loads
            os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        from glidermpc.ocp.kernels import use_compiled

        previous = use_compiled(False)
        try:
            return _run(args)
        finally:
            use_compiled(previous)
    except _UsageError as exc:
        print(exc, file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"\n{name}: interrupted; nothing half-written", file=sys.stderr)
        return EXIT_CODES[Status.INTERRUPTED]
    except BrokenPipeError:
        # the reader (say, `| head`) closed the pipe: stop quietly, as shell tools do
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 1
    except OSError as exc:
        where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        print(f"{name}: cannot use{where}: {exc.strerror or _one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, TypeError) as exc:
        print(f"{name}: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print(f"{name}: out of memory: the problem is too large for this machine", file=sys.stderr)
        return 1
    except Exception as exc:   # a failure of the work itself, never a traceback
        print(f"{name}: failed: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
