# Copyright 2026 ismc_controller contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

r"""
The law a controller runs, chosen by ``controller.law``: one object, the ISMC law's outputs.

The controller node (and the ROS-free loops that stand for it) step whatever law
``ControllerParams.law`` names through :class:`NodeLaw`, which gives every law the interface
of :class:`~ismc_controller.core.control_law.IsmcController` the node was written against:
``step(pose, reference, dt, window) -> ControlOutput``, ``started``, ``reset()``,
``set_params()``, ``adjust_integral()`` and ``gain``.

======================  ==============================================================
``law``                 what runs
======================  ==============================================================
``ismc``                ``IsmcController`` on the ``controller`` table as it is (its
                        ``mode`` too: the paper's nominal runs are ``mode: nominal``)
``kanayama``            ``IsmcController`` on the same table in mode ``nominal``
                        (Kanayama's law, the corrected (36)): bit-identical to
                        ``law: ismc, mode: nominal``
``pure_pursuit``,       the peer law of :mod:`.peer_laws`, on its own table (the node's
``regulated_pure_``     ``pure_pursuit.*``, ``regulated_pure_pursuit.*``, ``mppi.*``
``pursuit``, ``mppi``   parameters); ``mppi`` draws its noise from
                        ``np.random.default_rng(mppi.seed)`` (a reset does not reseed)
======================  ==============================================================

A peer law's :class:`~ismc_controller.core.control_law.ControlOutput` carries its command,
the tracking error (30) of the step, and zeros for uc, udisc and s (the ISMC law's internals,
which it does not have): the published internals of such a run are zero, and the sliding
health and the surface guard (ISMC only) stay off.  The peers read the path ahead from the
``window`` argument (:class:`~ismc_controller.core.law_interface.ReferenceWindow`); without
one they see the present sample's own arc (:func:`~ismc_controller.core.law_interface.as_window`).

**The law is fixed for the life of a controller**: :meth:`NodeLaw.set_params` with another
``law`` raises (the node declares ``law`` read-only, so a run-time change is refused before
it gets here).  Switching a law mid-run would hand the new law a robot it did not start
(ISMC's s(t0) = 0 and integral, MPPI's warm-started sequence): the command would jump.  A new
law is a new controller: restart the node.

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping, Optional, Tuple

from ismc_controller.core.control_law import (ControllerParams, ControlOutput, IsmcController,
                                              tracking_error)
from ismc_controller.core.law_interface import ReferenceWindow
from ismc_controller.core.parameters import ParameterError, validate
from ismc_controller.core.peer_laws import LAWS, make_law, PARAMETER_TABLES
from ismc_controller.core.trajectories import ReferenceSample
import numpy as np

Vector2 = Tuple[float, float]
Vector3 = Tuple[float, float, float]

#: The laws that run on the ``controller`` table (IsmcController).
CONTROLLER_LAWS = ('ismc', 'kanayama')
#: The laws that read the path ahead (a ``reference_path`` in the node).
LOOK_AHEAD_LAWS = tuple(name for name in LAWS if name not in CONTROLLER_LAWS)
_ZERO = (0.0, 0.0)


def controller_table(params: ControllerParams) -> ControllerParams:
    """Return the table ``IsmcController`` runs for a ``controller`` table (kanayama: nominal)."""
    return dataclasses.replace(params, mode='nominal') if params.law == 'kanayama' else params


class NodeLaw:
    """The law ``controller.law`` names, behind ``IsmcController``'s interface (module doc)."""

    def __init__(self, params: ControllerParams,
                 peer_tables: Optional[Mapping[str, Any]] = None) -> None:
        """
        Build the law.

        :param params: the ``controller`` table (its ``law`` chooses).
        :param peer_tables: law name → its parameter table (``pure_pursuit``,
            ``regulated_pure_pursuit``, ``mppi``); a missing one takes its defaults.
        :raises ParameterError: if a table is invalid (the message names the field).
        """
        problems = validate(params)
        if problems:
            raise ParameterError(problems, 'controller parameters')
        self.name: str = params.law
        self._params = params
        self._peer = None
        self._controller: Optional[IsmcController] = None
        if self.name in CONTROLLER_LAWS:
            self._controller = IsmcController(controller_table(params))
        else:
            table = (peer_tables or {}).get(self.name, PARAMETER_TABLES[self.name]())
            rng = np.random.default_rng(table.seed) if self.name == 'mppi' else None
            self._peer = make_law(self.name, table, rng=rng)
            self.peer_params = table
        self._started = False

    @property
    def params(self) -> ControllerParams:
        """Return the ``controller`` table in force."""
        return self._params

    @property
    def sliding(self) -> bool:
        """Return True if the law has a sliding surface (ISMC in mode ismc)."""
        return self.name == 'ismc' and self._params.mode == 'ismc'

    @property
    def looks_ahead(self) -> bool:
        """Return True if the law reads the path ahead (it needs a ``window``)."""
        return self._peer is not None

    @property
    def started(self) -> bool:
        """Return True once a step has set t0 (and until the next reset)."""
        if self._controller is not None:
            return self._controller.started
        return self._started

    @property
    def gain(self) -> Vector2:
        """Return the ISMC switching gain in force (zeros for a law without one)."""
        return self._controller.gain if self._controller is not None else _ZERO

    def set_params(self, params: ControllerParams) -> None:
        """
        Replace the ``controller`` table (the ISMC law's state is kept).

        :param params: the new table.
        :raises ParameterError: if invalid, or if it names another law (module docstring);
            nothing changes then.
        """
        if params.law != self.name:
            raise ParameterError([f'law: {params.law!r}: the law is fixed at start (this '
                                  f'controller runs {self.name!r}); restart the node to '
                                  'change it'], 'controller parameters')
        if self._controller is not None:
            self._controller.set_params(controller_table(params))
        else:
            problems = validate(params)
            if problems:
                raise ParameterError(problems, 'controller parameters')
        self._params = params

    def reset(self) -> None:
        """Forget the law's state; the next step is a new t0."""
        if self._controller is not None:
            self._controller.reset()
        else:
            self._peer.reset()
        self._started = False

    def adjust_integral(self, delta: Vector2) -> None:
        """Correct the ISMC integral (real time); a law without one ignores it."""
        if self._controller is not None:
            self._controller.adjust_integral(delta)

    def step(self, pose: Vector3, reference: ReferenceSample, dt: float,
             window: Optional[ReferenceWindow] = None) -> ControlOutput:
        """
        Compute the command for one sample.

        :param pose: measured (x [m], y [m], θ [rad]).
        :param reference: the reference at the step (what the ISMC law reads).
        :param dt: time since the previous step [s]; ignored on the first step after a reset.
        :param window: the reference ahead (look-ahead laws); None: the sample's own arc.
        :return: the command and the internals (zeros where the law has none).
        :raises ValueError: for unusable inputs; the law is then as it was.
        """
        if self._controller is not None:
            return self._controller.step(pose, reference, dt)
        out = self._peer.step(pose, window if window is not None else reference,
                              dt if self._started else 0.0)
        self._started = True
        return ControlOutput(out.v, out.w, _ZERO, _ZERO, _ZERO,
                             tracking_error(pose, reference), False)
