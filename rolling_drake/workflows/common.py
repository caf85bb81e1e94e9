"""What every workflow result shares: a status, a summary line, files written under a lock."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

from rolling_drake.workflows.output import ArtifactWriter, OutputDirectory

Progress = Callable[[str], None] | None


def print_progress(line: str) -> None:
    """The CLI's progress sink: one flushed line on stdout."""
    print(line, flush=True)


def ExportAnimation(writer: ArtifactWriter, enabled: bool, export) -> dict:
    """Writes animation.html with export(path) unless disabled; Meshcat failing to start is
    recorded, not fatal. Returns the `animation` entry of result.json."""
    from rolling_drake.visualization import MeshcatUnavailableError

    if not enabled:
        return {"written": False, "reason": "disabled (no_animation)"}
    reason: list[str] = []

    def write(path):
        try:
            export(path)
        except MeshcatUnavailableError as e:
            reason.append(str(e))
            print(f"skipped the animation: {e}", file=sys.stderr)
            return False
        return True

    if writer.add("animation.html", write):
        return {"written": True, "file": "animation.html"}
    if writer.interrupted:
        return {"written": False, "reason": "interrupted while writing"}
    return {"written": False, "reason": reason[0] if reason else "not written"}


def refuse_station(scenario, command: str) -> None:
    """A station scenario runs through `experiment`, not the single-body commands."""
    from rolling_drake.errors import ScenarioError

    if scenario.is_station:
        raise ScenarioError(
            f"station: {scenario.name!r} is a planar-station scenario; `{command}` runs single "
            "rolling pairs (run the station with `rolling-drake experiment damping`)"
        )


class WorkflowResult:
    """Base of the workflow results: `status`, `success`, `summary()`, `write(out_dir)`.

    Subclasses implement `_write_files(writer, animation)` (every file but result.json) and
    `to_json_dict()` (the result.json fields).
    """

    @property
    def success(self) -> bool:
        raise NotImplementedError

    def summary(self) -> str:
        raise NotImplementedError

    def to_json_dict(self) -> dict:
        raise NotImplementedError

    def _write_files(self, writer: ArtifactWriter, animation: bool) -> dict:
        """Writes the files; returns extra result.json fields (e.g. `animation`)."""
        raise NotImplementedError

    def protected_paths(self) -> list[Path]:
        """Directories this result was made from, which its output must not overwrite."""
        return []

    def write(self, out_dir, *, animation: bool = True) -> dict:
        """Writes the result's files into out_dir and result.json last, atomically.

        Args:
            out_dir: a path (claimed here: created, or cleaned of an earlier run, under a lock;
                see rolling_drake.workflows.output), or an OutputDirectory already claimed.
            animation: also write the Meshcat animation.html.

        Returns:
            The result.json contents (with `artifacts`: every file written).
        """
        if isinstance(out_dir, OutputDirectory):
            return self._write_into(out_dir, animation)
        with OutputDirectory(out_dir, protect=self.protected_paths()) as out:
            return self._write_into(out, animation)

    def _write_into(self, out: OutputDirectory, animation: bool) -> dict:
        writer = ArtifactWriter(out)
        extra = self._write_files(writer, animation)
        return writer.finish({**self.to_json_dict(), **extra})
