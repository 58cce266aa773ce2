"""``reformation schema [TABLE]``: the scenario reference, generated from the schema.

Every key of ``TABLE`` (every table without one) with its type, default, unit, constraint
and the paper's equation; ``avoidance.NAME`` for the parameters of one law; ``--markdown``
for the whole reference as ``docs/scenario.md`` holds it. An unknown table is an input error
(one line, exit status 2) naming the nearest table.
"""

from __future__ import annotations

import argparse

__all__ = ["add_schema_parser"]


def _cmd_schema(args) -> int:
    from reformation.config.schema import schema_markdown, schema_text
    from reformation.config.validation import InputError

    if args.markdown:
        if args.table is not None:
            raise InputError(f"--markdown prints every table; got TABLE {args.table!r} too")
        print(schema_markdown(), end="")
        return 0
    print(schema_text(args.table), end="")
    return 0


def add_schema_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``schema`` command to the ``reformation`` parser's subcommands."""
    from reformation.config.schema import TABLES

    p = subparsers.add_parser("schema", help="every key of a scenario file: type, default, unit, constraint, "
                                             "equation (the reference in docs/scenario.md)")
    p.add_argument("table", nargs="?", metavar="TABLE",
                   help=f"one table: {', '.join(TABLES)}, or avoidance.LAW for one law (default: every table)")
    p.add_argument("--markdown", action="store_true", help="print the whole reference as Markdown "
                                                          "(docs/scenario.md)")
    p.set_defaults(func=_cmd_schema)
    return p
