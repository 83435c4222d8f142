import numpy as np

from pfseg.tracking.window import Window


def test_around_grows_the_union_of_masks_and_clips_to_the_frame():
    w = Window(10, 40, 20, 60)
    masks = np.zeros((2, 30, 40), bool)
    masks[0, 5:8, 3:6] = True
    masks[1, 20:22, 30:35] = True
    got = w.around(masks, 4, (45, 100))
    assert got == Window(10 + 5 - 4, min(10 + 21 + 5, 45), 20 + 3 - 4, 20 + 34 + 5)
    assert w.around(masks, 50, (45, 100)) == Window(0, 45, 0, 100)
    assert w.around(np.zeros((1, 30, 40), bool), 3, (45, 100)) == w  # nothing to hold: unchanged


def test_take_and_paste_move_values_between_windows():
    frame = np.arange(12 * 15, dtype=float).reshape(12, 15)
    a, b = Window(2, 9, 3, 11), Window(5, 12, 0, 8)
    on_a = frame[a.slices]
    on_b = b.take(on_a, a, -1.0)
    assert on_b.shape == b.shape
    overlap = np.zeros((12, 15), bool)
    overlap[a.slices] = True
    inside_b = overlap[b.slices]
    np.testing.assert_array_equal(on_b[inside_b], frame[b.slices][inside_b])
    assert (on_b[~inside_b] == -1.0).all()
    pasted = a.paste(on_a, frame.shape, 0.0)
    np.testing.assert_array_equal(pasted[a.slices], on_a)
    assert pasted.sum() == on_a.sum()
    assert a.take(on_a, a, 0.0) is on_a


def test_grown_clips_to_the_frame():
    assert Window(5, 10, 20, 30).grown(3, (12, 100)) == Window(2, 12, 17, 33)
    assert Window(5, 10, 20, 30).grown(2.2, (50, 50)) == Window(2, 13, 17, 33)


def test_take_each_reads_a_shared_array_once():
    a, b = np.arange(20.0).reshape(4, 5), -np.arange(20.0).reshape(4, 5)
    source, window = Window(0, 4, 0, 5), Window(1, 5, 1, 6)
    out = window.take_each([a, a, b, a], [3, 0, 2, 1], source, 9.0)
    assert out[0] is out[1] is out[3] and out[2] is not out[0]
    assert np.array_equal(out[2], window.take(b, source, 9.0)) and np.array_equal(out[0], window.take(a, source, 9.0))
