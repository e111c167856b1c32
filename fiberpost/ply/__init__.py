"""Plies: many courses laid one after another, planned for each other and linked.

- :mod:`.read`: a ply from a folder of course files or one CSV with a ``course`` column;
- :mod:`.courses`: every course planned, on this machine's cores or a Dask cluster;
- :mod:`.variants`: each course's wrist and turn variant, chosen for the links;
- :mod:`.links`: the linking moves between consecutive courses;
- :mod:`.job`: the whole ply (courses, links, the timeline, the CAN stream, the summary);
- :mod:`.files`: its files and the folder written whole;
- :mod:`.examples`: example courses and plies on the mandrel (the bundled helix at any density, turned).
"""

from __future__ import annotations

from .courses import CourseResult, plan_courses
from .examples import course_csv, mandrel_helix, turned_courses, write_ply_folder
from .files import ply_files, write_ply
from .job import PlyPlan, Timeline, plan_ply, ply_stream, ply_streams
from .links import Link, plan_link
from .read import Ply, read_ply

__all__ = ["CourseResult", "Link", "Ply", "PlyPlan", "Timeline", "course_csv", "mandrel_helix", "plan_courses",
           "plan_link", "plan_ply", "ply_files", "ply_stream", "ply_streams", "read_ply", "turned_courses", "write_ply",
           "write_ply_folder"]
