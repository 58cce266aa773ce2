"""The command line: argparse only; every command calls the library and prints."""

from reformation.cli.main import main

__all__ = ["main"]
