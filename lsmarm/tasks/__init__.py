"""Tasks: chapter-3/4 minimum-jerk lines and the chapter 5-7 shapes (thesis sections 3.2.2,
4.2.1 and 5.2.3; the author's IJCNN2016 trajectory-generator notebooks)."""

from .shapes import SHAPES, shape_path
from .trajectories import ARM_LINES, arm_line, baxter_line, minimum_jerk, minimum_jerk_segments

__all__ = ["ARM_LINES", "SHAPES", "arm_line", "baxter_line", "minimum_jerk", "minimum_jerk_segments",
           "shape_path"]
