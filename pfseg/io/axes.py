"""The volume axes an input is sliced along: a leaf with no reader behind it, so the CLI's choices stay light."""

# image axes (x, y, z) -> the axis of SimpleITK's (z, y, x) array
AXES = {"z": 0, "y": 1, "x": 2}
