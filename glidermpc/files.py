"""Atomic file output: what the user asked for is written whole or not at all.

Each writer renders to a temporary file beside the target and renames it into place, so a
crash or a full disk never leaves a half-written schedule or figure. The temporary file gets
the permissions an ordinary ``open`` would give (``mkstemp`` makes it private).
"""
from __future__ import annotations

import math
import os

__all__ = ["atomic_write_text", "atomic_save_figure", "check_output_path", "check_output_dir", "same_file", "write_json", "json_safe"]


def check_output_dir(path, flag: str = "output") -> str:
    """Refuse an output folder that cannot be used (it may not exist yet if its parent does).

    Raises ``ValueError`` with one line naming ``flag`` and the path as given.
    """
    text = os.fspath(path)
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{flag} needs a folder name, got {text!r}")
    if "\0" in text:
        raise ValueError(f"{flag} {text!r}: a folder name cannot contain a NUL character")
    if os.path.exists(text):
        if not os.path.isdir(text):
            raise ValueError(f"{flag} {text!r} exists and is not a folder")
        if not os.access(text, os.W_OK | os.X_OK):
            raise ValueError(f"{flag} {text!r} is not writable")
        return text
    parent = os.path.dirname(os.path.abspath(text))
    if not os.path.isdir(parent):
        raise ValueError(f"{flag} {text!r}: the parent folder {os.path.dirname(text) or '.'!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {text!r}: the parent folder {os.path.dirname(text) or '.'!r} is not writable")
    return text


def check_output_path(path, flag: str = "output") -> str:
    """Refuse an output path that cannot be written, before any work is done.

    Raises ``ValueError`` with one line naming ``flag`` and the path as the user gave it: an
    empty path, a directory, a folder that does not exist (or is a file, or is not writable),
    an existing file that is not writable.

    Parameters
    ----------
    path : str or path-like
        The file to be written.
    flag : str
        The flag or argument that named it, for the message.

    Returns
    -------
    str
        The path.
    """
    text = os.fspath(path)
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{flag} needs a file name, got {text!r}")
    if "\0" in text:
        raise ValueError(f"{flag} {text!r}: a file name cannot contain a NUL character")
    if os.path.isdir(text) or text.endswith(os.sep):
        raise ValueError(f"{flag} {text!r} is a directory: give a file name")
    folder = os.path.dirname(os.path.abspath(text))
    if not os.path.exists(folder):
        raise ValueError(f"{flag} {text!r}: the folder {os.path.dirname(text) or '.'!r} does not exist")
    if not os.path.isdir(folder):
        raise ValueError(f"{flag} {text!r}: {os.path.dirname(text)!r} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {text!r}: the folder {os.path.dirname(text) or '.'!r} is not writable")
    if os.path.exists(text) and not os.access(text, os.W_OK):
        raise ValueError(f"{flag} {text!r} exists and is not writable")
    try:
        st = os.statvfs(folder)
        if st.f_flag & getattr(os, "ST_RDONLY", 1):
            raise ValueError(f"{flag} {text!r}: the folder is on a read-only file system")
    except (AttributeError, OSError):
        pass
    return text


def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` name one file (existing or not: compared by real path)."""
    a, b = os.fspath(a), os.fspath(b)
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _replace_atomically(path, write, suffix=""):
    """Write through a temporary file beside ``path``; an ``OSError`` names ``path``, not the temporary."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        import tempfile

        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=folder)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, path) from None
    try:
        write(fd, tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:
        _remove(tmp)
        raise OSError(exc.errno, exc.strerror or str(exc), path) from None
    except BaseException:
        _remove(tmp)
        raise


def _remove(tmp):
    try:
        if os.path.exists(tmp):
            os.unlink(tmp)
    except OSError:
        pass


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


def write_json(path, document) -> None:
    """Write ``document`` as indented JSON, atomically (:func:`atomic_write_text`).

    Parameters
    ----------
    path : str or os.PathLike
        Destination.
    document : dict
        JSON-ready values.
    """
    import json

    atomic_write_text(path, json.dumps(document, indent=1))


def json_safe(obj):
    """``obj`` with numpy scalars and arrays made plain Python and non-finite floats made None.

    Parameters
    ----------
    obj : object
        Nested dicts, lists, tuples, arrays and scalars.
    """
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj
