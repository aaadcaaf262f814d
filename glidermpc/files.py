"""Atomic file output: what the user asked for is written whole or not at all.

Each writer renders to a temporary file beside the target and renames it into place, so a
crash or a full disk never leaves a half-written schedule or figure. The temporary file gets
the permissions an ordinary ``open`` would give (``mkstemp`` makes it private).
"""
from __future__ import annotations

import os
import tempfile

__all__ = ["atomic_write_text", "atomic_save_figure"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _replace_atomically(path, write, suffix=""):
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=folder)
    try:
        write(fd, tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically.

    Parameters
    ----------
    path : str or path-like
        Target file.
    text : str
        Contents.
    """
    def write(fd, tmp):
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)

    _replace_atomically(path, write)


def atomic_save_figure(fig, path, dpi: int = 110) -> None:
    """Save a matplotlib figure to ``path`` atomically (the format from the extension).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or path-like
        Target file; ``.png`` when it has no extension.
    dpi : int
        Resolution.
    """
    def write(fd, tmp):
        os.close(fd)
        fig.savefig(tmp, dpi=dpi)

    _replace_atomically(path, write, suffix=os.path.splitext(os.fspath(path))[1] or ".png")
