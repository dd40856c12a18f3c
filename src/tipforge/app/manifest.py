"""A run's manifest as typed values: :class:`Manifest`, its :class:`StageRecord` history and the
:class:`CatalogRecord` of each file a stage read.

``manifest.json`` is written by :mod:`tipforge.app.runs` (a mapping, so a manifest of an earlier or
later tipforge keeps every key it has); whatever reads a run reads it through
:func:`manifest_of` / :meth:`Manifest.from_mapping`, which checks the types of the keys it
gives and says which key of which file holds what instead. Keys a reader does not know stay
in :attr:`Manifest.raw`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from tipforge.errors import StoreError

#: How a run or a stage ended, or that it is still going (:mod:`tipforge.app.runs`).
STATUSES = ("running", "completed", "failed", "interrupted")


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _mapping(value: Any, source: str, key: str) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise StoreError(f"{source}: {key}: expected a mapping, got {type(value).__name__} "
                         f"{_shown(value)}")
    return value


def _text(value: Any, source: str, key: str) -> str | None:
    if value is None or isinstance(value, str):
        return value
    raise StoreError(f"{source}: {key}: expected text, got {_shown(value)}")


def _seed(value: Any, source: str, key: str) -> int | None:
    if value is None or (isinstance(value, int) and not isinstance(value, bool)):
        return value
    raise StoreError(f"{source}: {key}: expected an integer seed, got {_shown(value)}")


def _timings(value: Any, source: str, key: str) -> dict[str, float]:
    """Seconds per step; entries that are not numbers (none are written) are left out."""
    return {str(k): float(v) for k, v in _mapping(value, source, key).items()
            if isinstance(v, int | float) and not isinstance(v, bool)}


@dataclass(frozen=True)
class CatalogRecord:
    """A file a stage read, by its ``role`` (``training``, ``benchmark``, ``gripper``): its
    catalog's name (None for a gripper file), its path and sha256, and the gripper file a
    catalog names."""

    role: str
    name: str | None
    path: str | None
    sha256: str | None
    gripper: str | None = None

    @classmethod
    def from_mapping(cls, role: str, value: Any, source: str, key: str) -> CatalogRecord:
        """The record of ``role`` at ``key`` of the manifest ``source`` names."""
        m = _mapping(value, source, key)
        return cls(role=role, name=_text(m.get("name"), source, f"{key}.name"),
                   path=_text(m.get("path"), source, f"{key}.path"),
                   sha256=_text(m.get("sha256"), source, f"{key}.sha256"),
                   gripper=_text(m.get("gripper"), source, f"{key}.gripper"))


def _catalogs(value: Any, source: str, key: str) -> dict[str, CatalogRecord]:
    return {str(role): CatalogRecord.from_mapping(str(role), v, source, f"{key}.{role}")
            for role, v in _mapping(value, source, key).items()}


def _flag(value: Any, source: str, key: str) -> bool:
    if isinstance(value, bool):
        return value
    raise StoreError(f"{source}: {key}: expected true or false, got {_shown(value)}")


def _status(value: Any, source: str, key: str) -> str:
    if value not in STATUSES:
        raise StoreError(f"{source}: {key}: expected one of {', '.join(STATUSES)}, "
                         f"got {_shown(value)}")
    return str(value)


@dataclass(frozen=True)
class StageRecord:
    """One stage that wrote into the run (``design``, ``evaluate``, ``physics``, ...): its
    parameters and seed, the files it read, when it ran, how it ended and its timings
    (seconds per step). An ``optional`` stage (a check) does not decide the run's outcome."""

    stage: str
    status: str
    started: str | None
    finished: str | None
    message: str
    parameters: Mapping[str, Any]
    seed: int | None
    catalogs: Mapping[str, CatalogRecord]
    timings_s: Mapping[str, float]
    optional: bool = False

    @property
    def seconds(self) -> float:
        """The stage's recorded steps, summed (s)."""
        return float(sum(self.timings_s.values()))

    @classmethod
    def from_mapping(cls, value: Any, source: str, index: int = 0) -> StageRecord:
        """Stage ``index`` (in the order the stages ran) of the manifest ``source`` names."""
        m = _mapping(value, source, f"stages[{index}]")
        stage = _text(m.get("stage"), source, f"stages[{index}].stage")
        if not stage:
            raise StoreError(f"{source}: stages[{index}].stage: expected a stage name, got "
                             f"{_shown(m.get('stage'))}")
        where = f"stages[{index}] ({stage})"
        return cls(stage=stage,
                   status=_status(m.get("status", "completed"), source, f"{where}.status"),
                   started=_text(m.get("started"), source, f"{where}.started"),
                   finished=_text(m.get("finished"), source, f"{where}.finished"),
                   message=_text(m.get("message"), source, f"{where}.message") or "",
                   parameters=_mapping(m.get("parameters"), source, f"{where}.parameters"),
                   seed=_seed(m.get("seed"), source, f"{where}.seed"),
                   catalogs=_catalogs(m.get("catalogs"), source, f"{where}.catalogs"),
                   timings_s=_timings(m.get("timings_s"), source, f"{where}.timings_s"),
                   optional=_flag(m.get("optional", False), source, f"{where}.optional"))


@dataclass(frozen=True)
class Manifest:
    """What a run read, with which parameters, and how it ended (:mod:`tipforge.app.runs`).

    ``stages`` in the order they ran; ``parameters`` and ``catalogs`` the latest of each stage
    kind and role; ``config`` the run configuration that makes the run again (None for a run
    made before tipforge recorded one); ``raw`` the whole mapping as read.
    """

    run_id: str
    created: str | None
    status: str
    message: str
    finished: str | None
    stages: tuple[StageRecord, ...]
    parameters: Mapping[str, Mapping[str, Any]]
    catalogs: Mapping[str, CatalogRecord]
    seed: int | None
    timings_s: Mapping[str, float]
    versions: Mapping[str, str]
    git_revision: str | None
    config: Mapping[str, Any] | None
    raw: Mapping[str, Any] = field(repr=False, compare=False, default_factory=dict)

    @classmethod
    def from_mapping(cls, value: Any, source: str) -> Manifest:
        """The manifest in ``value`` (``source`` names its file in errors)."""
        m = _mapping(value, source, "manifest")
        stages = m.get("stages") or []
        if not isinstance(stages, list):
            raise StoreError(f"{source}: stages: expected a list, got {type(stages).__name__}")
        params = _mapping(m.get("parameters"), source, "parameters")
        config = m.get("config")
        return cls(
            run_id=_text(m.get("run_id"), source, "run_id") or "",
            created=_text(m.get("created"), source, "created"),
            # a run recorded before statuses were is one that completed
            status=_status(m.get("status", "completed"), source, "status"),
            message=_text(m.get("message"), source, "message") or "",
            finished=_text(m.get("finished"), source, "finished"),
            stages=tuple(StageRecord.from_mapping(s, source, i) for i, s in enumerate(stages)),
            parameters={str(k): _mapping(v, source, f"parameters.{k}")
                        for k, v in params.items()},
            catalogs=_catalogs(m.get("catalogs"), source, "catalogs"),
            seed=_seed(m.get("seed"), source, "seed"),
            timings_s=_timings(m.get("timings_s"), source, "timings_s"),
            versions={str(k): str(v) for k, v in
                      _mapping(m.get("versions"), source, "versions").items()},
            git_revision=_text(m.get("git_revision"), source, "git_revision"),
            config=None if config is None else _mapping(config, source, "config"),
            raw=m)

    @property
    def benchmark(self) -> CatalogRecord | None:
        """The benchmark catalog the run's last evaluation read (None: never evaluated)."""
        return self.catalogs.get("benchmark")

    @property
    def evaluated_benchmark(self) -> str | None:
        """The name of that catalog (None: never evaluated)."""
        return None if self.benchmark is None else self.benchmark.name

    def stage_parameters(self, stage: str) -> Mapping[str, Any]:
        """The parameters the last ``stage`` of this kind recorded (empty: none ran)."""
        return self.parameters.get(stage, {})

    def last(self, stage: str) -> StageRecord | None:
        """The last record of a stage of this kind (None: none ran)."""
        return next((s for s in reversed(self.stages) if s.stage == stage), None)
