"""Per-frame clamp into the robot workspace, with a bounded cost.

:class:`GridClamp` answers from the workspace's interior grid: a point whose nearest node is
deep is returned unchanged; near the edge one exact test decides; otherwise the point moves
to the nearest deep node and back towards itself by bisection. The clamped point lies at most
about two grid spacings inside the exact boundary, on the safe side.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_erosion
from scipy.spatial import cKDTree

from pipeline.robot.workspace import RobotWorkspace


class GridClamp:
    """Fast ``clamp(xyz) -> xyz`` from a :class:`pipeline.robot.workspace.RobotWorkspace`.

    Parameters
    ----------
    workspace : a RobotWorkspace (grid_origin, grid_shape, grid_ids, spacing, contains()).
    bisect_steps : bisection steps of case 3 (each halves the distance to the edge).
    """

    def __init__(self, workspace: RobotWorkspace, bisect_steps: int = 10) -> None:
        self.workspace = workspace
        self.bisect_steps = bisect_steps
        shape = tuple(int(s) for s in workspace.grid_shape)
        inside = np.zeros(int(np.prod(shape)), dtype=bool)
        inside[np.asarray(workspace.grid_ids)] = True
        self.inside = inside.reshape(shape)
        self.deep = binary_erosion(self.inside, structure=np.ones((3, 3, 3), bool),
                                   border_value=0)
        if not self.deep.any():
            self.deep = self.inside  # a workspace thinner than three grid steps
        self.origin = np.asarray(workspace.grid_origin, dtype=np.float64)
        self.h = float(workspace.spacing)
        self._shape = shape
        idx = np.argwhere(self.deep)
        self._deep_points = self.origin + idx * self.h
        self._tree = cKDTree(self._deep_points)

    def _node(self, p: np.ndarray) -> tuple[int, int, int] | None:
        o, h, s = self.origin, self.h, self._shape
        i = int(round((p[0] - o[0]) / h))
        j = int(round((p[1] - o[1]) / h))
        k = int(round((p[2] - o[2]) / h))
        if 0 <= i < s[0] and 0 <= j < s[1] and 0 <= k < s[2]:
            return i, j, k
        return None

    def _is_deep(self, p: np.ndarray) -> bool:
        n = self._node(p)
        return n is not None and bool(self.deep[n])

    def clamp(self, xyz: np.ndarray) -> np.ndarray:
        """``xyz`` (3,) if reachable, else a reachable point near it (see the module docstring)."""
        n = self._node(xyz)
        if n is not None:
            if self.deep[n]:
                return xyz
            if bool(self.workspace.contains(xyz[None])[0]):
                return xyz
        _, k = self._tree.query(xyz)
        a = self._deep_points[k].copy()  # deep
        b = np.asarray(xyz, dtype=np.float64)  # not reachable
        for _ in range(self.bisect_steps):
            mid = 0.5 * (a + b)
            if self._is_deep(mid):
                a = mid
            else:
                b = mid
        return a
