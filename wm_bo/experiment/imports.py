"""The modules a study file or run config names in ``imports``: a researcher's own code.

A module that registers an acquisition (``register_acquisition``) must be imported before a
run names it; ``imports = ["mylab.acq"]`` does that in the ``wm-bo`` process and in every
worker that runs a study's runs. The folder of the file that names them is put on the Python
path first, so that a package beside a study file is found without installing it.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterable
from pathlib import Path

from wm_bo.errors import UserInputError


class ImportsError(UserInputError):
    """A module of ``imports`` that does not exist (bad input, exit status 2)."""


def add_to_path(folder: str | Path) -> None:
    """Put ``folder`` first on ``sys.path`` (once); spawned workers inherit the path."""
    entry = str(Path(folder).resolve())
    if entry not in sys.path:
        sys.path.insert(0, entry)


def import_modules(names: Iterable[str], where: str) -> None:
    """Import every module of ``names``.

    A module that does not exist is bad input; an error raised while a module runs is the
    module's own (a bug in it), and is raised as it is.

    Raises:
        ImportsError: naming ``where`` and the module that is not found.

    """
    for name in names:
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name is None or not (name == err.name or name.startswith(f"{err.name}.")):
                raise  # a module it imports is missing: the module's own error
            raise ImportsError(
                f"{where}: module {name!r} cannot be imported ({err}); allowed: a module on "
                "the Python path (the folder of the file that names it is on it)"
            ) from None
