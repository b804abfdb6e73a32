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

"""
The registry of tracking laws: the ISMC law and its peers, one interface, chosen by name.

Every law is built by :func:`make_law` and stepped as
``law.step(pose, reference, dt) -> LawOutput(v, w, detail)`` with ``reference`` a
:class:`~ismc_controller.core.law_interface.ReferenceWindow` (or a bare
:class:`~ismc_controller.core.trajectories.ReferenceSample`), ``law.reset()`` when the loop
breaks.  The names are fixed (checks outside the test suite use them):

==========================  ==========================================  ====================
name                        law (module with its equations)             parameter table
==========================  ==========================================  ====================
``ismc``                    Bessas et al. 2016, uc + udisc (11)         ``ControllerParams``
                            (:mod:`.control_law`)                       (mode ``ismc``)
``kanayama``                the corrected nominal law (36) alone, i.e.  ``ControllerParams``
                            Kanayama's law (:mod:`.control_law`,        (mode ``nominal``)
                            ``nominal_control`` via the ``nominal``
                            mode of ``IsmcController``)
``pure_pursuit``            Coulter 1992 (:mod:`.pure_pursuit`)         ``PurePursuitParams``
``regulated_pure_pursuit``  Nav2 Jazzy RPP (:mod:`.regulated_pure_      ``RegulatedPure-
                            pursuit`)                                   PursuitParams``
``mppi``                    Nav2 Jazzy MPPI (:mod:`.mppi`)              ``MppiParams``
==========================  ==========================================  ====================

The ISMC and Kanayama laws read only the reference's present sample; their ``detail`` is the
:class:`~ismc_controller.core.control_law.ControlOutput` of the step.  The mode of a
``ControllerParams`` given to them must match the name (a table saying ``nominal`` handed to
``ismc`` is refused, not silently overridden).

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping, Optional, Tuple, Union

from ismc_controller.core.control_law import ControllerParams, IsmcController
from ismc_controller.core.law_interface import (as_window, check_step, LawOutput,
                                                ReferenceWindow)
from ismc_controller.core.mppi import Mppi, MppiParams
from ismc_controller.core.parameters import from_mapping, ParameterError
from ismc_controller.core.pure_pursuit import PurePursuit, PurePursuitParams
from ismc_controller.core.regulated_pure_pursuit import (RegulatedPurePursuit,
                                                         RegulatedPurePursuitParams)
from ismc_controller.core.trajectories import ReferenceSample
import numpy as np

Vector3 = Tuple[float, float, float]


class _ControllerLaw:
    """An ``IsmcController`` in one fixed mode, behind the common interface."""

    mode = ''

    def __init__(self, params: Optional[ControllerParams] = None) -> None:
        params = params if params is not None else ControllerParams(mode=self.mode)
        if not isinstance(params, ControllerParams):
            raise ParameterError([f'expected ControllerParams, got {type(params).__name__}'],
                                 f'{self.name} parameters')
        if params.mode != self.mode:
            raise ParameterError([f"mode: the {self.name} law runs mode '{self.mode}', the "
                                  f"table says '{params.mode}'"], f'{self.name} parameters')
        self.controller = IsmcController(params)
        self._last: Optional[LawOutput] = None

    @property
    def params(self) -> ControllerParams:
        """Return the parameters in force."""
        return self.controller.params

    def reset(self) -> None:
        """Reset the controller (surface, integral, filter, last command)."""
        self.controller.reset()
        self._last = None

    def step(self, pose: Vector3, reference: Union[ReferenceWindow, ReferenceSample],
             dt: float) -> LawOutput:
        """
        Step the controller on the reference's present sample.

        :param pose: measured (x [m], y [m], θ [rad]).
        :param reference: a ReferenceWindow or a ReferenceSample.
        :param dt: [s]; 0 repeats the last output.
        :return: (v, w, ControlOutput).
        :raises ValueError: if dt < 0 or an input is not finite.
        """
        check_step(pose, dt)
        if dt == 0.0 and self._last is not None:
            return self._last
        sample = reference if isinstance(reference, ReferenceSample) \
            else as_window(reference).current
        output = self.controller.step(pose, sample, dt)
        self._last = LawOutput(output.v, output.w, output)
        return self._last


class IsmcLaw(_ControllerLaw):
    """The paper's ISMC law, u = uc + udisc (:mod:`ismc_controller.core.control_law`)."""

    name = 'ismc'
    mode = 'ismc'


class KanayamaLaw(_ControllerLaw):
    """Kanayama's law: the corrected nominal law (36) alone, ``IsmcController``'s nominal mode."""

    name = 'kanayama'
    mode = 'nominal'


LAWS = {
    'ismc': IsmcLaw,
    'kanayama': KanayamaLaw,
    'pure_pursuit': PurePursuit,
    'regulated_pure_pursuit': RegulatedPurePursuit,
    'mppi': Mppi,
}
"""Law name → class; the names are fixed."""

PARAMETER_TABLES = {
    'ismc': ControllerParams,
    'kanayama': ControllerParams,
    'pure_pursuit': PurePursuitParams,
    'regulated_pure_pursuit': RegulatedPurePursuitParams,
    'mppi': MppiParams,
}
"""Law name → its parameter table (a frozen dataclass of :mod:`.parameters` specs)."""


def default_params(name: str) -> Any:
    """
    Return a law's default parameter table.

    :param name: a key of :data:`LAWS`.
    :return: the table's defaults (for ``kanayama``, mode ``nominal``).
    :raises ValueError: for an unknown name, listing the valid ones.
    """
    table = PARAMETER_TABLES.get(name)
    if table is None:
        raise ValueError(f'unknown law {name!r}; valid laws: {", ".join(LAWS)}')
    return ControllerParams(mode='nominal') if name == 'kanayama' else table()


def make_law(name: str, params: Union[None, Mapping[str, Any], Any] = None, *,
             rng: Optional[np.random.Generator] = None):
    """
    Build a law by name.

    :param name: one of :data:`LAWS` (``ismc``, ``kanayama``, ``pure_pursuit``,
        ``regulated_pure_pursuit``, ``mppi``).
    :param params: None (defaults), the law's parameter table, or a mapping of its fields
        (over the defaults; unknown keys and out-of-range values refused with the reason).
    :param rng: ``np.random.default_rng(seed)``; required by ``mppi``, refused by the others
        (they are deterministic).
    :return: the law, with ``step(pose, reference, dt)`` and ``reset()``.
    :raises ValueError: for an unknown name (listing the valid ones) or an rng where none
        belongs or missing.
    :raises ParameterError: for a bad parameter (the message gives the valid range/choices).
    """
    base = default_params(name)
    if params is None:
        params = base
    elif isinstance(params, Mapping):
        params = from_mapping(type(base), dict(params), base=base, what=f'{name} parameters')
    elif dataclasses.is_dataclass(params) and not isinstance(params, type):
        pass  # the law checks the type and the values
    else:
        raise ParameterError([f'expected a {type(base).__name__} or a mapping, got '
                              f'{type(params).__name__}'], f'{name} parameters')
    if name == 'mppi':
        if rng is None:
            raise ValueError('mppi needs rng=np.random.default_rng(seed)')
        return Mppi(params, rng=rng)
    if rng is not None:
        raise ValueError(f'the {name} law is deterministic: it takes no rng')
    return LAWS[name](params)
