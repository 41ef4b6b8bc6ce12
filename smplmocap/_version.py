"""The package's version, in a module of its own: a leaf every module may import (the package
top imports the notebook display, so no module imports the top)."""

__version__ = "0.1.0"
