"""Drake systems of the early cognitive vision front end (paper E §2).

* :class:`StereoPrimitiveExtractor` — input ports ``left_color_image`` and
  ``right_color_image`` (``ImageRgba8U``, as RgbdSensor produces; optionally
  ``left_color_image_previous`` / ``right_color_image_previous`` for optic flow), the stereo
  calibration as a parameter; output ports ``primitives_2d_left``, ``primitives_2d_right``
  (:class:`~oac_drake.perception.types.Primitives2D`) and ``primitives_3d_W``
  (:class:`~oac_drake.perception.types.Primitives3D`). All three outputs share one cache entry,
  so the extraction runs once per change of the input images.
* :class:`Primitives3DVisualizer` — draws a ``primitives_3d_W`` input in Meshcat as short
  segments along Θ coloured by their middle colour (:func:`draw_primitives_3d`).
"""

from __future__ import annotations

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, Rgba
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageRgba8U

from oac_drake.errors import InputError
from oac_drake.perception.primitives2d import Primitive2DParams
from oac_drake.perception.stereo import StereoParams, extract_primitives_3d
from oac_drake.perception.types import Primitives2D, Primitives3D, StereoCalibration

__all__ = ["StereoPrimitiveExtractor", "Primitives3DVisualizer", "draw_primitives_3d",
           "image_to_rgb"]


def image_to_rgb(image) -> np.ndarray:
    """(H, W, 3) uint8 RGB array of a Drake ``ImageRgba8U``/``ImageRgb8U`` or a numpy array."""
    data = image.data if hasattr(image, "data") else image
    a = np.asarray(data)
    if a.ndim != 3 or a.shape[2] < 3:
        raise InputError(f"image: expected an (H, W, 3|4) colour image, got shape {a.shape}")
    return np.ascontiguousarray(a[:, :, :3])


class StereoPrimitiveExtractor(LeafSystem):
    """2D and 3D multi-modal primitives of a stereo pair (paper E §2.1, Eqs. 1–2).

    Args:
        stereo: the calibrated head (``Station.stereo_calibration``).
        params2d, params3d: :class:`Primitive2DParams`, :class:`StereoParams`.
        width, height: image size of the model input values (default: from the calibration).
        use_previous: declare ``left_color_image_previous`` / ``right_color_image_previous``
            input ports; when connected they give the optic flow f of the 2D primitives.
    """

    def __init__(self, stereo: StereoCalibration, params2d: Primitive2DParams | None = None,
                 params3d: StereoParams | None = None, width: int | None = None,
                 height: int | None = None, use_previous: bool = False):
        super().__init__()
        if not isinstance(stereo, StereoCalibration):
            raise InputError(f"StereoPrimitiveExtractor: stereo must be a StereoCalibration, got "
                             f"{type(stereo).__name__}")
        self.stereo = stereo
        self.params2d = params2d or Primitive2DParams()
        self.params3d = params3d or StereoParams()
        w = int(width or stereo.left.width)
        h = int(height or stereo.left.height)
        model = AbstractValue.Make(ImageRgba8U(w, h))
        self._left = self.DeclareAbstractInputPort("left_color_image", model)
        self._right = self.DeclareAbstractInputPort("right_color_image", model)
        self._prev = None
        if use_previous:
            self._prev = (self.DeclareAbstractInputPort("left_color_image_previous", model),
                          self.DeclareAbstractInputPort("right_color_image_previous", model))
        empty = (Primitives2D.empty(), Primitives2D.empty(), Primitives3D.empty("W"))
        self._cache = self.DeclareCacheEntry(
            "stereo primitives", ValueProducer(allocate=lambda: AbstractValue.Make(empty),
                                               calc=self._calc),
            {self.all_input_ports_ticket()})
        for k, name, value in ((0, "primitives_2d_left", Primitives2D.empty()),
                               (1, "primitives_2d_right", Primitives2D.empty()),
                               (2, "primitives_3d_W", Primitives3D.empty("W"))):
            self.DeclareAbstractOutputPort(
                name, lambda v=value: AbstractValue.Make(v),
                lambda context, out, k=k: out.set_value(self._cache.Eval(context)[k]),
                prerequisites_of_calc={self._cache.ticket()})

    def _calc(self, context, value) -> None:
        left = image_to_rgb(self._left.Eval(context))
        right = image_to_rgb(self._right.Eval(context))
        prev_l = prev_r = None
        if self._prev is not None:
            if self._prev[0].HasValue(context):
                prev_l = image_to_rgb(self._prev[0].Eval(context))
            if self._prev[1].HasValue(context):
                prev_r = image_to_rgb(self._prev[1].Eval(context))
        L, R, P = extract_primitives_3d(left, right, self.stereo, self.params2d, self.params3d,
                                        previous_left_rgb=prev_l, previous_right_rgb=prev_r)
        value.set_value((L, R, P))


def draw_primitives_3d(meshcat: Meshcat, P: Primitives3D, path: str = "/primitives",
                       line_width: float = 3.0, half_length: float | None = None,
                       levels: int = 5) -> int:
    """Draw 3D primitives as short segments along Θ, coloured by their middle colour.

    Segments of similar colour (each channel quantised to ``levels``) share one
    ``Meshcat.SetLineSegments`` object. ``half_length`` defaults to half of each primitive's
    ``length`` (at least 2 mm). Returns the number of colour groups drawn.
    """
    meshcat.Delete(path)
    if len(P) == 0:
        return 0
    if P.frame != "W":
        raise InputError(f"draw_primitives_3d: primitives must be in W, got {P.frame!r}")
    h = (np.maximum(0.5 * P.length, 0.002) if half_length is None
         else np.full(len(P), float(half_length)))
    a = P.X - h[:, None] * P.direction
    b = P.X + h[:, None] * P.direction
    col = np.clip(P.color[:, 1], 0, 1)
    q = np.round(col * (levels - 1)).astype(int)
    key = (q[:, 0] * levels + q[:, 1]) * levels + q[:, 2]
    groups = np.unique(key)
    for g in groups:
        m = key == g
        c = col[m].mean(axis=0)
        meshcat.SetLineSegments(f"{path}/c{int(g)}", np.asfortranarray(a[m].T),
                                np.asfortranarray(b[m].T), line_width,
                                Rgba(float(c[0]), float(c[1]), float(c[2]), 1.0))
    return int(len(groups))


class Primitives3DVisualizer(LeafSystem):
    """Draws its ``primitives_3d_W`` input in Meshcat on every publish (initialization, forced,
    and periodic if ``period`` > 0)."""

    def __init__(self, meshcat: Meshcat, path: str = "/primitives", period: float = 0.0,
                 line_width: float = 3.0):
        super().__init__()
        self._meshcat = meshcat
        self._path = path
        self._line_width = line_width
        self._in = self.DeclareAbstractInputPort("primitives_3d_W",
                                                 AbstractValue.Make(Primitives3D.empty("W")))
        self.DeclareForcedPublishEvent(self._publish)
        self.DeclareInitializationPublishEvent(self._publish)
        if period > 0:
            self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)

    def _publish(self, context):
        draw_primitives_3d(self._meshcat, self._in.Eval(context), self._path, self._line_width)
