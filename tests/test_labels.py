"""Label names and colours: the files ITK-SNAP and 3D Slicer read, and what --labels accepts."""

import numpy as np
import pytest

from pfseg.errors import PfsegError
from pfseg.labels import (
    ITKSNAP_COLOURS,
    MAX_LABELS,
    Label,
    label_dtype,
    label_set,
    label_values,
    read_label_names,
    write_itksnap_labels,
    write_slicer_colours,
)


def test_default_names_and_colours_follow_the_sorted_values():
    labels = label_set([7, 2])
    assert [(lab.value, lab.name) for lab in labels] == [(2, "label_2"), (7, "label_7")]
    assert [lab.colour for lab in labels] == list(ITKSNAP_COLOURS[:2])
    many = label_set(range(1, 20))
    assert len({lab.colour for lab in many}) == 19  # ITK-SNAP's, then tab20's


def test_itksnap_file_round_trips_names_and_colours(tmp_path):
    labels = [Label(1, "left ventricle", (255, 0, 0)), Label(300, 'odd "name"', (1, 2, 3))]
    write_itksnap_labels(tmp_path / "labels.txt", labels)
    text = (tmp_path / "labels.txt").read_text(encoding="utf-8")
    assert text.startswith("################################################\n# ITK-SnAP Label Description File")
    assert '"Clear Label"' in text
    assert read_label_names(tmp_path / "labels.txt") == {
        1: ("left ventricle", (255, 0, 0)),
        300: ("odd 'name'", (1, 2, 3)),
    }


def test_slicer_colour_table_round_trips(tmp_path):
    write_slicer_colours(tmp_path / "labels.ctbl", [Label(2, "caudate l", (0, 255, 0))])
    lines = (tmp_path / "labels.ctbl").read_text(encoding="utf-8").splitlines()
    assert lines[2:] == ["0 Background 0 0 0 0", "2 caudate_l 0 255 0 255"]
    assert read_label_names(tmp_path / "labels.ctbl") == {2: ("caudate_l", (0, 255, 0))}


def test_plain_value_name_lines(tmp_path):
    (tmp_path / "n.txt").write_text("# names\n1 putamen left\n2 'caudate'\n\n0 background\n", encoding="utf-8")
    assert read_label_names(tmp_path / "n.txt") == {1: ("putamen left", None), 2: ("caudate", None)}


@pytest.mark.parametrize("line", ["putamen 1", "1", "70000 big", "1 a 300 0 0 255"])
def test_bad_label_lines_name_the_line(tmp_path, line):
    (tmp_path / "n.txt").write_text(f"1 ok\n{line}\n", encoding="utf-8")
    with pytest.raises(PfsegError, match="line 2"):
        read_label_names(tmp_path / "n.txt")


def test_missing_labels_file_is_an_error(tmp_path):
    with pytest.raises(PfsegError, match="cannot read"):
        read_label_names(tmp_path / "none.txt")


def test_label_values_refuse_grey_levels_and_too_many_values():
    assert list(label_values(np.array([[0, 3], [3, 1]]), "x")) == [1, 3]
    with pytest.raises(PfsegError, match="init.labels: union"):
        label_values(np.array([0.0, 0.5, 1.0]), "x")
    with pytest.raises(PfsegError, match="init.labels: union"):
        label_values(np.arange(MAX_LABELS + 2), "x")


def test_label_dtype_and_folder_names():
    assert label_dtype([1, 255]) == np.uint8 and label_dtype([256]) == np.uint16
    assert Label(3, "left / right?", (0, 0, 0)).folder == "labels/3_left_right"
    assert Label(4, "***", (0, 0, 0)).folder == "labels/4_label"


def test_names_with_apostrophes_hashes_and_a_byte_order_mark(tmp_path):
    (tmp_path / "n.txt").write_text("\ufeff1 Ammon's horn\n2 area #4\n", encoding="utf-8")
    assert read_label_names(tmp_path / "n.txt") == {1: ("Ammon's horn", None), 2: ("area #4", None)}
    labels = [Label(1, "Ammon's horn", (1, 2, 3)), Label(2, 'area #4 "x"', (4, 5, 6))]
    write_itksnap_labels(tmp_path / "l.txt", labels)
    assert read_label_names(tmp_path / "l.txt") == {1: ("Ammon's horn", (1, 2, 3)), 2: ("area #4 'x'", (4, 5, 6))}
    write_slicer_colours(tmp_path / "l.ctbl", labels)
    assert read_label_names(tmp_path / "l.ctbl") == {1: ("Ammon_s_horn", (1, 2, 3)), 2: ("area_#4_x_", (4, 5, 6))}


def test_a_value_named_twice_is_refused(tmp_path):
    """The later line would silently win; which name a structure gets is not left to the order of lines."""
    (tmp_path / "names.txt").write_text("1 left\n# a comment\n1 right\n", encoding="utf-8")
    with pytest.raises(PfsegError, match=r"value 1 is named on lines 1 and 3; give each label value one line"):
        read_label_names(tmp_path / "names.txt")
