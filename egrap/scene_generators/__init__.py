"""Scenes made by program, for the benchmarks and tests: seeded random HDD scenes of the kinds a
detector produces (``random_hdd``), and one synthetic drive of any size (``synthetic_drive``)."""
