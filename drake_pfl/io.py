"""Files are written whole: to a temporary file beside the target, then renamed. Folders are
put in place whole too (`replace_dir`), and JSON never holds NaN (`json_safe`)."""

import contextlib
import ctypes
import errno
import json
import math
import os
import secrets
import shutil
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def atomic_path(path, suffix=None):
    """Yields a temporary path in the target's folder; renames it onto `path` on
    success and removes it on failure."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Created exclusively with the permissions of an ordinary new file (the umask applies).
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}{suffix or path.suffix}"
        try:
            os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def json_safe(data):
    """`data` with every non-finite float (NaN, inf) as None ("not available") and numpy
    scalars and arrays as Python numbers and lists, so that strict JSON can hold it."""
    if isinstance(data, dict):
        return {str(k): json_safe(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [json_safe(v) for v in data]
    if isinstance(data, np.ndarray):
        return json_safe(data.tolist())
    if isinstance(data, np.generic):
        return json_safe(data.item())
    if isinstance(data, float) and not math.isfinite(data):
        return None
    return data


def write_text(path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json(path, data) -> None:
    """`data` as strict JSON (NaN and inf written as null, see `json_safe`)."""
    write_text(path, json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")


def save_npz(path, **arrays) -> None:
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, **arrays)


FIGURE_DPI = 150  # every figure file's resolution


def save_figure(fig, path) -> None:
    """`fig` at `path` (its format from the suffix), FIGURE_DPI. A PNG of a figure with a layout
    engine (the constrained layout) is laid out once first (`lay_out`), and the figure keeps that
    layout for every file saved after it (a PDF beside the PNG then has the PNG's layout)."""
    if Path(path).suffix == ".png":
        lay_out(fig, FIGURE_DPI)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lstrip("."), dpi=FIGURE_DPI)


def lay_out(fig, dpi: float) -> None:
    """Runs `fig`'s layout engine once, with the Agg renderer (a PNG's) at `dpi`, and removes the
    engine, so that the positions stay as laid out: `savefig` would otherwise draw the whole
    figure unrendered before each file, to lay it out (or, with the layout already fixed, to no
    purpose), then draw it again. Left as it is: a figure without an engine, and one shown in a
    window (a pyplot figure: its canvas and size are the window's). A figure without axes only
    loses its engine (there is nothing to lay out); like `Figure.draw`, a ValueError of the engine
    leaves the layout as it was."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    engine = fig.get_layout_engine()
    if engine is None or getattr(fig.canvas, "manager", None) is not None:
        return
    if fig.axes:
        canvas, dpi_kept = fig.canvas, fig.dpi
        FigureCanvasAgg(fig)  # the PNG's renderer (text extents in its pixels), for the layout only
        fig.dpi = dpi
        try:
            engine.execute(fig)
        except ValueError:
            pass
        finally:
            fig.dpi = dpi_kept
            fig.set_canvas(canvas)
    # None, not "none": savefig draws a figure with any engine (even the placeholder that
    # "none" leaves) once unrendered first. The rc settings would choose an engine for None.
    with matplotlib.rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)


def current_umask() -> int:
    """The process's umask: from /proc where Linux has it (leaves it alone), else by setting
    it and setting it back."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def fsync_tree(folder) -> None:
    """Flushes every file directly in `folder`, and the folder itself, to the disk."""
    folder = Path(folder)
    for entry in folder.iterdir():
        if entry.is_file() and not entry.is_symlink():
            fd = os.open(entry, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    fsync_dir(folder)


def fsync_dir(folder) -> None:
    """Flushes a folder's entries (renames into it) to the disk, where the system allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems refuse fsync on a folder
        pass
    finally:
        os.close(fd)


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _renameat2():
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        function = libc.renameat2
    except (OSError, AttributeError):
        return None
    function.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    function.restype = ctypes.c_int
    return function


_RENAMEAT2 = _renameat2() if os.name == "posix" else None


def exchange_paths(a, b) -> bool:
    """Swaps the two existing paths `a` and `b` in one atomic step (Linux renameat2 with
    RENAME_EXCHANGE). Returns False where the system or the file system cannot; raises
    OSError for any other failure."""
    if _RENAMEAT2 is None:
        return False
    if _RENAMEAT2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), os.fspath(b))


def replace_dir(src, dst, *, aside) -> None:
    """Puts the folder `src` at `dst` as a whole; `src` and `dst` are on one file system.

    An absent `dst` (or an empty folder) is simply renamed onto. An existing `dst` is
    swapped with `src` in one step where the system can (so `dst` is always one complete
    folder), or else first renamed to `aside` (then `dst` is briefly absent, never a mix);
    the old folder is then removed. With several writers of one `dst`, the last to rename
    wins whole.
    """
    src, dst, aside = os.fspath(src), os.fspath(dst), os.fspath(aside)
    moved_aside = False
    for _ in range(1000):
        try:
            os.rename(src, dst)
            break
        except OSError as e:
            if e.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                raise
        if os.path.isdir(dst) and not os.path.islink(dst) and exchange_paths(src, dst):
            shutil.rmtree(src, ignore_errors=True)  # src now holds the old folder
            break
        try:
            os.rename(dst, aside)
            moved_aside = True
        except FileNotFoundError:
            continue  # another writer moved it: try again
        except OSError as e:
            if e.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                raise
            # `aside` holds an earlier old folder of ours: clear it and try again
            shutil.rmtree(aside, ignore_errors=True)
    else:
        raise OSError(errno.EBUSY, "another writer keeps replacing the folder", dst)
    if moved_aside:
        shutil.rmtree(aside, ignore_errors=True)
