"""Load a file of ``scripts/`` as a module (the scripts are not a package), for the tests of those scripts."""

import importlib.util
import sys
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
if str(SCRIPTS) not in sys.path:  # as when Python runs a script: its folder first, for scripts/_diagnostic_cli.py
    sys.path.insert(0, str(SCRIPTS))


def load_script(name: str):
    """``scripts/<name>.py`` as a fresh module."""
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
