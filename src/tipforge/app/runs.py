"""Run directories and their manifests: what a run read, with which parameters, how it ended.

A run directory ``<root>/<run-id>/`` holds the run's tables, its printable fingertips, its
report and ``manifest.json``. The manifest is the record a reviewer reads:

- ``stages``: every stage that wrote into the run, in order (``design``, ``evaluate`` — a run
  evaluated twice against two catalogs has two, ``report``): its parameters and seed, the
  catalogs (and gripper file) it read with their paths and sha256 digests, when it started and
  finished, its status and message, and its timings per step;
- the latest value of each for convenience: ``parameters`` per stage kind, ``catalogs`` per
  role (``training``, ``benchmark``), ``seed``, ``timings_s``;
- ``status``: ``running`` while a process works on it (its ``pid`` and ``host`` are recorded),
  then ``completed`` or ``failed`` (``message`` holds the first error); a run whose process is
  gone while it still says ``running`` (killed, or the machine went down) is ``interrupted``,
  which :func:`read_manifest` finds out and records, with every stage that still said
  ``running``; an optional stage (the physics check) interrupted so leaves the run the outcome
  it had before it, and a later stage that ends sets the run's status again;
- ``versions`` of the packages its numbers depend on and the ``git_revision`` of the code.

Every write is atomic (:mod:`tipforge.atomic`).
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import platform
import socket
import subprocess
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from tipforge.app.manifest import STATUSES, Manifest
from tipforge.atomic import write_text
from tipforge.errors import StoreError, TipforgeError

MANIFEST = "manifest.json"
#: Longest run identifier: it names a directory (file systems allow 255 bytes per name).
MAX_RUN_ID = 64


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def package_versions() -> dict[str, str]:
    """Versions of the packages a run's numbers depend on."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for pkg in ("tipforge", "numpy", "scipy", "trimesh", "manifold3d", "pyarrow", "pandas",
                "open3d-cpu", "open3d", "prefect", "prefect-dask"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            continue
    return out


def git_revision(path: str | Path | None = None) -> str | None:
    """The git commit of the project checkout (``None`` outside a repository)."""
    where = Path(path) if path is not None else Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True,
                             text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    rev = out.stdout.strip()
    if out.returncode != 0 or not rev:
        return None
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=where,
                           capture_output=True, text=True, timeout=10, check=False)
    return rev + ("-dirty" if dirty.stdout.strip() else "")


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def write_manifest(run_dir: str | Path, manifest: Mapping[str, Any]) -> Path:
    """Write ``run_dir/manifest.json`` atomically (sorted keys, UTF-8)."""
    text = json.dumps(_jsonable(manifest), indent=2, sort_keys=True, ensure_ascii=False) + "\n"
    return write_text(Path(run_dir) / MANIFEST, text)


def _process_alive(pid: int, started: float | None) -> bool:
    """Whether process ``pid`` runs on this host and is the one that started at ``started``
    (its start time in seconds since the epoch, from /proc; a reused pid is another process)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    if started is None:
        return True
    return abs(_process_start(pid) - started) < 2.0 if _process_start(pid) else True


def _process_start(pid: int) -> float:
    """Start time of a process (seconds since the epoch; 0 where /proc does not tell)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        ticks = int(fields[19])
        boot = next(float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                    if line.startswith("btime"))
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return 0.0


def read_manifest(run_dir: str | Path, settle: bool = True) -> dict[str, Any]:
    """Read ``run_dir/manifest.json``. A run that says ``running`` while its process (on this
    host) is gone is recorded as ``interrupted`` (with ``settle``)."""
    path = Path(run_dir) / MANIFEST
    if not path.is_file():
        raise StoreError(f"{run_dir} is not a run directory (no {MANIFEST})")
    try:
        result: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StoreError(f"{path}: not a readable manifest: {str(exc)[:200]}") from None
    except RecursionError:  # JSON nested deeper than Python's parser goes: not a manifest
        raise StoreError(f"{path}: not a manifest (nested too deeply to read)") from None
    if not isinstance(result, dict):
        raise StoreError(f"{path}: not a manifest (a JSON object), got {type(result).__name__}")
    owner = result.get("owner") or {}
    if (settle and result.get("status") == "running" and owner.get("host") == socket.gethostname()
            and isinstance(owner.get("pid"), int)
            and not _process_alive(owner["pid"], owner.get("started"))):
        result = interrupted(result, result.get("message")
                             or f"the process that ran it (pid {owner['pid']}) is gone")
        try:
            write_manifest(run_dir, result)
            _remove_temporaries(Path(run_dir))
        except OSError:
            pass  # a read-only run root: report it as interrupted all the same
    return result


def load_manifest(run_dir: str | Path, settle: bool = True) -> Manifest:
    """The run's manifest as typed values (:class:`tipforge.app.manifest.Manifest`), read by
    :func:`read_manifest`."""
    return Manifest.from_mapping(read_manifest(run_dir, settle),
                                 str(Path(run_dir) / MANIFEST))


def interrupted(manifest: Mapping[str, Any], message: str) -> dict[str, Any]:
    """``manifest`` of a run whose process is gone: every stage still ``running`` is
    ``interrupted`` with ``message``; the run is too, unless the stage that was running is
    optional (it records its own stage, not the run's outcome), which gives the run back the
    outcome it had before that stage."""
    at = now()
    stages = [{**s, "status": "interrupted", "message": message, "finished": at}
              if s.get("status") == "running" else s for s in manifest.get("stages", [])]
    out = {**manifest, "stages": stages}
    last = stages[-1] if stages else {}
    before = last.get("run_before") if last.get("optional") else None
    if isinstance(before, dict) and before.get("status") in ("completed", "failed"):
        out.update({k: v for k, v in before.items() if v is not None})
    else:
        out.update(status="interrupted", finished=at, message=message)
    return out


def record_interrupted(run_dir: str | Path, message: str) -> dict[str, Any]:
    """Record now that this process stops (a signal) while it runs ``run_dir``:
    :func:`interrupted`, written, and the temporary files of its writers removed. A run this
    process is not running (finished, failed, another's) is left as it is."""
    current = read_manifest(run_dir, settle=False)
    if current.get("status") != "running" or (current.get("owner") or {}).get(
            "pid") != os.getpid():
        return current
    manifest = interrupted(current, message)
    write_manifest(run_dir, manifest)
    _remove_temporaries(Path(run_dir))
    return manifest


def _remove_temporaries(run_dir: Path) -> None:
    """The temporary files a killed run left (:mod:`tipforge.atomic` names them
    ``.<target>.<random>.tmp``): its process is gone, so nothing writes them any more."""
    for tmp in run_dir.rglob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def owner() -> dict[str, Any]:
    """This process as a run's owner: pid, host and start time."""
    pid = os.getpid()
    return {"pid": pid, "host": socket.gethostname(), "started": _process_start(pid) or None}


def catalog_records(paths: Mapping[str, str | Path | None]) -> dict[str, dict[str, Any]]:
    """What a stage reads, by role: each catalog's name, path and sha256 (of the file and the
    mesh files it names, :func:`tipforge.catalog.load_catalog`), and a gripper file's path and
    sha256. Roles without a file are left out."""
    from tipforge.catalog import load_catalog
    from tipforge.provenance import file_digest

    out: dict[str, dict[str, Any]] = {}
    for role, path in paths.items():
        if path is None:
            continue
        if role == "gripper":
            out[role] = {"path": str(Path(path).resolve()), "sha256": file_digest(path)}
            continue
        catalog = load_catalog(path)
        out[role] = {"name": catalog.name, "path": str(catalog.path), "sha256": catalog.digest}
        if catalog.gripper is not None:
            out[role]["gripper"] = str(catalog.gripper)
    return out


#: Why a runs root given is no place for a run directory (bad input, not the machine's fault):
#: a parent that cannot hold directories (``/proc``), a name longer than the file system
#: allows, a path through a file.
UNUSABLE_ROOT_ERRNOS = frozenset({errno.ENOENT, errno.ENAMETOOLONG, errno.ENOTDIR,
                                  errno.EINVAL})


def new_run_dir(root: str | Path, prefix: str = "run") -> Path:
    """Reserve a fresh ``root/<prefix>-<UTC timestamp>`` directory (suffixed if it exists)."""
    from tipforge.app.store import resolve_root

    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    where = resolve_root(root)
    base = where / f"{prefix}-{stamp}"
    try:
        above = next((p for p in (where, *where.parents) if p.exists()), where)
        if not above.is_dir():
            raise StoreError(f"runs root {root}: expected a directory, but {above} is a file")
        base.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        if exc.errno not in UNUSABLE_ROOT_ERRNOS:
            raise  # a full disk, a read-only or forbidden place: the machine's, said as such
        raise StoreError(f"runs root {str(root)[:200]}: no run directory can be made there "
                         f"({exc.strerror or exc})") from None
    k = 0
    while True:
        path = base if k == 0 else base.with_name(f"{base.name}-{k}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            k += 1


class RunInUseError(TipforgeError):
    """Another command is changing the run directory."""


@contextmanager
def held(run_dir: str | Path) -> Iterator[None]:
    """Hold the run directory for one command while it changes it: a second command on the
    same run is refused in one line instead of planning everything twice beside it. The lock
    is the kernel's ``flock`` on the directory itself (no lock file to leave behind), released
    when the holder exits, however it ends: ``kill -9`` included. A directory that does not
    exist is not held (the command's own checks say so)."""
    path = Path(run_dir)
    if not path.is_dir():
        yield
        return
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            doing = _what_runs(path)
            raise RunInUseError(
                f"run directory {path} is in use by another tipforge command"
                f"{' (' + doing + ')' if doing else ''}: run this command again when it has "
                f"finished") from None
        yield
    finally:
        os.close(fd)  # releases the lock


def _what_runs(run_dir: Path) -> str:
    """What the run's manifest says is running on it, for a message ("" where it says
    nothing; never raises)."""
    try:
        manifest = read_manifest(run_dir, settle=False)
        stages = [f"{s.get('stage')} since {s.get('started')}"
                  for s in manifest.get("stages", []) if s.get("status") == "running"]
        pid = (manifest.get("owner") or {}).get("pid")
    except (StoreError, AttributeError, TypeError):  # a manifest of another shape says nothing
        return ""
    return ", ".join(stages) + (f", pid {pid}" if stages and pid else "")


def begin_stage(run_dir: str | Path, stage: str, parameters: Mapping[str, Any],
                catalogs: Mapping[str, Any], seed: int | None = None,
                extra: Mapping[str, Any] | None = None, optional: bool = False,
                config: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Record that ``stage`` starts in ``run_dir`` (created if missing): the run is
    ``running``, owned by this process, and the stage's parameters, seed and catalogs are
    appended to its history (an ``optional`` stage, a check, does not decide the run's outcome:
    killed, it leaves the run as it was); ``config``, the stage's run configuration
    (:meth:`tipforge.app.run_config.RunConfig.as_mapping`), becomes the run's
    (:func:`recorded_config`). A stage an earlier, gone process left ``running`` is recorded
    ``interrupted`` first. Returns the manifest."""
    run = Path(run_dir)
    run.mkdir(parents=True, exist_ok=True)
    try:
        current = read_manifest(run)
    except StoreError:
        current = {"run_id": run.name, "created": now(), "stages": []}
    if current.get("status") == "interrupted":  # what its stopped writers left half-written
        _remove_temporaries(run)
    entry = {"stage": stage, "started": now(), "status": "running", "parameters":
             dict(parameters), "seed": seed, "catalogs": dict(catalogs), "timings_s": {},
             # the run's outcome before this stage, for a stage that must not change it
             "run_before": {k: current.get(k) for k in ("status", "message", "finished")},
             "optional": optional, **(extra or {})}
    parameters_by_stage = {**current.get("parameters", {}), stage: dict(parameters)}
    manifest = {
        **current,
        "run_id": current.get("run_id", run.name),
        "status": "running", "message": "", "owner": owner(),
        "stages": [*current.get("stages", []), entry],
        "parameters": parameters_by_stage,
        "catalogs": {**current.get("catalogs", {}), **dict(catalogs)},
        "seed": seed if seed is not None else current.get("seed"),
        "versions": package_versions(), "git_revision": git_revision(),
    }
    record = None if config is None else recorded_config(current.get("config"), stage, config)
    if record is not None:
        manifest["config"] = record
    manifest.pop("finished", None)
    write_manifest(run, manifest)
    return manifest


def recorded_config(previous: Mapping[str, Any] | None, stage: str,
                    config: Mapping[str, Any]) -> dict[str, Any] | None:
    """The run's configuration after ``stage`` began with ``config``: the design stage's whole
    (a new design makes what came after it stale), the evaluate stage's benchmark and
    evaluation over the design the run has, the physics stage's check, so the record
    reproduces the run however its stages were started; none (``None``) for a run whose
    design recorded none (made by an earlier tipforge: its design settings are unknown)."""
    if stage == "design":
        record = dict(config)
    elif not previous:
        return None
    elif stage == "evaluate":
        record = {**previous, "benchmark": config.get("benchmark"),
                  "evaluate": config.get("evaluate")}
    elif stage == "physics":
        record = {**previous, "physics": True}
    else:
        record = dict(previous)
    # the evaluation's own seed and density only where they differ from the run's: a file
    # made from the record then changes both with one edit of the run's
    evaluate = dict(record.get("evaluate") or {})
    for key in ("seed", "density"):
        if evaluate.get(key) is not None and evaluate[key] == record.get(key):
            evaluate[key] = None
    return {**record, "evaluate": evaluate}


def end_stage(run_dir: str | Path, stage: str, status: str, message: str = "",
              timings: Mapping[str, float] | None = None, final: bool = True,
              restore: bool = False) -> dict[str, Any]:
    """Record how the last ``stage`` of the run ended (``completed`` or ``failed``, with the
    first error) and its timings; with ``final`` the run itself ends so; with ``restore`` (an
    optional check such as the physics stage) the run keeps the outcome it had before."""
    if status not in STATUSES:
        raise StoreError(f"unknown run status {status!r} (one of {', '.join(STATUSES)})")
    current = read_manifest(run_dir, settle=False)
    stages = list(current.get("stages", []))
    for i in range(len(stages) - 1, -1, -1):
        if stages[i].get("stage") == stage:
            stages[i] = {**stages[i], "status": status, "message": message, "finished": now(),
                         "timings_s": dict(timings or {})}
            break
    timings_all = {**current.get("timings_s", {}),
                   **{(k if k == stage or "." in k else f"{stage}.{k}"): v
                      for k, v in (timings or {}).items()}}
    manifest = {**current, "stages": stages, "timings_s": timings_all}
    before = next((s.get("run_before") for s in reversed(stages) if s.get("stage") == stage),
                  None)
    if restore and isinstance(before, dict) and before.get("status"):
        manifest.update({k: v for k, v in before.items() if v is not None})
    elif final or status == "failed":
        manifest.update(status=status, message=message, finished=now())
    write_manifest(run_dir, manifest)
    return manifest


def record_failure(run_dir: str | Path, message: str) -> dict[str, Any]:
    """The run failed after its stages ended (its report could not be written): ``failed``
    with ``message``, its stages' records untouched."""
    current = read_manifest(run_dir, settle=False)
    manifest = {**current, "status": "failed", "message": message, "finished": now()}
    write_manifest(run_dir, manifest)
    return manifest


def record_timing(run_dir: str | Path, name: str, seconds: float) -> dict[str, Any]:
    """One more timing of the run (``timings_s[name]``, seconds)."""
    current = read_manifest(run_dir, settle=False)
    manifest = {**current, "timings_s": {**current.get("timings_s", {}), name: seconds}}
    write_manifest(run_dir, manifest)
    return manifest
