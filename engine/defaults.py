"""What a command falls back on when it is not told: a module that imports nothing, so that a
command's options (and ``egrap --help``) are declared without loading the engine."""

DEFAULT_CELL = "paper_testbed"  # device_packs/cells/paper_testbed.yaml, the paper's testbed
