"""Radiosity global illumination for diffuse scenes (the Rust library `radiosity`).

Load a scene, solve it once (view-independent), then render images into NumPy arrays,
probe irradiance at any point, read irradiance per input vertex, save and reload the
solution, and write the PNG / EXR / glTF / JSON outputs. Units: scene units for
positions, radiance in W/(sr m^2), irradiance and radiosity in W/m^2, linear RGB.

Settings are keyword arguments. ``solve()`` takes all of them; ``render()``,
``camera()`` and ``write()`` take the image settings (marked "image" below) and start
from the solve's values. An unknown keyword is a ``TypeError`` naming it.

Solve settings: ``solver`` ("hierarchical" (default), "auto", "gauss-seidel", "jacobi",
"shooting"), ``tolerance`` (1e-4: residual power and, for the hierarchical solver, the
oracle's tolerance, as shares of the emitted power), ``patches`` (patch budget of the patch
solvers), ``patch_size`` (largest patch edge; hierarchical: smallest element edge),
``form_factors`` ("raycast" or "hemicube"), ``hemicube_resolution``, ``hemicube_points``,
``raycast_samples``, ``max_iterations``, ``min_element_area``, ``ambient`` (shooting's
ambient term, True), ``two_sided`` (False), ``memory_budget`` (bytes or "4G"),
``photometric`` (False: Ke in W/(sr m^2) and luminaires' candela at 683 lm/W; True: Ke in
cd/m^2, results in lux).

Image settings: ``seed`` (1), ``display`` ("gather" (default), "smooth", "flat",
"pathtrace"), ``spp`` (16), ``width``, ``height`` (None: the camera's), ``camera`` (a dict
``{"eye": [x, y, z], "look_at": [x, y, z], "up": [x, y, z], "fov_y_deg": f}`` with optional
``"width"``/``"height"``; None: the scene's camera or a framing of its bounds; a camera
given to a call brings its own size unless ``width``/``height`` come in the same call),
``light_samples`` (4), ``gather_rays`` (4), ``node_gather_rays`` (0), ``secondary_samples``
(0), ``cache_rays`` (512), ``cache_accuracy`` (0.2), ``exposure`` (0 stops),
``exposure_scale`` (None: automatic), ``filmic`` (False), ``threads`` (None: all cores;
results do not depend on it).

Long work runs without the GIL. ``progress`` callbacks are called as
``progress(stage: str, done: int, total: int)`` (``total`` 0 when unknown), one call at a
time; an exception raised by one is re-raised when the work returns.
"""

from os import PathLike
from typing import Any, Callable, Dict, List, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str
BUILTIN_SCENES: List[str]
"""Names accepted by ``load()`` besides files."""

ArrayLike = npt.ArrayLike
Path = Union[str, PathLike]
Progress = Callable[[str, int, int], Any]

class RadiosityError(ValueError):
    """An error of the library (bad input, a bad setting, a budget exceeded, a file that
    could not be read or written), with the library's message."""

class RadiosityWarning(UserWarning):
    """A warning of the library (dropped degenerate faces, no emitter, ...)."""

class Scene:
    """A scene to solve: from ``load()`` or ``Scene.from_arrays()``."""

    @staticmethod
    def from_arrays(
        vertices: ArrayLike,
        triangles: ArrayLike,
        reflectance: Union[ArrayLike, Sequence[Dict[str, Any]]],
        material_ids: Optional[ArrayLike] = None,
        emission: Optional[ArrayLike] = None,
        *,
        name: str = "mesh",
    ) -> "Scene":
        """An indexed triangle mesh: ``vertices`` (N, 3) floats, ``triangles`` (M, 3)
        vertex indices (counter-clockwise seen from the front, the side that reflects and
        emits), ``reflectance`` (K, 3) linear RGB in [0, 1) per material or a list of K
        dicts ``{"name": str, "reflectance": [r, g, b], "emission": [r, g, b]}``,
        ``material_ids`` (M,) ints (default all 0), ``emission`` (K, 3) radiance Ke in
        W/(sr m^2) (default 0). Checked by the library now: bad values raise
        ``RadiosityError`` with its message; degenerate triangles are dropped with a
        ``RadiosityWarning``. One group per material."""
    @property
    def name(self) -> str: ...
    @property
    def polygon_count(self) -> int: ...
    @property
    def materials(self) -> List[str]: ...

class Solved:
    """A solved scene: render, probe and save it without solving again."""

    def render(
        self, *, progress: Optional[Progress] = None, **settings: Any
    ) -> npt.NDArray[np.float32]:
        """An image as float32 (height, width, 3) of linear radiance, top row first, with
        the solve's image settings and ``settings`` (image settings only) on top. With the
        solve's settings the pixels are those the command-line tool renders, bit for bit."""
    def camera(self, **settings: Any) -> Dict[str, Any]:
        """The camera ``render(**settings)`` uses, as a dict."""
    def probe(
        self, points: ArrayLike, normals: ArrayLike, *, quantity: str = "irradiance"
    ) -> npt.NDArray[np.float64]:
        """Irradiance E (or with ``quantity="radiosity"`` the radiosity B) of the smooth
        solution at surface points, shape (..., 3) like ``points``; ``normals`` is the
        front normal per point (same shape) or one normal (3,) for all. NaN where no
        front-facing surface is within a small distance of the point along its normal."""
    def measure(
        self, points: ArrayLike, normals: ArrayLike
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Irradiance E (W/m^2, per channel) measured by final gather at points anywhere
        (on surfaces or free-standing), as the report's probes are: the emitters' direct
        light in closed form with shadow rays, the indirect light gathered from the solution,
        sampled until twice the estimated error is within the settings' ``probe_accuracy``.
        Returns (E, standard error), both shaped like ``points``; ``normals`` is the normal
        of the measured plane per point or one (3,) for all."""
    def vertex_irradiance(self) -> npt.NDArray[np.float64]:
        """Irradiance (W/m^2) per input vertex. For a scene from ``Scene.from_arrays``:
        shape (N, 3), one row per input vertex (the mean of the vertex's triangle corners;
        NaN for a vertex that no kept triangle uses). For other scenes: the corners of the
        scene's polygons, as ``corner_irradiance()``. Values are the smooth solution's node
        values (the mean over the patches around the vertex)."""
    def corner_irradiance(self) -> npt.NDArray[np.float64]:
        """Irradiance (W/m^2) at every vertex of every polygon of the validated scene, in
        polygon order, shape (corners, 3)."""
    @property
    def report(self) -> Dict[str, Any]:
        """The solve's report (the JSON report's structure: settings, timings, energy,
        solver, groups, probes, warnings, hierarchy statistics)."""
    @property
    def settings(self) -> Dict[str, Any]:
        """The settings of the solve (as the report writes them)."""
    @property
    def patch_count(self) -> int: ...
    def save(self, path: Path) -> None:
        """Writes the solved scene (a compact binary file, exact values; through a
        temporary file and a rename)."""
    @staticmethod
    def load(path: Path) -> "Solved":
        """Reads a file written by ``save``; a file that is not one, of another format
        version, or truncated raises ``RadiosityError`` naming it."""
    def write(
        self, out_dir: Path, *, progress: Optional[Progress] = None, **settings: Any
    ) -> List[str]:
        """Renders (as ``render``) and writes NAME.exr, NAME.png, NAME.glb and NAME.json
        into ``out_dir`` (created), as the command-line tool does; returns their paths."""

def load(*sources: Path) -> Scene:
    """Loads scene files (Wavefront .obj with .mtl, Mitsuba .xml) or built-in scenes
    (``BUILTIN_SCENES``); several are merged into one scene."""

def solve(
    scene: Scene,
    *,
    solver: str = "hierarchical",
    tolerance: float = 1e-4,
    patches: Optional[int] = None,
    seed: int = 1,
    progress: Optional[Progress] = None,
    **settings: Any,
) -> Solved:
    """Solves ``scene`` (validated first); settings as keywords (see the module
    documentation). Image settings given here become the defaults of ``render()``."""
