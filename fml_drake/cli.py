"""The ``fml-drake`` command line.

Each subcommand lives in the module that implements it; that module exposes
``add_arguments(parser)`` and ``run(args) -> int``. This file only wires them
together, so every job stays callable from Python without the command line.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand -> (module, one-line help)
SUBCOMMANDS = {
    "lasa": ("fml_drake.bench.cli", "LASA handwriting benchmark: FML against its peers"),
    "loop": ("fml_drake.systems.loop", "record -> plan -> check -> execute a UR3 in Drake"),
    "experiment": ("fml_drake.systems.experiments", "the paper's five 3-D UR3 experiments"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fml-drake",
        description="Fast Marching Learning of robot motions, with a Drake simulation loop.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        sub = subparsers.add_parser(name, help=help_text, description=help_text)
        sub.set_defaults(_module=module_name)
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            if error.name is not None and module_name.startswith(error.name):
                sub.set_defaults(_missing=f"'{name}' is not available in this build ({error})")
                continue
            raise
        module.add_arguments(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    missing = getattr(args, "_missing", None)
    if missing:
        print(f"fml-drake: {missing}", file=sys.stderr)
        return 2
    module = importlib.import_module(args._module)
    return int(module.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
