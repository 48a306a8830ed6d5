"""``python -m gelbots``: the ``gelbots`` command line."""

from gelbots.cli import main

if __name__ == "__main__":
    main()
