"""Several objects in one run: their label values, names and colours, and the files viewers read them from.

A label image or volume given to ``--init`` holds one object per non-zero
value.  Each object gets a name (from ``--labels FILE`` or ``label_<value>``)
and a colour (from the file, or ITK-SNAP's default colours for the first
labels); an output writes them as ITK-SNAP's label description file
(``labels.txt``) and as a 3D Slicer colour table (``labels.ctbl``).
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import PfsegError

# ITK-SNAP's colours of its first labels; later labels take matplotlib's tab20
ITKSNAP_COLOURS = (
    (255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0), (0, 255, 255), (255, 0, 255),
    (255, 239, 213), (0, 0, 205), (205, 133, 63), (210, 180, 140), (102, 205, 170), (0, 0, 128),
)  # fmt: skip
# the largest label value a label volume or PNG can hold (uint16)
MAX_LABEL_VALUE = 65535
# more objects than this in one --init is almost surely a grey-level image given as a mask
MAX_LABELS = 64
ITKSNAP_HEADER = """################################################
# ITK-SnAP Label Description File
# File format:
# IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL
# Fields:
#    IDX:   Zero-based index
#    -R-:   Red color component (0..255)
#    -G-:   Green color component (0..255)
#    -B-:   Blue color component (0..255)
#    -A-:   Label transparency (0.00 .. 1.00)
#    VIS:   Label visibility (0 or 1)
#    IDX:   Label mesh visibility (0 or 1)
#  LABEL:   Label description
################################################
"""


@dataclass(frozen=True)
class Label:
    """One object: its value in label images, its name and its colour (0-255 RGB)."""

    value: int
    name: str
    colour: tuple

    @property
    def folder(self) -> str:
        """The object's sub-folder of a labelled output: ``labels/<value>_<name>`` with a file-safe name."""
        safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", self.name).strip("_") or "label"
        return f"labels/{self.value}_{safe}"

    @property
    def rgb(self) -> tuple:
        """The colour as matplotlib reads it (0-1 floats)."""
        return tuple(c / 255.0 for c in self.colour)

    def as_dict(self) -> dict:
        return {"value": self.value, "name": self.name, "colour": list(self.colour), "folder": self.folder}


# a track output holds one object at its root ("."), several each in its Label.folder
ROOT_FOLDER = "."


def default_colour(index: int) -> tuple:
    """The colour of the ``index``-th object (0-based): ITK-SNAP's, then tab20's."""
    if index < len(ITKSNAP_COLOURS):
        return ITKSNAP_COLOURS[index]
    import matplotlib

    r, g, b, _ = matplotlib.colormaps["tab20"](index % 20)
    return (int(round(255 * r)), int(round(255 * g)), int(round(255 * b)))


# the one object of a run whose --init outlines one region: its masks hold 0 and 255
ONE_OBJECT = Label(255, "object", ITKSNAP_COLOURS[0])


def label_set(values, names: dict | None = None) -> list[Label]:
    """Labels of ``values`` (sorted), named and coloured from ``names`` ({value: (name, colour or None)})."""
    names = names or {}
    out = []
    for i, v in enumerate(sorted(int(v) for v in values)):
        name, colour = names.get(v, (f"label_{v}", None))
        out.append(Label(v, name, tuple(colour) if colour is not None else default_colour(i)))
    return out


def read_label_names(path) -> dict:
    """``{value: (name, colour or None)}`` from an ITK-SNAP label file, a Slicer colour table or ``VALUE NAME`` lines.

    ITK-SNAP: ``IDX R G B A VIS MSH "NAME"``; Slicer: ``VALUE NAME R G B A``;
    plain: ``VALUE NAME`` (the name may be quoted, or the rest of the line).
    A line starting with ``#`` is a comment; value 0 (the background) is skipped.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark (Windows editors) is not part of line 1
    except (OSError, UnicodeDecodeError) as exc:
        raise PfsegError(f"--labels {str(path)!r}: cannot read it ({exc})") from None
    out: dict = {}
    lines: dict[int, int] = {}  # value -> the line that named it
    for number, line in enumerate(text.splitlines(), 1):
        line = "" if line.lstrip().startswith("#") else line.strip()  # a name may hold '#'
        if not line:
            continue
        value, name, colour = _label_line(line, f"--labels {str(path)!r}, line {number}")
        if value in lines:  # the later name would silently win
            raise PfsegError(
                f"--labels {str(path)!r}: value {value} is named on lines {lines[value]} and {number}; "
                "give each label value one line"
            )
        lines[value] = number
        if value:
            out[value] = (name, colour)
    return out


def _label_line(line: str, where: str):
    try:
        parts = shlex.split(line)
    except ValueError:  # an apostrophe in a plain name (Ammon's horn)
        parts = line.split(None, 1)
    if len(parts) < 2 or not parts[0].isdigit() or int(parts[0]) > MAX_LABEL_VALUE:
        raise PfsegError(f"{where}: expected VALUE NAME (a label value 0-{MAX_LABEL_VALUE} and a name), got {line!r}")
    value = int(parts[0])
    numbers = [p for p in parts[1:] if re.fullmatch(r"[0-9.]+", p)]
    if '"' in line and len(parts) >= 8:  # ITK-SNAP: IDX R G B A VIS MSH "NAME"
        return value, parts[7], _colour(parts[1:4], where)
    if len(parts) == 6 and len(numbers) >= 4:  # Slicer: VALUE NAME R G B A
        return value, parts[1], _colour(parts[2:5], where)
    return value, " ".join(parts[1:]), None


def _colour(texts, where):
    try:
        rgb = tuple(int(round(float(t))) for t in texts)
    except ValueError:
        raise PfsegError(f"{where}: colour {' '.join(texts)!r} is not three numbers 0-255") from None
    if not all(0 <= c <= 255 for c in rgb):
        raise PfsegError(f"{where}: colour {rgb} is outside 0-255")
    return rgb


def write_itksnap_labels(path: Path, labels) -> None:
    """ITK-SNAP's label description file (Segmentation > Import Label Descriptions)."""
    lines = [ITKSNAP_HEADER.rstrip("\n"), f'{0:5d} {0:5d} {0:4d} {0:4d} {0:8d} {0:2d} {0:2d}    "Clear Label"']
    for lab in labels:
        r, g, b = lab.colour
        name = lab.name.replace('"', "'")
        lines.append(f'{lab.value:5d} {r:5d} {g:4d} {b:4d} {1:8d} {1:2d} {1:2d}    "{name}"')
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_slicer_colours(path: Path, labels) -> None:
    """A 3D Slicer colour table (``.ctbl``: ``VALUE NAME R G B A``; Slicer names hold no spaces)."""
    lines = ["# Color table file written by pfseg", f"# {len(labels) + 1} values", "0 Background 0 0 0 0"]
    for lab in labels:
        r, g, b = lab.colour
        name = re.sub(r"[\s'\"]+", "_", lab.name)
        lines.append(f"{lab.value} {name} {r} {g} {b} 255")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def label_values(arr, where: str) -> np.ndarray:
    """The non-zero values of a label image or volume, as integers; a PfsegError for a grey-level image."""
    values = np.unique(arr[arr != 0])
    if not np.all(values == np.round(values)) or (values < 0).any() or (values > MAX_LABEL_VALUE).any():
        raise PfsegError(
            f"{where}: label values must be whole numbers 1-{MAX_LABEL_VALUE}, got {values.min():g}..{values.max():g}; "
            "set init.labels: union to take every non-zero pixel as one object"
        )
    if len(values) > MAX_LABELS:
        raise PfsegError(
            f"{where}: {len(values)} different non-zero values (at most {MAX_LABELS} objects); a grey-level "
            "or anti-aliased mask? set init.labels: union to take every non-zero pixel as one object"
        )
    return values.astype(np.int64)


def label_dtype(values):
    """uint8 when every value fits, else uint16 (what a label PNG or volume is written as)."""
    return np.uint8 if max(values, default=0) <= 255 else np.uint16
