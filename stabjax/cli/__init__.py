"""The ``stabjax`` command line: a thin layer over the library.

Each command lives in its own module exposing a ``click`` command named ``command``;
library errors (``ValueError``, ``stabjax.sweep.SpecError``, …) become usage errors
with exit status 2 (see ``_errors.py``), never tracebacks. The command line computes as
documented (``stabjax.config.configure_defaults``: float64, one CPU device per core).
"""

import importlib
import warnings

import click

from .._version import __version__
from ..config import configure_defaults
from ._errors import show_warning_line

#: command name -> module of this package defining ``command``
COMMANDS = {
    "simulate": "simulate",
    "sweep": "sweep",
    "audit": "audit",
    "plot": "plot",
}


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="stabjax")
def main():
    """Batch simulation and gain sweeps of small-time stabilizing feedback laws."""
    configure_defaults()  # float64 and one CPU device per core, before any command builds an array
    warnings.showwarning = show_warning_line


def _register():
    for name, module_name in COMMANDS.items():
        qualified = f"{__name__}.{module_name}"
        try:
            module = importlib.import_module(qualified)
        except ModuleNotFoundError as error:
            if error.name == qualified:
                continue
            raise
        main.add_command(module.command, name)


_register()
