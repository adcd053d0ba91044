"""What one run writes, as a unit: summary.json, trajectory.npz, its figures, with an estimator
estimate.npz and estimation_error.png, with a Meshcat its replayable recording, and last
manifest.json (the outcome and every file's size and SHA-256).

A run's folder is written whole: everything goes into a hidden folder beside it,
`.NAME.partial-PID-XXXXXXXX`, which is then put in place in one rename (an earlier run there is
replaced as a whole, see `drake_pfl.io.replace_dir`). A reader sees the earlier complete run or
the new complete one, never a mix; a crash (a kill, a full disk) leaves at most the hidden
partial folder, which the next run into the same place removes once its writer is gone.
`prepare_output_dir` checks before a simulation that the folder can be written.
"""

import contextlib
import hashlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

from drake_pfl.checks import ConfigError
from drake_pfl.io import current_umask, fsync_dir, fsync_tree, replace_dir, save_npz, write_json, write_text
from drake_pfl.studies.plotting import plot_estimation_error, plot_joint_angles, plot_thrusts, plot_wrench

MANIFEST = "manifest.json"
MANIFEST_KIND = "drake-pfl run"
# The figures a run may draw, each also as .pdf (`write_run` draws them by these names).
RUN_FIGURES = {
    "joint_angles.png": plot_joint_angles,
    "wrench.png": plot_wrench,
    "thrusts.png": plot_thrusts,  # with thrusters
    "estimation_error.png": plot_estimation_error,  # with an estimator
}
# Every file a run folder may hold (an earlier run's folder is recognized by these names).
RUN_FILES = (
    "summary.json",
    "trajectory.npz",
    *(name for figure in RUN_FIGURES for name in (figure, str(Path(figure).with_suffix(".pdf")))),
    "estimate.npz",
    "meshcat.html",
    MANIFEST,
)
# drake_pfl.io's temporary file names (.NAME.XXXXXXXX.EXT), left by a crash of an older version.
_IO_TEMP = re.compile(r"^\.(?P<name>[^/]+)\.[0-9a-f]{8}\.[A-Za-z0-9]+$")


def _leftover(name: str) -> re.Pattern:
    """The hidden folders a writer of run folder `name` leaves while it works (or if killed)."""
    return re.compile(rf"^\.{re.escape(name)}\.(partial|old)-(?P<pid>\d+)-[0-9a-z_]+$")


def _foreign_entry(folder: Path) -> str | None:
    """The first entry that makes `folder` not an earlier run's folder (None: it is one, or
    empty). A run folder holds only run files (and an older version's temporary files), among
    them summary.json or manifest.json."""
    entries = sorted(os.listdir(folder))
    if not entries:
        return None
    for entry in entries:
        match = _IO_TEMP.match(entry)
        known = entry in RUN_FILES or (match is not None and match["name"] in RUN_FILES)
        if not known or not (folder / entry).is_file() or (folder / entry).is_symlink():
            return entry
    if "summary.json" not in entries and MANIFEST not in entries:
        return entries[0]
    return None


def prepare_output_dir(out, *, what: str = "output folder", replace: bool = True) -> Path:
    """Checks, before any simulation, that `out` can be written, and returns it (absolute).

    With `replace` (a run's folder, written by `write_run`), `out` must be absent, empty or an
    earlier run's folder, and its parent a writable folder (created if missing). Without it
    (a folder that files are written into: KPIs, reports, campaigns), `out` must be a writable
    folder or creatable. Raises ConfigError with one line naming `what` otherwise.
    """
    out = Path(os.path.abspath(os.fspath(out)))
    if out.is_symlink():
        out = out.resolve()
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{what} {out}: is a file, not a folder")
    if replace and out.is_dir():
        if os.path.ismount(out):
            raise ConfigError(f"{what} {out}: is a mount point, which cannot be replaced; give a folder inside it")
        try:
            foreign = _foreign_entry(out)
        except OSError as e:
            raise ConfigError(f"{what} {out}: cannot be read ({e.strerror})") from None
        if foreign is not None:
            raise ConfigError(
                f"{what} {out}: holds {foreign!r}, so it is not an earlier run's folder, which a run "
                "replaces as a whole; give a new or empty folder"
            )
    folder = out.parent if replace else out
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ConfigError(f"{what} {out}: {_first_file(folder)} is a file, not a folder") from None
    except OSError as e:
        raise ConfigError(f"{what} {out}: cannot create {folder} ({e.strerror})") from None
    try:  # the one reliable test of writability (root ignores permission bits, not read-only mounts)
        os.rmdir(tempfile.mkdtemp(prefix=f".{out.name}.probe-", dir=folder))
    except OSError as e:
        raise ConfigError(f"{what} {out}: cannot write in {folder} ({e.strerror})") from None
    return out


def _first_file(path: Path) -> Path:
    """The first existing non-folder on the way down to `path`."""
    for p in reversed((path, *path.parents)):
        if p.exists() and not p.is_dir():
            return p
    return path


def remove_leftovers(out) -> list[Path]:
    """Removes the partial and set-aside folders that killed writers of `out` left beside it
    (a live writer's are kept); returns what was removed."""
    out = Path(out)
    pattern, removed = _leftover(out.name), []
    with contextlib.suppress(OSError):
        for entry in os.listdir(out.parent):
            match = pattern.match(entry)
            if match and not _alive(int(match["pid"])):
                shutil.rmtree(out.parent / entry, ignore_errors=True)
                removed.append(out.parent / entry)
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return False  # this process writes one folder at a time: an earlier try of ours
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_run(result, out, *, meshcat=None) -> dict:
    """The run's files into the folder `out`, put in place as a whole (see the module's
    docstring); returns its summary. Raises ConfigError if `out` cannot be a run folder (see
    `prepare_output_dir`) and OSError (a full disk) with nothing of this run left in place.

    A figure that cannot be drawn for a run that stopped early (one sample, non-finite data)
    is left out and named with its reason in the manifest's `not_drawn`; for a completed run
    that is an error."""
    out = prepare_output_dir(out)
    remove_leftovers(out)
    summary = result.summary()
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-{os.getpid()}-", dir=out.parent))
    try:
        os.chmod(tmp, 0o777 & ~current_umask())
        write_json(tmp / "summary.json", summary)
        arrays = dict(t=result.t, q=result.q, v=result.v, u=result.u, x_ref=result.x_ref)
        if result.thrusters is not None:  # per thruster [N], and the wrench they made (frame C)
            arrays.update(
                thrust=result.thrusters.thrust,
                thrust_command=result.thrusters.thrust_command,
                u_realized=result.thrusters.u_realized,
            )
        save_npz(tmp / "trajectory.npz", **arrays)
        not_drawn = {}
        figures = ["joint_angles.png", "wrench.png"]
        if result.thrusters is not None:
            figures.append("thrusts.png")
        if result.estimation is not None:
            figures.append("estimation_error.png")
            e = result.estimation
            save_npz(tmp / "estimate.npz", t=result.t, x_hat=e.x_hat, P_t=e.P_t, P=e.P)
        for name in figures:
            try:
                RUN_FIGURES[name](result, tmp / name)
            except (ValueError, FloatingPointError, OverflowError) as error:
                if result.completed:
                    raise
                for path in (tmp / name, (tmp / name).with_suffix(".pdf")):
                    path.unlink(missing_ok=True)
                not_drawn[name] = f"{type(error).__name__}: {' '.join(str(error).split())}"
        if meshcat is not None:
            write_text(tmp / "meshcat.html", meshcat.StaticHtml())
        files = {p.name: {"bytes": p.stat().st_size, "sha256": _sha256(p)} for p in sorted(tmp.iterdir())}
        manifest = {
            "kind": MANIFEST_KIND,
            "outcome": result.outcome,
            "reason": result.reason,
            "scenario_model": summary["scenario_model"],
            "controller": summary["controller"],
            "sim_time_s": summary["sim_time_s"],
            "samples": len(result.t),
            "files": files,
            **({"not_drawn": not_drawn} if not_drawn else {}),
        }
        write_json(tmp / MANIFEST, manifest)  # last: its presence says the folder is whole
        fsync_tree(tmp)
        aside = out.parent / f".{out.name}.old-{os.getpid()}-{os.urandom(4).hex()}"
        replace_dir(tmp, out, aside=aside)
    except OSError as e:  # a full disk, a failing device: one line, and `out` as it was
        shutil.rmtree(tmp, ignore_errors=True)
        why = f"{e.strerror or e}: the run was not saved and this folder is unchanged"
        raise OSError(e.errno, why, os.fspath(out)) from e
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    fsync_dir(out.parent)
    return summary


def check_run(out) -> dict:
    """The manifest of the run folder `out`, after checking that the folder holds exactly the
    files it lists, with their sizes and SHA-256 (one run, whole). Raises ConfigError."""
    out = Path(out)
    try:
        manifest = json.loads((out / MANIFEST).read_text())
        files = manifest["files"]
        if manifest.get("kind") != MANIFEST_KIND or not isinstance(files, dict):
            raise ValueError(f"not a {MANIFEST_KIND!r} manifest")
        listed, present = set(files) | {MANIFEST}, set(os.listdir(out))
        if listed != present:
            extra, missing = sorted(present - listed), sorted(listed - present)
            raise ValueError(f"its files do not match it (unlisted {extra}, missing {missing})")
        for name, entry in files.items():
            if (out / name).stat().st_size != entry["bytes"] or _sha256(out / name) != entry["sha256"]:
                raise ValueError(f"{name} is not the file it lists (size or SHA-256 differs)")
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise ConfigError(f"{out}: not a whole run folder: {MANIFEST}: {e}") from None
    return manifest
