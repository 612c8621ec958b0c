"""The parts of xarm-python-sdk the executor uses, imported in one place.

The SDK prints its version to stdout when it is first imported; that line is kept out of the
CLI's output (which tools may parse) and logged instead.
"""
from __future__ import annotations

import contextlib
import io
import logging

with contextlib.redirect_stdout(io.StringIO()) as _banner:
    from xarm.core.config.x_code import ControllerError, ControllerWarn
    from xarm.version import __version__ as SDK_VERSION
    from xarm.wrapper import XArmAPI
    from xarm.x3.code import APIState

logging.getLogger(__name__).debug("xarm-python-sdk: %s", _banner.getvalue().strip())

__all__ = ["SDK_VERSION", "APIState", "ControllerError", "ControllerWarn", "XArmAPI"]
