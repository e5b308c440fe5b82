"""Marker sets: numbered surface points, and their JSON file format.

File format (``unitac markers --out FILE``)::

    {
      "format": "unitac.markers", "version": 1,
      "robot": "spot_arm", "layout": "paper",
      "markers": [
        {"id": 0, "link": "body", "region": "left",
         "point": [x, y, z],      # in the link frame [m]
         "normal": [nx, ny, nz]}  # outward unit normal, link frame
      ]
    }
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._parse import read_json, vec3
from ..errors import ConfigError, check_format_header
from ..types import Marker, SurfacePoint

MARKERS_FORMAT = "unitac.markers"
MARKERS_VERSION = 1


@dataclass(frozen=True)
class MarkerSet:
    """Markers of one robot, with the layout that produced them."""

    robot: str
    layout: str
    markers: tuple[Marker, ...]

    def __len__(self) -> int:
        return len(self.markers)

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.markers)

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(mk.id for mk in self.markers)

    def by_id(self, marker_id: int) -> Marker:
        for mk in self.markers:
            if mk.id == marker_id:
                return mk
        from ..errors import UnknownNameError

        raise UnknownNameError("marker", str(marker_id), [str(i) for i in self.ids])

    def region_counts(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for mk in self.markers:
            counts[mk.region] = counts.get(mk.region, 0) + 1
        return counts

    @staticmethod
    def from_points(robot: str, layout: str, points: Sequence[SurfacePoint]) -> MarkerSet:
        return MarkerSet(robot, layout, tuple(Marker(i, p) for i, p in enumerate(points)))

    # -- JSON ------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {
            "format": MARKERS_FORMAT,
            "version": MARKERS_VERSION,
            "robot": self.robot,
            "layout": self.layout,
            "markers": [
                {
                    "id": mk.id,
                    "link": mk.link,
                    "region": mk.region,
                    "point": [round(float(v), 6) for v in mk.point.p_link],
                    "normal": [round(float(v), 6) for v in mk.point.normal_link],
                }
                for mk in self.markers
            ],
        }

    def save(self, path: str | Path) -> None:
        """Write atomically (temporary file, fsync, rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        try:
            with os.fdopen(fd, "w") as fh:
                json.dump(self.to_json(), fh, indent=1)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @staticmethod
    def from_json(doc: Any, *, source: str = "<markers>") -> MarkerSet:
        if not isinstance(doc, dict):
            raise ConfigError("expected a JSON object with a 'markers' list", path=source)
        check_format_header(doc, fmt=MARKERS_FORMAT, version=MARKERS_VERSION, source=source)
        raw = doc.get("markers")
        if not isinstance(raw, list) or not raw:
            raise ConfigError("'markers' must be a non-empty list", path=source, field="markers")
        markers: list[Marker] = []
        seen: set[int] = set()
        for k, item in enumerate(raw):
            where = f"markers[{k}]"
            if not isinstance(item, dict):
                raise ConfigError(
                    "must be an object with id, link, point, normal, region",
                    path=source,
                    field=where,
                )
            for key in ("id", "link", "point", "normal"):
                if key not in item:
                    raise ConfigError(
                        f"missing {key!r} (need id, link, point, normal, region)",
                        path=source,
                        field=where,
                    )
            mid = item["id"]
            if not isinstance(mid, int) or mid in seen:
                raise ConfigError(
                    f"id {mid!r} must be a unique integer", path=source, field=f"{where}.id"
                )
            seen.add(mid)
            p = vec3(item["point"], source=source, field=f"{where}.point")
            nrm = vec3(item["normal"], source=source, field=f"{where}.normal")
            norm = float(np.linalg.norm(nrm))
            if not 0.5 < norm < 1.5:
                raise ConfigError(
                    f"normal must be a unit vector, has length {norm:.3f}",
                    path=source,
                    field=f"{where}.normal",
                )
            markers.append(
                Marker(
                    mid,
                    SurfacePoint(
                        str(item["link"]), p, nrm / norm, str(item.get("region", item["link"]))
                    ),
                )
            )
        return MarkerSet(str(doc.get("robot", "")), str(doc.get("layout", "file")), tuple(markers))

    @staticmethod
    def load(path: str | Path) -> MarkerSet:
        doc = read_json(path, missing="marker file not found")
        return MarkerSet.from_json(doc, source=str(Path(path)))
