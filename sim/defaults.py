"""What the sim falls back on when it is not told: a module that imports nothing, so that a command's
options are declared without loading the sim."""

DEFAULT_DEVICE = "seagate"  # the device model the sim builds (of the bundled HDD pack)
