"""pfseg: follow a deforming region through a sequence of images."""

from .compile_cache import configure as _configure_compile_cache

__version__ = "0.1.0"

# before anything imports numba: its cache folder is named by the kernels' sources (pfseg.compile_cache)
_configure_compile_cache()
