"""Every file the project writes goes through here, so that many runs at once in one
checkout never see or leave a half-written file.

A file is written under a unique temporary name in its target's folder and renamed over
the target (`os.replace`, atomic on POSIX and on Windows for one volume): a reader opens
either the old file or the new one. A file whose bytes would not change is not touched,
so an up-to-date build writes nothing. Zips are written with fixed timestamps, so the
same members give the same bytes. `build_lock` serialises builds (fcntl), so two builds
in one checkout never interleave.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
import zipfile
from pathlib import Path

ZIP_DATE = (1980, 1, 1, 0, 0, 0)     # the earliest a zip can say: no build time in the bytes


@contextlib.contextmanager
def replacing(path: str | Path):
    """Yields a unique temporary path beside `path` (same suffix, so tools that go by the
    ending, like matplotlib, still work); renames it over `path` when the block succeeds,
    removes it when the block fails."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    os.chmod(tmp, 0o644)          # mkstemp's 0600 would make every output private
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes(path: str | Path, data: bytes) -> bool:
    """Write `data` to `path` atomically, unless it already holds exactly these bytes.
    True when the file was written."""
    path = Path(path)
    if path.is_file() and path.stat().st_size == len(data) and path.read_bytes() == data:
        return False
    with replacing(path) as tmp:
        tmp.write_bytes(data)
    return True


def write_text(path: str | Path, text: str) -> bool:
    return write_bytes(path, text.encode("utf-8"))


def zip_bytes(members: dict[str, bytes]) -> bytes:
    """A deflated zip of `members` (archive name -> bytes), in the given order, with fixed
    timestamps: the same members always give the same bytes."""
    import io
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            info = zipfile.ZipInfo(name, ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, data)
    return buf.getvalue()


def normalised_zip(path: str | Path) -> bytes:
    """The members of an existing zip (e.g. one a third-party builder wrote) re-zipped
    with fixed timestamps."""
    with zipfile.ZipFile(path) as z:
        return zip_bytes({i.filename: z.read(i) for i in z.infolist() if not i.is_dir()})


@contextlib.contextmanager
def build_lock(folder: str | Path):
    """Hold an exclusive lock on `folder`/.build.lock for the block: concurrent builds in
    one checkout run one after the other. The lock goes with the process (a build that
    dies releases it)."""
    import fcntl
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".build.lock", "a+b") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def save_figure(fig, path: str | Path, dpi: int = 110) -> None:
    """A matplotlib figure to `path` (format from its ending), atomically, then closed."""
    import matplotlib.pyplot as plt
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
