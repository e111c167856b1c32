"""The files of a ply: its trajectories (courses/, links/), and the whole folder written at once."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..cell import Cell
from ..jsonfile import to_json
from ..output import write_folder
from ..trajectory import trajectory_csv
from .job import PlyPlan


def ply_files(cell: Cell, result: PlyPlan) -> dict[str, dict[str, str | bytes] | str]:
    """Folder -> {file: content} of the ply's trajectories: courses/ and links/, and its replay.html (the
    program and the CAN streams come from :func:`fiberpost.post.post_ply` and :func:`ply_streams`)."""
    from ..replay import ply_replay

    width = len(str(len(result.courses)))
    files: dict[str, dict[str, str | bytes] | str] = {"courses": {}, "links": {}}
    for c in result.courses:
        stem = f"{c.index + 1:0{width}d}_{c.name}"
        files["courses"][f"{stem}.csv"] = trajectory_csv(c.trajectory)
    for k, link in enumerate(result.links):
        files["links"][f"{k + 1:0{width}d}-{k + 2:0{width}d}.csv"] = trajectory_csv(link.trajectory)
    files["replay.html"] = ply_replay(cell, result).html
    return files


def write_ply(out: Path, files: dict[str, dict[str, str | bytes]], summary: dict[str, Any],
              streams: dict[str, list] | list | None, force: bool = False, inputs: tuple = ()) -> list[Path]:
    """Write the ply's folder at ``out``, whole, in place of an earlier output there: its folders, its CAN
    streams under can/ (``streams``: file name -> frames, :func:`~fiberpost.ply.job.ply_streams`; one stream
    alone, :func:`~fiberpost.ply.job.ply_stream`, is can/ply.log) and summary.json (fiberpost.output)."""
    tree: dict = dict(files)
    if isinstance(streams, list):
        streams = {"ply.log": streams}
    if streams:
        from ..canbus.files import stream_writers

        tree["can"] = stream_writers(streams)
    tree["summary.json"] = to_json(summary, "summary.json")
    return write_folder(out, tree, "ply", force, inputs)
