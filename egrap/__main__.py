"""``egrap`` (the console script) and ``python -m egrap``: exit with the code of egrap.cli.main.

The CLI module is imported inside the guard, so Ctrl-C while the program is still loading
exits 130 like Ctrl-C at any later moment, without a traceback.
"""
import sys


def run() -> None:
    try:
        from egrap.cli import main
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        sys.exit(130)  # EXIT_INTERRUPTED of egrap.cli, which could not be loaded
    sys.exit(main())


if __name__ == "__main__":
    run()
