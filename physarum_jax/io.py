"""Atomic output writing: a failed run never leaves a half-written file behind."""
from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path
import sys
import tempfile
import zipfile

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, as a package
    import tomli as tomllib

from .errors import REMOVE_ON_INTERRUPT, FaultError, InputError


def read_toml(path, what) -> dict:
    """Parse a TOML file; an unreadable file or bad TOML is one InputError naming it."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(path, f"cannot read {what} ({e})") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(path, f"invalid TOML ({e})") from None


def check_out(out):
    """An output folder that can be made: not empty, not a file, not under a file."""
    if not str(out).strip():
        raise InputError("--out", "must name a folder, got an empty string")
    p = Path(out)
    for q in [p, *p.parents]:
        if q.exists():
            if not q.is_dir():
                raise InputError("--out", f"{q} exists and is not a folder")
            if not os.access(q, os.W_OK):
                raise InputError("--out", f"cannot write under {q}")
            break


def make_folder(folder):
    """``mkdir -p`` of an output folder; a place that cannot hold one (a read-only or virtual
    file system, a path under a file) is one InputError, with nothing made."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError("--out", f"cannot create the folder {folder}: {e.strerror or e}") from None
    return folder


def write_atomic(path, write):
    """``write(tmp)`` into a temporary file beside ``path``, then rename it over ``path``: the
    one way every output and checkpoint of the package is written (the temporary file keeps
    ``path``'s suffix, so writers that add one, such as ``np.savez``, leave it as it is)."""
    path = Path(path)
    make_folder(path.parent)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=path.suffix)
    except OSError as e:
        raise FaultError(path, e) from None
    os.close(fd)
    REMOVE_ON_INTERRUPT.add(tmp)
    try:
        write(tmp)
        # mkstemp makes the file private (0600); give it the usual umask-governed mode.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as e:   # a full disk, a quota, an I/O error: one line, the old file kept
        Path(tmp).unlink(missing_ok=True)
        raise FaultError(path, e) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        REMOVE_ON_INTERRUPT.discard(tmp)


def read_npz(path, what) -> dict:
    """Every array of an ``.npz`` file, read whole; a missing, truncated or garbage file is one
    InputError naming ``what`` it held and the way out (``--restart``)."""
    try:
        with np.load(path) as d:
            return {k: d[k] for k in d.files}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise InputError(path, f"missing or damaged {what} ({e.__class__.__name__}); "
                         "rerun with --restart to discard the checkpoint") from None


def write_json(path, obj):
    def w(tmp):
        Path(tmp).write_text(json.dumps(obj, indent=2, default=_default) + "\n")
    write_atomic(path, w)


def save_image(path, image, **kw):
    fmt = Path(path).suffix.lstrip(".").upper().replace("JPG", "JPEG")
    write_atomic(path, lambda tmp: image.save(tmp, format=fmt, **kw))


def write_text(path, text):
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


class OutputLock:
    """An exclusive lock on an output folder (``DIR/.lock``, fcntl): a second writer into the
    same folder is refused in one line instead of racing the first."""

    def __init__(self, folder):
        self.path = Path(folder) / ".lock"

    def __enter__(self):
        make_folder(self.path.parent)
        self.f = open(self.path, "w")
        try:
            fcntl.flock(self.f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.f.close()
            raise InputError(self.path.parent, "another physarum-jax process is writing into this folder") from None
        REMOVE_ON_INTERRUPT.add(str(self.path))
        return self

    def __exit__(self, *exc):
        REMOVE_ON_INTERRUPT.discard(str(self.path))
        self.path.unlink(missing_ok=True)
        self.f.close()
