"""Command line: thin. Parse, load, run, save.

``reformation run SCENARIO... [--out DIR] [--set KEY=VALUE]... [--law SPEC] [--no-figures]``
``reformation scenarios``
``reformation topology INPUT [--format F] [--root K] [--json]``
``reformation swarm --agents N --obstacles M [--episodes B] [--duration T] [--law SPEC] [--out DIR]``
``reformation compare SUITE|SCENARIO [--laws SPECS] [--seeds N] [--jobs J | --scheduler ADDRESS] [--out DIR]``
``reformation sweep STUDY.toml --out DIR [--workers N | --scheduler ADDRESS] [--force]``
``reformation summarize DIR [--format png,pdf,svg]``
``reformation animate RUN_DIR [--format mp4|gif] [--fps N] [--speed X] [--out FILE]``
``reformation report DIR [DIR ...] [--out FILE]``
``reformation audit [--laws SPECS] [--samples N] [--closed-loop N]``

One module per command (``cli/run.py``, ``cli/swarm.py``, ``cli/compare.py``,
``cli/audit.py``, ``cli/topology.py``), each with an ``add_*_parser(subparsers)``;
:func:`build_parser` registers them, in the order of ``--help`` (a new command: one more
entry in :func:`_commands`).

Exit status and stderr:

* 0: done;
* 2: bad input (an option, a scenario, a path, an unreadable file): one line on stderr,
  ``reformation: error: ...``, naming the option, the constraint and the value received;
* 130: interrupted (SIGINT, or SIGTERM, taken the same way): ``reformation: interrupted``;
  nothing half-written is left (the output folder appears only when finished);
* 141: stdout was closed (``reformation topology g.txt | head -2``): the command stops
  quietly, as one killed by SIGPIPE (128 + 13) would.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import threading
from contextlib import contextmanager

from reformation.config.validation import InputError

__all__ = ["main", "build_parser", "Parser"]

EXIT_INPUT, EXIT_INTERRUPTED, EXIT_CLOSED_PIPE = 2, 130, 141
#: A message longer than this is cut in the middle (a 100,000-character value echoed back helps nobody).
MESSAGE_MAX = 1000


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are :class:`InputError` (one line, exit 2 in :func:`main`),
    ``argument --seeds: must be ...`` turned into ``--seeds must be ...``."""

    def error(self, message):
        m = re.fullmatch(r"argument ([^:]+?): (must .*)", message, flags=re.S)
        if m:
            option = m[1].split("/")[-1]                    # "-o/--out" -> "--out"
            raise InputError(f"{option} {m[2]}")
        raise InputError(f"{message} (see '{self.prog} --help')")

    def _print_message(self, message, file=None):
        # argparse drops a failed write; let a closed stdout reach main (exit 141)
        if message:
            (file or sys.stderr).write(message)


def _load_plugins(modules: list[str]) -> None:
    import importlib

    from reformation.config.registry import add_plugin_module

    for name in modules:
        try:
            if not name.strip():
                raise ImportError("empty name")
            importlib.import_module(name)
        except ImportError as exc:
            raise InputError(f"--plugin must name an importable module; got {name!r} ({exc})") from None
        add_plugin_module(name)                     # study workers import it too


def _commands():
    """The ``add_*_parser(subparsers)`` of every command, in the order of ``--help``."""
    from reformation.cli.audit import add_audit_parser
    from reformation.cli.compare import add_compare_parser
    from reformation.cli.report import add_report_parser
    from reformation.cli.run import add_animate_parser, add_run_parser
    from reformation.cli.swarm import add_swarm_parser
    from reformation.cli.sweep import add_studies_parser, add_summarize_parser, add_sweep_parser
    from reformation.cli.topology import add_scenarios_parser, add_topology_parser

    return (add_run_parser, add_scenarios_parser, add_topology_parser, add_swarm_parser, add_compare_parser,
            add_sweep_parser, add_studies_parser, add_summarize_parser, add_audit_parser, add_animate_parser, add_report_parser)


def build_parser() -> argparse.ArgumentParser:
    """The ``reformation`` parser: one sub-parser per entry of :func:`_commands`."""
    from reformation import __version__

    p = Parser(prog="reformation", description="Formation control with moving-obstacle avoidance and topology recovery.")
    p.add_argument("--version", action="version", version=f"reformation {__version__}",
                   help="print the version and exit")
    p.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import MODULE first (repeatable): a module that registers laws, metrics or dynamics "
                        "(docs/extending.md)")
    sub = p.add_subparsers(dest="command", required=True, metavar="command",
                           help="'reformation COMMAND --help' gives its options")
    for add in _commands():
        add(sub)
    from reformation.cli.schema import add_schema_parser
    add_schema_parser(sub)
    return p


def _interrupt(signum, frame):
    raise KeyboardInterrupt


@contextmanager
def _sigterm_as_interrupt():
    """SIGTERM raises KeyboardInterrupt (as SIGINT does) while the command runs; the previous
    handler comes back afterwards (``main`` may be called in-process)."""
    try:
        old = signal.signal(signal.SIGTERM, _interrupt)
    except ValueError:                              # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _say(message: str) -> None:
    message = " ".join(message.split("\n"))
    if len(message) > MESSAGE_MAX:
        cut = len(message) - MESSAGE_MAX + 200
        message = f"{message[:MESSAGE_MAX - 400]} [... {cut:,} characters ...] {message[-200:]}"
    try:
        print(message, file=sys.stderr)
    except (OSError, ValueError):                   # stderr closed as well: nothing to tell
        pass


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    Called as the console command (``argv`` left out), the status is final once the command
    has run: SIGINT is ignored from then on, while the interpreter exits (it joins threads
    and, at the very end, puts the default handler back, which would end the process with
    SIGINT's status instead of the command's)."""
    try:
        return _main(argv)
    finally:
        if argv is None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            _forget_caught_interrupts()


def _forget_caught_interrupts() -> None:
    """CPython records a ``KeyboardInterrupt`` that leaves an ``exec`` of a string as one
    nobody handled, even where a caller catches it later (dataclasses and namedtuples build
    their methods so, at import: a SIGTERM that lands while ``compare`` imports Dask raised
    it there), and ``python -m reformation.cli`` then ends with SIGINT's status instead of
    the command's. Every evaluation of a string starts by clearing that record, so one empty
    evaluation, once the command has its status, clears it
    (``tests/test_cli_outputs.py::test_an_interrupt_inside_an_exec_of_a_string_keeps_the_commands_status``)."""
    exec("pass")


def _main(argv: list[str] | None) -> int:
    with _sigterm_as_interrupt():
        try:
            try:
                args = build_parser().parse_args(argv)
            except SystemExit:                      # --help, --version: a closed pipe shows at the flush
                sys.stdout.flush()
                raise
            _load_plugins(args.plugin)
            code = args.func(args)
            sys.stdout.flush()                      # a closed pipe shows here, not at exit
            return code
        except InputError as exc:
            _say(f"reformation: error: {exc}")
            return EXIT_INPUT
        except BrokenPipeError:                     # stdout closed (`| head`): stop quietly
            _quiet_stdout()
            return EXIT_CLOSED_PIPE
        except (OSError, MemoryError) as exc:
            _say(f"reformation: error: {_describe(exc)}")
            return EXIT_INPUT
        except KeyboardInterrupt:
            if argv is None and threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)        # a second Ctrl-C: the same status
            _say("reformation: interrupted")
            return EXIT_INTERRUPTED


def _describe(exc: BaseException) -> str:
    if isinstance(exc, MemoryError):
        return f"not enough memory for this command ({exc or 'MemoryError'})"
    return str(exc) or type(exc).__name__


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so the flush at exit does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
