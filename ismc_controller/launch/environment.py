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
The environment of a run's processes: loopback discovery, the domain, the Fast DDS profile.

:data:`DISCOVERY_VARIABLE` is the one name of ``ROS_AUTOMATIC_DISCOVERY_RANGE`` in the
package: every library function that starts DDS participants refuses to run without it
(:func:`require_discovery_range`), so no traffic leaves the machine by accident.
"""

from __future__ import annotations

import os
import pathlib
from typing import Dict, Optional

from ismc_controller.system import contract


DISCOVERY_VARIABLE = contract.DISCOVERY_VARIABLE


#: The Fast DDS profile of the processes started here (a 100-ms heartbeat: the file says why).
FASTDDS_PROFILES = pathlib.Path(__file__).resolve().parents[1] / 'ros' / 'fastdds_profiles.xml'


#: The same with LOCALHOST discovery, and first announcements to 120 participants of this host
#: instead of rmw_fastrtps's 32, so that a fleet of more than ~10 robots discovers itself.
FASTDDS_LOCALHOST_PROFILES = FASTDDS_PROFILES.with_name('fastdds_localhost.xml')


PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


#: The highest domain whose 120 participants' discovery ports stay below 65536 (7410 + 250 d
#: + 2 × 119); Fast DDS exits on a higher port, so above it the 32-participant default stays.
LOCALHOST_PROFILE_MAX_DOMAIN = 231


def is_package_profile(path: str) -> bool:
    """Tell whether a profiles file is one of this package's (installed or in the source)."""
    candidate = pathlib.Path(path)
    return candidate.name in (FASTDDS_PROFILES.name, FASTDDS_LOCALHOST_PROFILES.name) \
        and candidate.parent.name == 'ros' and candidate.parent.parent.name == 'ismc_controller'


def ros_environment(domain_id: Optional[int] = None) -> Dict[str, str]:
    """
    Return a copy of os.environ for the processes of a run.

    LOCALHOST discovery unless set, the domain if given, and the package's Fast DDS profile
    when the RMW is Fast DDS and the caller chose no profiles file of their own (one of the
    package's, adopted from a parent, is chosen again): :data:`FASTDDS_LOCALHOST_PROFILES`
    with LOCALHOST discovery, no static peers, on a domain up to
    :data:`LOCALHOST_PROFILE_MAX_DOMAIN`, else :data:`FASTDDS_PROFILES`.
    """
    env = dict(os.environ)
    env.setdefault(DISCOVERY_VARIABLE, 'LOCALHOST')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    fast_dds = env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp').startswith('rmw_fastrtps')
    # A profile of ours in the environment was adopted from a parent (adopt_profile), not
    # chosen: it is chosen again for these settings (a parent on LOCALHOST, its child on
    # another host by static peers).  Anyone else's stays.
    chosen = [name for name in PROFILE_VARIABLES if env.get(name)]
    if fast_dds and all(is_package_profile(env[name]) for name in chosen):
        for name in chosen:
            del env[name]
        profile = FASTDDS_PROFILES
        try:
            domain = int(env.get('ROS_DOMAIN_ID') or 0)
        except ValueError:
            domain = LOCALHOST_PROFILE_MAX_DOMAIN + 1  # rcl will say what is wrong with it
        # The localhost profile puts the topics on 127.0.0.1 (fastdds_localhost.xml, 4): for
        # one host only, so not with static peers (other hosts).
        if env[DISCOVERY_VARIABLE] == 'LOCALHOST' and domain <= LOCALHOST_PROFILE_MAX_DOMAIN \
                and not env.get('ROS_STATIC_PEERS', '').strip():
            profile = FASTDDS_LOCALHOST_PROFILES
        if profile.is_file():
            env[PROFILE_VARIABLES[0]] = str(profile)
    return env


def require_discovery_range() -> None:
    if not os.environ.get(DISCOVERY_VARIABLE):
        raise RuntimeError(f'{DISCOVERY_VARIABLE} is not set: DDS would discover beyond this '
                           'machine; set it (LOCALHOST on one machine; `ismc_run` and `make` '
                           'do)')


def adopt_profile() -> Optional[str]:
    """
    Give this process the Fast DDS profile its run's processes get (:func:`ros_environment`).

    The run's own participant (its monitor, the in-process nodes) is one of the run's
    participants: with Fast DDS's default of 5 first announcements 100 ms apart, a node
    process that became ready after them found this one only at its periodic announcement,
    3 s later — ``ismc_run`` waited 3 s for its monitor to match the peers and ~3 s more for
    the plant (a 10-s lock-step run: 9.9–10.8 s of wall time; 4.8–5.6 s with the profile here
    too, measured in the same hour).  Fast DDS reads the variable when the process creates its
    first participant, so call this before that; a profile the caller chose is left alone.

    :return: the profiles file now in force through the environment, or None.
    """
    if not any(os.environ.get(name) for name in PROFILE_VARIABLES):
        chosen = ros_environment().get(PROFILE_VARIABLES[0])
        if chosen:
            os.environ[PROFILE_VARIABLES[0]] = chosen
    return next((os.environ[name] for name in PROFILE_VARIABLES if os.environ.get(name)), None)


def private_context(domain_id: Optional[int] = None):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    adopt_profile()
    context = rclpy.Context()
    init_kwargs = {'domain_id': domain_id} if domain_id is not None else {}
    # Ctrl-C must reach the caller as KeyboardInterrupt, with the context still valid.
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO, **init_kwargs)
    return context
