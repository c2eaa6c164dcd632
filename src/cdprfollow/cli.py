"""Command-line interface ``cdpr-follow``."""

from __future__ import annotations

import argparse
import sys

from cdprfollow import __version__


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cdpr-follow", description=__doc__)
    parser.add_argument("--version", action="version", version=f"cdpr-follow {__version__}")
    parser.parse_args(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
