"""What a test file needs that a machine may lack: a module it cannot run without (the whole
file is skipped, saying which Debian package has it), or one only some of its tests need."""

import importlib
import unittest

NUMPY_MISSING = "numpy missing (Debian: python3-numpy; run /usr/bin/python3)"


def module_or_skip(name, missing):
    """The module `name`; without it the importing test file is skipped with `missing`."""
    try:
        return importlib.import_module(name)
    except ImportError:
        raise unittest.SkipTest(missing)


def optional_module(name):
    """The module `name`, or None without it."""
    try:
        return importlib.import_module(name)
    except ImportError:
        return None
