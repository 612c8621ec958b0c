"""eGRAP: graph-based adaptive planning for dual-arm robotic disassembly."""

__version__ = "0.1.0"
