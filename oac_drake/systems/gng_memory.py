"""``GngMemory``: the paper-D view memory as a Drake LeafSystem.

Input ports
  ``color_image``   ImageRgba8U (e.g. an RgbdSensor ``color_image`` port) — a view of one object
                    on a black background (a ViewRenderer camera, or a segmented crop).
  ``object_label``  str — the name of the object in view (read in learning mode only).
  ``view_memory``   optional :class:`ViewMemory` (or None) — when connected, recall uses this
                    memory (e.g. the object memory's, learned during the simulation) instead of
                    the one given to the constructor.
Output port
  ``candidates``    :class:`oac_drake.memory.view_memory.Candidates` — the objects stored at the
                    nearest keyframe (Eq. 8) with their activations a_{i,x} (Eqs. 5–7); an empty
                    result (node −1) while no memory is trained.

Modes
  ``"recall"``  the output classifies the current image with the stored memory.
  ``"learn"``   a periodic unrestricted update (every ``period`` s) stores the current
                (image, label) pair in the abstract state; :meth:`GngMemory.learn` then trains a
                new memory (CCH quantisation, GNG, labelling) on the collected views and switches
                the system to recall. Recall still answers in learning mode once a memory exists.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from oac_drake.errors import InputError
from oac_drake.memory.view_memory import Candidates, ViewMemory

EMPTY = Candidates(-1, np.zeros(0, int), (), np.zeros(0), float("inf"))


def image_to_rgb(image) -> np.ndarray:
    """(H, W, 3) uint8 RGB copy of a Drake ImageRgba8U (or an (H, W, 3|4) array)."""
    data = np.asarray(image.data if hasattr(image, "data") else image)
    if data.ndim != 3 or data.shape[2] not in (3, 4) or data.shape[0] < 2 or data.shape[1] < 2:
        raise InputError(f"color_image: expected an (H, W, 3|4) image, got shape {data.shape}")
    return np.array(data[:, :, :3], dtype=np.uint8, copy=True)


class GngMemory(LeafSystem):
    """CCH + growing-neural-gas view memory (paper D) with learning and recall modes.

    Args:
        memory: a trained :class:`ViewMemory` (required for recall before any learning), or a
            fresh one whose CCH/GNG settings are used by :meth:`learn`.
        mode: ``"recall"`` or ``"learn"``.
        period: seconds between stored views in learning mode.
    """

    def __init__(self, memory: ViewMemory | None = None, mode: str = "recall",
                 period: float = 0.1):
        super().__init__()
        if mode not in ("recall", "learn"):
            raise InputError(f"mode: expected 'recall' or 'learn', got {mode!r}")
        if not period > 0:
            raise InputError(f"period: expected > 0 s, got {period}")
        self.memory = memory if memory is not None else ViewMemory()
        self.mode = mode
        self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U(2, 2)))
        self.DeclareAbstractInputPort("object_label", AbstractValue.Make(""))
        self._vm_in = self.DeclareAbstractInputPort("view_memory", AbstractValue.Make(None))
        self.DeclareAbstractOutputPort("candidates", lambda: AbstractValue.Make(EMPTY),
                                       self._calc_candidates)
        self._log = self.DeclareAbstractState(AbstractValue.Make(((), ())))
        if mode == "learn":
            self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._store_view)

    # -- learning ----------------------------------------------------------------------------
    def _store_view(self, context, state):
        img = image_to_rgb(self.get_input_port(0).Eval(context))
        port = self.get_input_port(1)
        if not port.HasValue(context):
            raise InputError("object_label: must be connected (or fixed) in learning mode")
        label = str(port.Eval(context))
        if not label:
            raise InputError("object_label: empty object name in learning mode")
        images, labels = context.get_abstract_state(self._log).get_value()
        state.get_mutable_abstract_state(self._log).set_value(
            (images + (img,), labels + (label,)))

    def collected_views(self, context) -> tuple[list[np.ndarray], list[str]]:
        """The (images, labels) stored so far in learning mode."""
        images, labels = context.get_abstract_state(self._log).get_value()
        return list(images), list(labels)

    def learn(self, context) -> ViewMemory:
        """Train the memory on the collected views (all must share one size); switch to recall."""
        images, labels = self.collected_views(context)
        if len(images) < 2:
            raise InputError(f"GngMemory.learn: needs at least 2 collected views, got "
                             f"{len(images)} (run the simulator in learning mode first)")
        names = sorted(set(labels))
        self.memory.fit(images, labels, names)
        self.mode = "recall"
        # Touch the state so cached ``candidates`` values are recomputed with the new memory.
        log = context.get_abstract_state(self._log).get_value()
        context.get_mutable_abstract_state(self._log).set_value(log)
        return self.memory

    # -- recall ------------------------------------------------------------------------------
    def recall_memory(self, context) -> ViewMemory | None:
        """The memory recall uses: the ``view_memory`` input if connected, else the own one."""
        if self._vm_in.HasValue(context):
            return self._vm_in.Eval(context)
        return self.memory

    def _calc_candidates(self, context, output):
        mem = self.recall_memory(context)
        if mem is None or mem.nodes is None:
            output.set_value(EMPTY)
            return
        img = image_to_rgb(self.get_input_port(0).Eval(context))
        if not img.any():                      # a blank frame: nothing in view
            output.set_value(EMPTY)
            return
        output.set_value(mem.classify(img))
