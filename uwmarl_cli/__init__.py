"""uwmarl: from a folder of underwater-vehicle logs to variance maps, learned policies and missions."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("uwmarl")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
