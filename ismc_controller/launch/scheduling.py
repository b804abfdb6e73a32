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
Real-time scheduling (Linux ``SCHED_FIFO``) for the processes of a real-time run.

Why: on a shared 2-core machine, a real-time loop at the normal priority competes with every
other process; measured here with a load average of 8–10 from other work, case (b) at 200 Hz
reached 110–190 Hz with 38–69 % of the periods within 10 % (RMS 9–270 mm), and with the nodes
under ``SCHED_FIFO`` the same hour 199–200 Hz, 98–100 % within 10 %, 5.8 mm.  A robot's
control loop runs so (ros2_control's controller manager asks for ``SCHED_FIFO`` too).

The priorities, from a base P (``ismc_run --rt-priority P``): the plant and the controller P
(the loop), the reference publisher P − 1.  The run's monitor and the recorder stay on the
normal scheduler (at nice −10 where permitted), as a robot runs its recorder.  Both choices
were measured on this 2-core machine at 500 Hz (CPU of the loop alone: controller 82 %,
plant 47 %, reference 22 %; the monitor 34 %): with the observers under SCHED_FIFO 1 they
kept every sample under a foreign load, but their backlog used up the kernel's real-time
budget (``sched_rt_runtime_us``, 95 % of each second) and the throttling then stopped *every*
real-time thread for the rest of the second — 52–80 ms stalls of the plant, each a loss of
sliding (max|s| 0.08–0.12).  On the normal scheduler they cannot stall the loop; under a heavy
foreign load (a load average of 15 here) they lose samples instead, which the run reports
(``samples``, ``ismc_check``'s message counts) — the loop's data is what a robot cannot lose.
Threads inherit the policy of the thread that creates them: a node process switches all its
threads once its node is built (:func:`node_start`), all but DDS's retrying one, and the
threads it starts later follow.  Lock-step runs never use it: they run as fast as they can,
and a busy loop under ``SCHED_FIFO`` would starve everything else.

Permission: root, ``CAP_SYS_NICE`` or an ``rtprio`` limit (``/etc/security/limits.conf``,
``@realtime - rtprio 98``, as the ros2_control real-time guide sets it).  Without it
:func:`permitted` says why and the run uses the normal scheduler (and says so).
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import threading
from typing import Callable, Dict, Optional, Tuple

from ismc_controller.system import contract

#: Priority offsets from the base, per role (the loop's periodic processes).
#: The link relay (a degraded network between plant and controller) is part of the loop.
OFFSETS: Dict[str, int] = {'sim_plant': 0, 'ismc_controller': 0, 'link_relay': 0,
                           'reference_publisher': -1}
#: Roles with deep queues (the monitor, the recorder): the normal scheduler at this nice.
BACKGROUND_NICE = -10
#: The base used when ``--rt-priority auto`` finds it permitted.
DEFAULT_PRIORITY = 20
MAX_PRIORITY = 98


def priority_for(role: str, base: int) -> int:
    """
    Return the SCHED_FIFO priority of a role (1 … 98).

    :return: 0 if base is 0 (off); −1 for a role off the loop (monitor, recorder): the
        normal scheduler at :data:`BACKGROUND_NICE`.
    """
    if base <= 0:
        return 0
    if role not in OFFSETS:
        return -1
    return max(1, min(MAX_PRIORITY, base + OFFSETS[role]))


def _background() -> None:
    try:
        os.setpriority(os.PRIO_PROCESS, 0, BACKGROUND_NICE)
    except OSError:
        pass  # not permitted: the normal nice value


def permitted(priority: int = 1) -> Optional[str]:
    """
    Tell whether this process may switch a thread to SCHED_FIFO at ``priority``.

    Tried on a throwaway thread (the policy is per thread on Linux), so nothing else changes.

    :return: None if it may, else the reason.
    """
    if not hasattr(os, 'sched_setscheduler'):
        return 'this platform has no sched_setscheduler'
    outcome: Dict[str, Optional[str]] = {'error': None}

    def attempt() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as exc:
            outcome['error'] = (f'SCHED_FIFO {priority} not permitted ({exc.strerror}; needs '
                                'root, CAP_SYS_NICE or an rtprio limit)')

    thread = threading.Thread(target=attempt, name='rt-probe')
    thread.start()
    thread.join()
    return outcome['error']


def preexec(priority: int) -> Optional[Callable[[], None]]:
    """Return a ``preexec_fn`` for :func:`priority_for`'s value (None if 0)."""
    if priority == 0:
        return None
    if priority < 0:
        return _background

    def switch() -> None:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    return switch


#: What a node process reads to switch itself to SCHED_FIFO once its node is built.
FIFO_REQUEST = contract.FIFO_REQUEST


def node_start(env: Optional[dict], priority: int) -> tuple:
    """
    Return the ``env`` and ``preexec_fn`` that start a node process at a priority.

    A node process (one that spins through ``node_main.run_node``) starts on the normal
    scheduler and switches to ``SCHED_FIFO`` once its node is built: the environment asks
    (:data:`FIFO_REQUEST`).  Started under ``SCHED_FIFO`` (``preexec_fn``, as before, and as
    ``ISMC_FIFO_AT_EXEC=1`` still does, to measure the difference), its second of imports and
    construction ran at the loop's priority beside the loops of robots already running.
    Other priorities (0, the background nice) are applied at exec, as :func:`preexec` does.

    :param env: the process's environment (None: this process's).
    :param priority: :func:`priority_for`'s value.
    :return: (env, preexec_fn) for :class:`subprocess.Popen`.
    """
    base = dict(os.environ if env is None else env)
    base.pop(FIFO_REQUEST, None)
    if priority <= 0 or base.get('ISMC_FIFO_AT_EXEC') == '1':
        return base, preexec(priority)
    base[FIFO_REQUEST] = str(priority)
    return base, None


@contextlib.contextmanager
def this_thread(priority: int):
    """Run the block at :func:`priority_for`'s value (threads started in it inherit it)."""
    if priority == 0:
        yield
        return
    if priority < 0:
        previous = os.getpriority(os.PRIO_PROCESS, 0)
        _background()
        try:
            yield
        finally:
            try:
                os.setpriority(os.PRIO_PROCESS, 0, previous)
            except OSError:
                pass
        return
    previous = (os.sched_getscheduler(0), os.sched_getparam(0))
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    try:
        yield
    finally:
        os.sched_setscheduler(0, previous[0], previous[1])


def resolve(request: str, real_time: bool) -> tuple:
    """
    Turn ``--rt-priority`` into a base priority and a line for the run's report.

    :param request: ``auto`` (DEFAULT_PRIORITY if permitted, else off), ``0``/``off``, or
        a number 1 … 98 (an error if not permitted).
    :param real_time: lock-step runs never use real-time scheduling.
    :return: (base, message).
    :raises ValueError: on a bad request, or an explicit priority that is not permitted.
    """
    text = str(request).strip().lower()
    if not real_time or text in ('0', 'off'):
        return 0, 'scheduling: normal' + ('' if real_time else ' (lock-step)')
    if text == 'auto':
        base = DEFAULT_PRIORITY
    else:
        try:
            base = int(text)
        except ValueError:
            raise ValueError(f'--rt-priority must be auto, off or 1…{MAX_PRIORITY}, '
                             f'got {request!r}') from None
        if not 1 <= base <= MAX_PRIORITY:
            raise ValueError(f'--rt-priority must be auto, off or 1…{MAX_PRIORITY}, '
                             f'got {request!r}')
    reason = permitted(base)
    if reason is not None:
        if text == 'auto':
            return 0, (f'scheduling: normal — {reason}; the rate may not be held on a loaded '
                       'machine (see the README, Real time)')
        raise ValueError(reason)
    return base, (f'scheduling: SCHED_FIFO, priority {priority_for("sim_plant", base)} plant '
                  f'and controller, {priority_for("reference_publisher", base)} reference; '
                  f'monitor and recorder normal (nice {BACKGROUND_NICE})')


# ---------------------------------------------------------------------- the hypervisor's share
def cpu_counters(stat: Optional[str] = None) -> Optional[Tuple[int, int]]:
    """
    Return (steal, total) jiffies of all CPUs from ``/proc/stat`` (None where unreadable).

    Steal is the time the hypervisor gave this VM's virtual CPUs to someone else; no priority
    inside the guest gets it back.  On this machine (a Firecracker VM) 0-40 %, changing from
    minute to minute; the slow mode of the cross-process lock-step rate follows it
    (:func:`~ismc_controller.bench.suite.lockstep_modes_figure`), and a real-time run's
    ``steal_percent`` (over its stepping, :class:`~ismc_controller.launch.runner.Timeline`)
    says whether the machine gave its loop the CPU.

    :param stat: the text of ``/proc/stat`` (None: read it).
    """
    try:
        text = stat if stat is not None else pathlib.Path('/proc/stat').read_text()
        words = text.splitlines()[0].split()
        fields = [int(v) for v in words[1:]]
    except (OSError, ValueError, IndexError):
        return None
    if words[0] != 'cpu' or len(fields) < 4:
        return None
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def steal_percent(before, after) -> Optional[float]:
    """Return the share of CPU time stolen between two :func:`cpu_counters` readings [%]."""
    if before is None or after is None or after[1] <= before[1]:
        return None
    return 100.0 * (after[0] - before[0]) / (after[1] - before[1])
