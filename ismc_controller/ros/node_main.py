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
The standard ``main()`` of a node: spin, Ctrl-C and SIGTERM, a clean shutdown.

Also :func:`wait_for_acknowledgements`, which a process calls before it exits so that a reader
that was behind (a recorder) still gets the last samples.
"""

from __future__ import annotations

import gc
import os
import sys
import textwrap
import threading
from typing import Callable, Optional, Sequence

from ismc_controller.system import contract
from rclpy.node import Node

#: What every node executable's exit status means (``run_node``'s return value).
NODE_EXIT_CODES = ('exit status: 0 stopped by Ctrl-C/SIGTERM (or the run ended); 1 could not '
                   'start (a bad parameter, says which)')


def help_requested(args: Optional[Sequence[str]]) -> bool:
    """
    Tell whether ``-h``/``--help`` was given before any ``--ros-args``.

    :param args: the command line as ``rclpy.init`` takes it (program name first), or None
        for ``sys.argv``.
    """
    argv = list(sys.argv if args is None else args)[1:]
    if '--ros-args' in argv:
        argv = argv[:argv.index('--ros-args')]
    return '-h' in argv or '--help' in argv


def node_help(node: str, description: str, exit_codes: str = NODE_EXIT_CODES) -> str:
    """
    Write the ``--help`` of one of the loop's node executables from its parameter tables.

    :param node: ``ismc_controller``, ``sim_plant`` or ``reference_publisher`` (the registry).
    :param description: what the executable does.
    :param exit_codes: the exit status line.
    :return: usage, description, every parameter (default, unit, range, meaning), the
        topics it publishes, the exit status.
    """
    from ismc_controller.core.parameters import specs
    from ismc_controller.system import contract
    from ismc_controller.system.registry import node_tables
    wrap = textwrap.TextWrapper(width=96, initial_indent='      ', subsequent_indent='      ')
    lines = [f'usage: ros2 run ismc_controller {node} [--ros-args [-p NAME:=VALUE ...] '
             '[--params-file FILE] [-r FROM:=TO ...]]', '',
             *textwrap.wrap(description, 96), '',
             'parameters (ROS parameters: -p NAME:=VALUE, or a --params-file as in config/):']
    for role in node_tables(node):
        for field in specs(role.table):
            unit = f' [{field.unit}]' if field.unit else ''
            bounds = ''
            if field.choices:
                bounds = ', one of ' + ', '.join(map(str, field.choices))
            elif field.minimum is not None or field.maximum is not None:
                bounds = f', in [{field.minimum}, {field.maximum}]'
            lines.append(f'  {role.prefix}{field.ros_name} (default {field.default!r}{unit}'
                         f'{bounds}{"" if role.dynamic else ", read-only"})')
            lines.extend(wrap.wrap(field.description))
    published = [name for name, topic in contract.TOPICS.items() if topic.publisher == node]
    if published:
        lines += ['', 'publishes: ' + ', '.join(published) + ' (and /diagnostics); names are '
                  'relative: -r __ns:=/robot1 moves them']
    lines += ['', exit_codes, '']
    return '\n'.join(lines)


#: Fast DDS threads that retry in a loop without blocking: the flow controller's asynchronous
#: sender (``dds.asyn.<n>.<m>``), which sends what a synchronous publish could not.
RETRY_THREADS = ('dds.asyn',)


def demote_retry_threads(prefixes: Sequence[str] = RETRY_THREADS) -> list:
    """
    Move DDS's retrying threads to the normal scheduler when this thread runs under SCHED_FIFO.

    A real-time run starts each node under ``SCHED_FIFO`` (``launch/scheduling.py``) and DDS's
    threads inherit it.  Measured with 8 real-time robots on 2 cores (24 node processes):
    the reference publishers' ``dds.asyn.0.0`` threads took 77–91 % of a core each for
    minutes (``perf``: ``FlowControllerImpl<SyncPublishMode>::run`` around a failing
    ``pthread_mutex_trylock`` of the writer), and the run's observers got nothing.  Read as: the
    thread retries until it gets the writer's lock; the thread that holds it (the node's main
    thread, the same priority) waits behind it for the CPU, and SCHED_FIFO does not preempt
    a thread for one of its own priority.  On the normal scheduler the retry gives way to the
    node, which finishes its publish.  One priority below the node was tried too: the plants'
    ``dds.asyn.0.0`` then spun at 83 % of a core at that priority and starved every lower
    one (the reference publishers, the observers).  Solo at 200 Hz the loop did not tell the
    two apart: RMS 3.3–5.2 mm in 8 runs left alone, 4.6–5.1 mm in 8 moved (and once 13.4 mm).
    The loop's own threads — the main thread,
    the event thread (heartbeats) and the receive threads — keep the node's priority.

    ``ISMC_DEMOTE_DDS_RETRY=0`` in the environment leaves them (to measure the difference).

    :return: the names of the threads moved (none if this thread is not under SCHED_FIFO/RR,
        or the platform has no ``/proc/self/task``).
    """
    if os.environ.get('ISMC_DEMOTE_DDS_RETRY', '1') == '0':
        return []
    try:
        if os.sched_getscheduler(0) not in (os.SCHED_FIFO, os.SCHED_RR):
            return []
    except AttributeError:
        return []
    moved = []
    for tid, name in _other_threads():
        if name.startswith(tuple(prefixes)):
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                continue  # the thread is gone, or not ours to change
            moved.append(name)
    return moved


def _other_threads() -> list:
    """Return (thread id, name) of each thread of this process but the caller (none: no /proc)."""
    try:
        tasks = os.listdir('/proc/self/task')
    except OSError:
        return []
    threads = []
    for tid in tasks:
        if int(tid) == threading.get_native_id():
            continue
        try:
            with open(f'/proc/self/task/{tid}/comm', encoding='utf-8') as handle:
                threads.append((int(tid), handle.read().strip()))
        except OSError:
            continue  # the thread is gone
    return threads


#: The environment variable by which a launcher asks for SCHED_FIFO (:func:`enter_requested_fifo`).
FIFO_REQUEST = contract.FIFO_REQUEST


def enter_requested_fifo(prefixes: Sequence[str] = RETRY_THREADS) -> Optional[tuple]:
    """
    Switch this process's threads to the ``SCHED_FIFO`` priority ``$ISMC_SCHED_FIFO`` asks for.

    Called once the node is built, so that a process's start-up — about a second of imports,
    ``rclpy.init`` and the node's construction — runs on the normal scheduler, beside a robot
    whose loop is already running at that priority, instead of taking the CPU from it.
    Every thread that exists then is moved (the main thread; DDS's event and receive threads),
    except DDS's retrying threads (:func:`demote_retry_threads` says why), which stay on the
    normal scheduler; threads started later inherit their creator's policy.

    :return: None if nothing was asked; else (priority, threads moved, threads left).
    :raises ValueError: if the request is not a priority 1 … 99.
    :raises PermissionError: if this process may not use SCHED_FIFO.
    """
    text = os.environ.get(FIFO_REQUEST, '').strip()
    if not text or text == '0':
        return None
    if not text.isdigit() or not 1 <= int(text) <= 99:
        raise ValueError(f'{FIFO_REQUEST}={text!r}: a SCHED_FIFO priority is 1 … 99')
    priority = int(text)
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))   # the main thread
    moved, left = ['main'], []
    for tid, name in _other_threads():
        if name.startswith(tuple(prefixes)):
            left.append(name)
            continue
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except OSError:
            continue  # the thread is gone
        moved.append(name)
    return priority, moved, left


#: Every this many spin chunks (1 s) a real-time node moves DDS's retrying threads back to the
#: normal scheduler if they are under SCHED_FIFO again (:func:`demote_retry_threads`).
RETRY_CHECK_CHUNKS = 20
#: How long one :func:`spin_for` of a node's main loop lasts [s]: how late the loop notices
#: Ctrl-C or the end of the run (a plant's ``until``).
SPIN_CHUNK = 0.05


def spin_for(executor, seconds: float, *, bound: Optional['SpinBound'] = None) -> None:
    """
    Dispatch callbacks for ``seconds`` without coming back to Python between them.

    ``spin_once`` returns after each callback; measured here (rclpy 7.1.6, EventsExecutor, a
    1 kHz timer with an empty callback) a loop of ``spin_once`` calls took 12 % of a core and
    ``spin_until_future_complete`` with a timeout 4 %: about 80 µs per callback, paid by
    every message and tick of the loop.  The future never completes (a new one per call:
    each call adds a done-callback to it), unless ``bound`` completes it.

    :param bound: return after about ``seconds`` even if callbacks never pause
        (:class:`SpinBound`).  The EventsExecutor checks the timeout only when its queue runs
        empty: with events always waiting (16 lock-step robots in one executor, or two nodes
        ping-ponging) one call did not return for the whole run, so a run's progress,
        first-sample time and timeout went unseen (a 16-robot fleet in one process printed
        "16016 steps in 0.0 s wall").  Only the run's own loop (``launch``) needs it, where a
        whole run may share one executor; a node's main loop empties its queue between steps.
    """
    from rclpy.task import Future
    future = Future()
    if bound is not None:
        bound.future = future
    executor.spin_until_future_complete(future, timeout_sec=seconds)


class SpinBound:
    """
    What makes :func:`spin_for` return on time under traffic that never pauses.

    A steady-clock rclpy timer on ``node`` (a node of the executor) completes the future of
    the call in progress at each tick: the executor runs the tick in turn with the traffic
    and sees the future done after it.  So a call lasts at most about one ``period``, however
    busy the queue.  A first version started a ``threading.Timer`` per call instead: in a
    1 kHz lock-step run in one process that cost 3.7 % of the run loop's samples in
    ``Thread.start`` and 3 % waiting for the thread to start (py-spy, 50 threads a second),
    and one persistent Python deadline thread per process made a 2-robot real-time fleet fail
    its bounds in 7 of 15 runs against 1 of 11 (alternating; not understood).  A timer is no
    thread of Python's: the executor's own timer thread queues its tick.
    """

    def __init__(self, node: Node, period: float) -> None:
        """
        Create the timer.

        :param node: a node the executor spins (the timer is its).
        :param period: the longest a bounded call lasts under traffic [s] (wall time).
        """
        from rclpy.clock import Clock, ClockType
        self.future = None
        self._node = node
        self._timer = node.create_timer(period, self._tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _tick(self) -> None:
        future = self.future
        if future is not None and not future.done():
            future.set_result(None)

    def destroy(self) -> None:
        """Remove the timer from its node."""
        self._node.destroy_timer(self._timer)


#: The interpreter's own collection thresholds, kept by :func:`collect_due`.
GC_THRESHOLDS = gc.get_threshold()


def collect_at_safe_points() -> None:
    """
    Hand the cyclic collector's passes to the node's safe points (:func:`collect_due`).

    Automatic, a pass runs at whichever allocation crosses the threshold, often inside a
    real-time tick: measured in a 1 kHz plant process (gc callbacks, 8 s), 12 generation-0
    passes a second, median 124-162 µs, and one generation-1 pass a second, median 1.7-3 ms —
    each a period late by more than 10 % (100 µs) if it falls in a tick: up to about 1 % of
    the periods, as many as a calm bench run's late periods.  (That it lowers them was not
    shown: the VM's own floor was 4-36 % in the hours measured, see
    ``bench/graph.timer_loop``.)  Here the nodes call :func:`collect_due` once their
    output of a step is published (the plant's odometry, the controller's command, the
    reference), so a pass delays the slack after it, not the next tick; the run loop calls it
    between its spins too, so what other callbacks allocate is collected all the same.  A
    node process only (:func:`run_node`): nodes built in another process (tests, ``ismc_run
    --in-process``) call :func:`collect_due` with the collector still automatic, which then
    rarely finds a pass due.  What start-up built is frozen first
    (:func:`freeze_startup_objects`).
    """
    freeze_startup_objects()
    gc.disable()


def collect_due() -> None:
    """Run the collection the interpreter would have run by now, if any (as CPython picks)."""
    count0, count1, count2 = gc.get_count()
    threshold0, threshold1, threshold2 = GC_THRESHOLDS
    if count0 < threshold0:
        return
    if count1 + 1 < threshold1:
        gc.collect(0)
    elif count2 + 1 < threshold2:
        gc.collect(1)
    else:
        gc.collect(2)   # after freeze_startup_objects: what the run itself kept alive


def freeze_startup_objects() -> None:
    """
    Collect once, then keep what start-up built out of the cyclic collector's later passes.

    A node process holds ~50 000 objects after its imports and its node (rclpy, numpy, the
    message types); CPython's generational collector walks the survivors again in each
    older-generation pass.  Measured in a lock-step run in one process: generation-1 passes
    median 1.4 ms, up to 4.5 ms; a full one 32 ms — at 1 kHz real time any of them is a late
    period.  ``gc.freeze()`` moves everything alive now to a permanent generation (still
    freed by reference counting; only cycles among them are no longer found), so a pass walks
    what the loop itself allocated since.
    """
    gc.collect()
    gc.freeze()


def run_node(node_factory: Callable[..., Node], args=None,
             until: Optional[Callable[[Node], bool]] = None,
             help_text: Optional[Callable[[], str]] = None) -> int:
    """
    Run a node with the standard ``main()`` shape: spin, Ctrl-C, clean shutdown.

    rclpy's own signal handler would shut the context down before the node could publish its
    last (zero) command, so SIGINT and SIGTERM are handled here: while spinning they only set a
    flag that ends the spin loop (an exception raised inside a callback would be caught and
    logged by the EventsExecutor as a "FATAL Exception in callback"), before that they raise
    KeyboardInterrupt; then the node's ``on_shutdown()`` runs while the context is valid.

    :param node_factory: builds the node (called after ``rclpy.init``).
    :param args: command-line arguments for ``rclpy.init``.
    :param until: stop spinning once this returns True (the plant's end of run).
    :param help_text: builds the ``--help`` text; with ``-h``/``--help`` before any
        ``--ros-args`` it is printed and 0 returned, and no node is started.
    :return: the process exit code: 0; 1 if the node could not start (bad parameters); or
        the node's own ``exit_code`` (the plant's, when a lock-step run could not start).

    The executor is rclpy's EventsExecutor (about 4× faster than the SingleThreadedExecutor
    here; always spun with a finite timeout, as it never dispatches with None), or the
    SingleThreadedExecutor when ``ISMC_EXECUTOR=single`` or the node's ``executor_kind`` is
    ``'single'`` (the recorder with source timestamps: the EventsExecutor of rclpy 7.1.6 fails
    on callbacks that take the message info with "SystemError: null argument to internal
    routine").  It is spun in chunks (:func:`spin_for`), not one callback per call, unless the
    node's ``spin_in_chunks`` is False (the recorder: its log times follow /clock closely only
    one callback at a time).
    """
    import signal

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    if help_text is not None and help_requested(args):
        print(help_text())
        return 0
    state = {'spinning': False, 'stop': False}

    def interrupt(signum, frame):
        state['stop'] = True
        if not state['spinning']:
            raise KeyboardInterrupt

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        try:
            node = node_factory()
        except (ValueError, LookupError, ParameterException) as exc:  # bad start-up: say why
            rclpy.logging.get_logger('ismc_controller').fatal(str(exc))
            return 1
        try:
            requested = enter_requested_fifo()
        except (ValueError, OSError) as exc:   # a launcher's request that cannot be met
            node.get_logger().fatal(f'{FIFO_REQUEST}: {exc}')
            return 1
        if requested is not None:
            priority, raised, left = requested
            node.get_logger().info(
                f'SCHED_FIFO {priority} now that the node is built ({len(raised)} threads); '
                f'DDS\'s retrying {", ".join(left) or "threads"} on the normal scheduler')
        moved = demote_retry_threads() if requested is None else []   # started under FIFO
        if moved:
            node.get_logger().info(f'SCHED_FIFO, but DDS\'s retrying {", ".join(moved)} on '
                                   'the normal scheduler (a busy retry must not hold the node)')
        kind = getattr(node, 'executor_kind', os.environ.get('ISMC_EXECUTOR', 'events'))
        executor = EventsExecutor() if kind == 'events' else SingleThreadedExecutor()
        executor.add_node(node)
        collect_at_safe_points()
        state['spinning'] = True
        chunked = getattr(node, 'spin_in_chunks', True)
        real_time = requested is not None or moved
        chunks = 0
        while rclpy.ok() and not state['stop'] and (until is None or not until(node)):
            if chunked:
                spin_for(executor, SPIN_CHUNK)
            else:
                executor.spin_once(timeout_sec=SPIN_CHUNK)
            collect_due()
            chunks += 1
            if real_time and chunks % RETRY_CHECK_CHUNKS == 0:
                # A retrying thread found under SCHED_FIFO again (seen: a plant's and a
                # reference publisher's dds.asyn.0.0 at 95 % of a core each for minutes, all
                # threads FIFO, the node starved) goes back to the normal scheduler.
                demote_retry_threads()
        if state['stop']:
            # A recorder drains what is still queued before it finishes its file.
            drain = getattr(node, 'drain_on_shutdown', None)
            if drain is not None and rclpy.ok():
                drain_until_quiet(executor, drain, getattr(node, 'publishers_left', None))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        gc.enable()
        state['spinning'] = False
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            try:
                node.on_shutdown()
                wait_for_acknowledgements(node)
            except Exception as exc:  # noqa: BLE001 - report, but still shut down cleanly
                node.get_logger().error(f'shutdown action failed: {exc}')
            node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, 'exit_code', 0) or 0) if node is not None else 0


def exit_process(code: int) -> None:
    """
    End a node's process once its ``main()`` has returned: without the interpreter's teardown.

    By then :func:`run_node` has done the ROS teardown: the last command sent and
    acknowledged, the node destroyed, the context shut down (its DDS participant gone, its
    disposal sent to the others) and rcl's logging finished.  What the normal exit adds is
    ~0.2 s of nothing (measured with strace: 75 ms finalising the modules, then a 100-ms
    sleep in a static destructor of the DDS libraries), paid by every node that ``ismc_run``
    stops, twice in a row (the nodes, then the recorder).  Used by the node modules'
    ``__main__`` (``python -m``, as ``ismc_run`` starts them) and by ``ismc_run`` itself; the
    nodes' console scripts (``ros2 run``) exit normally, and so does a process measured by
    coverage (its data is written at exit).

    :param code: the exit code.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    if 'coverage' in sys.modules:
        raise SystemExit(code)
    os._exit(code)


def drain_until_quiet(executor, progress: Callable[[], int],
                      writers_left: Optional[Callable[[], int]] = None, quiet: float = 0.3,
                      limit: float = contract.SHUTDOWN_DRAIN_LIMIT, poll: float = 0.05) -> None:
    """
    Spin until ``progress()`` stops changing for ``quiet`` s (at most ``limit`` s).

    With ``writers_left``: also stop once a spin of ``poll`` s brought nothing and no writer
    is left (nothing more can come: a recorder stopped after the nodes it records).
    """
    import time
    deadline = time.monotonic() + limit
    last, last_change = progress(), time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - last_change < quiet:
        spun = time.monotonic()
        executor.spin_once(timeout_sec=poll)
        idle = time.monotonic() - spun >= 0.9 * poll   # it waited: nothing was ready
        if progress() != last:
            last, last_change = progress(), time.monotonic()
        elif idle and writers_left is not None and writers_left() == 0:
            break


def wait_for_acknowledgements(node: Node,
                              timeout: float = contract.SHUTDOWN_ACK_TIMEOUT) -> bool:
    """
    Wait until every reliable publisher of the node has its samples acknowledged.

    A process that exits right after publishing destroys its DDS writers, and a reader that
    was behind (a recorder) never gets the last samples.  Bounded by ``timeout`` in total.

    :param node: the node.
    :param timeout: the longest wait [s] (wall).
    :return: True if everything was acknowledged in time.
    """
    import time

    from rclpy.duration import Duration
    start = time.monotonic()
    deadline = start + timeout
    done = True
    slow = []
    for publisher in list(node.publishers):
        remaining = max(0.0, deadline - time.monotonic())
        before = time.monotonic()
        acked = publisher.wait_for_all_acked(Duration(seconds=remaining))
        if not acked or time.monotonic() - before > 0.5:
            slow.append(f'{publisher.topic_name} ({time.monotonic() - before:.1f} s'
                        + ('' if acked else ', not acknowledged') + ')')
        done = acked and done
    if slow:
        node.get_logger().warning(f'on shutdown, waited {time.monotonic() - start:.1f} s for '
                                  f'acknowledgements: {", ".join(slow)}')
    return done
