"""The session's outputs (DESIGN §4.3): a snapshot copied out of the pipeline, drawn and
written atomically — used by the live agent (on its writer thread), ``actimap replay`` and
anything else that writes a session's files, so every writer writes the same files.

The files of one snapshot land together (:func:`actimap.host.atomic.together`): a write
that fails part-way — the disk full, an I/O error, a read-only folder — leaves the previous
snapshot's files, all of them, and is one :class:`~actimap.host.errors.OutputError`.
"""

from __future__ import annotations

import json
import os
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

from actimap.host.atomic import together, write_text
from actimap.host.errors import OutputError
from actimap.host.mapping.semantic_io import save_document, save_semantic_png, to_document

if TYPE_CHECKING:  # the pipeline's module does not import this one: names for the hints only
    from actimap.host.mapping.grid import OccupancyGrid
    from actimap.host.pipeline import Pipeline


def json_plain(value: Any) -> Any:
    """JSON for the odd numpy scalar in counters."""
    if hasattr(value, "item"):
        return value.item()
    return str(value)


class OutputSnapshot:
    """Every output of the session at one moment, copied out of the pipeline, so the files
    can be drawn and written on another thread while the pipeline goes on.

    ``grid``: a copy of the SLAM grid (None before the first scan: no map yet);
    ``trajectory``: the robot's (x, y) path; ``document``: the ``semantic.json`` object;
    ``status``: the status document, or None (then no ``status.json``).
    """

    def __init__(
        self,
        grid: OccupancyGrid | None,
        trajectory: list[tuple[float, float]],
        document: dict[str, Any],
        status: dict[str, Any] | None = None,
    ) -> None:
        self.grid = grid
        self.trajectory = trajectory
        self.document = document
        self.status = status

    @classmethod
    def of(cls, pipeline: Pipeline) -> OutputSnapshot:
        # No map until a scan has returned something: scans with no return (a laser in the
        # open, or capped) leave a grid of no cells, which no image can show.
        grid = pipeline.grid.copy() if pipeline.grid.width and pipeline.grid.height else None
        return cls(
            grid, [(p.x, p.y) for p in pipeline.slam.trajectory], to_document(pipeline.semantic_map)
        )

    def write(self, out_dir: str) -> None:
        """Write the files into ``out_dir``, all or none (the previous ones stay); an
        OSError on the way is an OutputError naming the folder."""
        try:
            with together():
                self._write(out_dir)
        except OSError as err:
            reason = err.strerror or str(err)
            raise OutputError(
                f"cannot write the outputs to {out_dir} ({reason}); the "
                "previous outputs there are kept",
                reason,
            ) from None

    def _write(self, out_dir) -> None:
        os.makedirs(out_dir, exist_ok=True)
        if self.grid is not None:
            self.grid.save(os.path.join(out_dir, "map.yaml"))
            self.grid.save_png(os.path.join(out_dir, "map.png"), trajectory=self.trajectory)
        save_document(os.path.join(out_dir, "semantic.json"), self.document)
        places = [
            SimpleNamespace(
                label=p["label"], posterior=p["posterior"], x=p["position"][0], y=p["position"][1]
            )
            for p in self.document["places"]
        ]
        save_semantic_png(os.path.join(out_dir, "semantic.png"), self.grid, places)
        if self.status is not None:
            write_text(
                os.path.join(out_dir, "status.json"),
                json.dumps(self.status, indent=1, default=json_plain) + "\n",
            )


def write_outputs(out_dir: str, pipeline: Pipeline) -> None:
    """Every output file of the session from the pipeline's current state (atomic writes)."""
    OutputSnapshot.of(pipeline).write(out_dir)
