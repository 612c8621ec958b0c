"""The robot cell: its typed model (arms, tools, bins, controllers), its loader, its calibration."""
