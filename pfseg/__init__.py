"""pfseg: follow a deforming region through a sequence of images."""

__version__ = "0.1.0"
