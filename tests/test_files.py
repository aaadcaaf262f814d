"""Atomic output: whole files with ordinary permissions, and nothing left behind on failure."""
import os

import pytest

from glidermpc.files import atomic_save_figure, atomic_write_text


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


def test_text_is_written_whole_with_ordinary_permissions(tmp_path):
    p = tmp_path / "out.json"
    atomic_write_text(p, '{"a": 1}')
    assert p.read_text() == '{"a": 1}'
    assert (p.stat().st_mode & 0o777) == 0o666 & ~_umask()
    assert [f.name for f in tmp_path.iterdir()] == ["out.json"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "out.csv"
    p.write_text("old")

    class Boom:
        def __str__(self):
            raise RuntimeError("disk full")

    with pytest.raises(TypeError):
        atomic_write_text(p, Boom())
    assert p.read_text() == "old"
    assert [f.name for f in tmp_path.iterdir()] == ["out.csv"]


def test_figures_are_saved_atomically_with_ordinary_permissions(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    p = tmp_path / "fig.png"
    atomic_save_figure(fig, p)
    plt.close(fig)
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (p.stat().st_mode & 0o777) == 0o666 & ~_umask()
    assert [f.name for f in tmp_path.iterdir()] == ["fig.png"]
