"""The ``fml-drake`` command line (also ``python -m fml_drake``).

Each subcommand lives in the module that implements it; that module exposes
``add_arguments(parser)`` and ``run(args) -> int``. This file only wires them
together, so every job stays callable from Python without the command line.
Only the module of the subcommand asked for is imported, so ``fml-drake --help``
and ``fml-drake --version`` answer at once.

Every subcommand that writes files writes to ``out/<command>`` unless told otherwise; each shows its
defaults in ``--help``, reports a bad input on stderr with exit code 2 (no
traceback), and keeps Drake's informational log lines (e.g. "Meshcat listening
at http://localhost:7000", an address that dies with the command) out of the output.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from fml_drake import __version__

# subcommand -> (module, one-line help)
SUBCOMMANDS = {
    "lasa": ("fml_drake.bench.cli", "LASA handwriting benchmark: FML against its peers"),
    "loop": ("fml_drake.systems.runs.loop", "record -> plan -> check -> execute a robot arm in Drake"),
    "experiment": ("fml_drake.systems.runs.experiments", "the paper's five 3-D experiments on a robot arm"),
    "campaign": ("fml_drake.systems.campaign.command", "FML against DMP, trajectory optimisation, ProMP on random scenes"),
    "compile": ("fml_drake._warm", "compile the fast-marching kernels ahead of a first run"),
}


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Adds "(default: X)" to every option's help that does not state its default already."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" in text or action.default in (None, False, argparse.SUPPRESS) or not action.option_strings
                or isinstance(action, argparse._HelpAction)):
            return text
        value = " ".join(map(str, action.default)) if isinstance(action.default, (list, tuple)) else action.default
        return f"{text} (default: {value})"


def _chosen(argv) -> str | None:
    """The subcommand named on the command line (the first word that is one), or None."""
    for word in argv:
        if word in SUBCOMMANDS:
            return word
        if not word.startswith("-"):
            return None
    return None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser; with ``argv``, only the subcommand it names gets its options (and its module imported)."""
    parser = argparse.ArgumentParser(
        prog="fml-drake",
        description="Fast Marching Learning of robot motions, with a Drake simulation loop.",
    )
    parser.add_argument("--version", action="version", version=f"fml-drake {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    chosen = _chosen(argv) if argv is not None else None
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        sub = subparsers.add_parser(name, help=help_text, description=help_text, formatter_class=DefaultsHelpFormatter)
        sub.set_defaults(_module=module_name)
        if argv is not None and name != chosen:
            continue
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            if error.name is not None and module_name.startswith(error.name):
                sub.set_defaults(_missing=f"'{name}' is not available in this build ({error})")
                continue
            raise
        module.add_arguments(sub)
    return parser


def quiet_drake(*, load: bool = True) -> None:
    """Keep Drake's informational lines (Meshcat's address, context parallelism) out of the output.

    pydrake ties its C++ log level to the Python ``drake`` logger only once it is imported, so with
    ``load`` pydrake is imported first (when installed) and the level set after."""
    if load:
        import importlib.util  # lazy: probes whether the optional Drake layer is installed

        if importlib.util.find_spec("pydrake") is not None:
            # lazy: probes whether the optional Drake layer is installed
            import pydrake.common  # noqa: F401
    logging.getLogger("drake").setLevel(logging.WARNING)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    missing = getattr(args, "_missing", None)
    if missing:
        print(f"fml-drake: {missing}", file=sys.stderr)
        return 2
    quiet_drake(load=args._module.startswith("fml_drake.systems"))  # the Drake layer's commands
    module = importlib.import_module(args._module)
    return int(module.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
