"""eGRAP: graph-based adaptive planning for dual-arm robotic disassembly."""
from __future__ import annotations


def package_version() -> str:
    """The installed package's version, from its metadata (pyproject.toml's, never a copy of it)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("egrap")
    except PackageNotFoundError:
        return "unknown (not installed: pip install -e . gives it its metadata)"
