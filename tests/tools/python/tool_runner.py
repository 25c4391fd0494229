"""How the tests of nemf_tools run its commands: ``command(NAME)`` is the argument list of
``/usr/bin/python3 -m nemf_tools.NAME``. Importing this module puts the folder that holds the package (the one
these tests imported it from) first on PYTHONPATH in os.environ, so every child process finds the same package
whatever its working directory."""

import os
from pathlib import Path

import nemf_tools

PYTHON = "/usr/bin/python3"
REPO = Path(__file__).resolve().parents[3]
PACKAGE_ROOT = str(Path(nemf_tools.__file__).resolve().parents[1])

os.environ["PYTHONPATH"] = os.pathsep.join(
    [PACKAGE_ROOT] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and p != PACKAGE_ROOT])


def command(name):
    """The argument list that runs the command module nemf_tools.NAME."""
    return [PYTHON, "-m", "nemf_tools." + name]
