"""`smplmocap view [ASF [AMC [MODEL]]]`: play a trial in a window (default: the bundled sample).

The same as ``python -m smplmocap.viewer``; see :mod:`smplmocap.viewer` for keys and mouse.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..viewer import add_arguments as viewer_arguments

    viewer_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from ..viewer import run as viewer_run

    return viewer_run(args)
