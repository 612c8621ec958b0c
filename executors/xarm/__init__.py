"""The real-arm executor: UFACTORY xArm controllers through xarm-python-sdk (``executor``). Importing
the package loads none of its modules, so a command's options can name what they need from it."""
