"""How a node process runs: rclpy init, the spin loop, signals and a clean shutdown.

rclpy's own signal handling shuts the context down at once and, for SIGINT, also raises
KeyboardInterrupt at whatever line a callback is executing (for the recorder: half way through
writing a chunk); with rclpy 7.1.6 we also saw a SIGTERM that arrived while ``rclpy.spin`` was
still setting up leave a timer-less process waiting forever. Nodes that must finish their work on
a signal (recorder, player) therefore init rclpy with ``SignalHandlerOptions.NO``, install
:class:`ShutdownRequest`, and spin with :func:`spin_until`, which returns to Python at least every
``period_s`` so the request is seen promptly, and always between callbacks, never inside one.
The episode nodes and the Foxglove bridge run through :func:`run_node`, the ros2/demos-style main:
init, build, spin until Ctrl-C or shutdown, clean up, with one-line errors for bad input;
:func:`run_nodes` does the same for several nodes in one process and one executor (the
``episode_container``).
"""

from __future__ import annotations

import gc
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from types import FrameType
from typing import Any

import rclpy
from rclpy.duration import Duration as RosDuration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node

from avoidman_ros.nodes.parameters import (
    NodeConfigurationError,
    check_declared_parameters,
    check_parameter_files,
    describe_parameter_exception,
    describe_ros_arguments_error,
)


class ShutdownRequest:
    """SIGINT/SIGTERM handler that only records the request (no exception inside callbacks)."""

    def __init__(self) -> None:
        self._event = threading.Event()
        #: Number of signals received (a second one lets a node skip its draining step).
        self.signal_count = 0
        self.last_signal: int | None = None

    def install(
        self, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)
    ) -> ShutdownRequest:
        """Install the handler for ``signals`` (main thread only). Returns self."""
        for signum in signals:
            signal.signal(signum, self._handle)
        return self

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.signal_count += 1
        self.last_signal = signum
        self._event.set()

    def request(self) -> None:
        """Request shutdown from code (as a signal would)."""
        self._event.set()

    @property
    def requested(self) -> bool:
        """True once a signal arrived or :meth:`request` was called."""
        return self._event.is_set()


def spin_until(executor: Any, stop: Callable[[], bool], period_s: float = 0.1) -> None:
    """Spin ``executor`` until ``stop()`` is true or its context shuts down.

    Args:
        executor: An rclpy executor with the node(s) added.
        stop: Checked between callbacks and at least every ``period_s``.
        period_s: Longest wait inside the executor; bounds the reaction time to a signal.
    """
    while executor.context.ok() and not stop():
        executor.spin_once(timeout_sec=period_s)


def init_rclpy_quietly(args: list[str] | None) -> None:
    """``rclpy.init``, holding back what rcl prints to stderr (fd 2) unless init succeeds.

    On an unparsable ``-p`` rule rcl logs its own "Failed to parse global arguments" line before
    raising; the caller's one-line error already says it all.

    Raises:
        RCLError: As ``rclpy.init``.
    """
    sys.stderr.flush()
    saved_descriptor = os.dup(2)
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        try:
            rclpy.init(args=args)
        finally:
            os.dup2(saved_descriptor, 2)
            os.close(saved_descriptor)
        captured.seek(0)
        sys.stderr.write(captured.read().decode(errors="replace"))


#: Longest wait for subscribers to acknowledge a node's last reliable samples before it exits, s.
ACKNOWLEDGEMENT_TIMEOUT_S = 5.0


def wait_for_acknowledgements(node: Node, timeout_s: float = ACKNOWLEDGEMENT_TIMEOUT_S) -> None:
    """Block until every reliable subscriber has acknowledged what ``node`` published.

    The recorder above all: unacknowledged samples are lost when the process exits. Gives up
    after ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    for publisher in list(node.publishers):
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            return
        try:
            publisher.wait_for_all_acked(RosDuration(nanoseconds=int(remaining * 1e9)))
        except Exception:  # a shut-down context or a destroyed publisher: nothing left to wait for
            return


def shut_down_rclpy() -> None:
    """``rclpy.try_shutdown()``, for a context that rclpy's SIGINT handler may shut down meanwhile.

    The handler's thread calls ``rcl_shutdown`` itself, so between ``try_shutdown``'s check and its
    own ``rcl_shutdown`` the context can be gone: ``RCLError: rcl_shutdown already called``, a
    traceback on a Ctrl-C during a cold start. A context shut down either way is what we want.
    """
    try:
        rclpy.try_shutdown()
    except rclpy_implementation.RCLError:
        if rclpy.ok():
            raise


class InterruptOutsideCompilation:
    """The nodes' SIGINT handler: ``KeyboardInterrupt``, but never inside numba's compiler.

    llvmlite is not safe against an exception at an arbitrary point: a Ctrl-C that surfaced
    between an LLVM call and the Python bookkeeping of who owns the result crashed the node
    twice in 114 interrupts during a cold start's compilations (status −6 with ``free(): double
    free detected``, and −11). While this thread holds numba's compiler lock the
    interrupt is held back and raised as soon as the outermost lock is released, so Ctrl-C
    still takes effect, after the kernel being compiled. rclpy's own handler, installed on top of
    this one by ``rclpy.init``, chains to it and shuts the context down at once either way.
    """

    def __init__(self) -> None:
        from numba.core import event
        from numba.core.compiler_lock import global_compiler_lock

        self._compiler_lock = global_compiler_lock
        self.pending: bool = False
        handler = self

        class ReleaseListener(event.Listener):
            def on_start(self, event_: Any) -> None:
                pass

            def on_end(self, event_: Any) -> None:
                if handler.pending and not global_compiler_lock.is_locked():
                    handler.pending = False
                    raise KeyboardInterrupt

        event.register("numba:compiler_lock", ReleaseListener())

    def __call__(self, signal_number: int, frame: Any) -> None:
        """Raise ``KeyboardInterrupt``, or hold it while numba compiles."""
        if self._compiler_lock.is_locked():
            self.pending = True
            return
        raise KeyboardInterrupt


_interrupt_handler: Callable[[int, Any], None] | None = None


#: Signals that stop an episode node as Ctrl-C does: SIGINT, and SIGTERM (the launcher's second
#: step, ``kill``, ``timeout``, systemd).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def install_interrupt_handler() -> None:
    """Make SIGINT and SIGTERM raise ``KeyboardInterrupt``, once per process, before ``rclpy.init``.

    Only from the main thread, and only before ``rclpy.init``: set after it, ``signal.signal``
    would replace rclpy's handler instead of sitting under it. rclpy's own handlers only shut the
    context down: the Python code running then (a cold start's numba compilation, tens of
    seconds) goes on to its end before the node notices. A handler under rclpy's, which rclpy
    chains to, stops it at once.

    Installed over Python's default SIGINT handler and over an ignored SIGINT (a node started
    by a non-interactive shell's ``cmd &``): rclpy's handler, installed over ``SIG_IGN`` too,
    shuts the context down on SIGINT either way, so a node that kept running after it would do
    nothing but hold the process. A handler someone else installed is left alone. Where numba is
    imported (the episode nodes import it with their stages, before :func:`run_node`) the
    handler is :class:`InterruptOutsideCompilation`; elsewhere (the Foxglove bridge)
    ``signal.default_int_handler``, which raises the same ``KeyboardInterrupt``.
    """
    global _interrupt_handler
    if _interrupt_handler is not None:
        return
    handler: Callable[[int, Any], None] = signal.default_int_handler
    if "numba" in sys.modules:
        handler = InterruptOutsideCompilation()
    replaceable = {
        signal.SIGINT: (signal.default_int_handler, signal.SIG_IGN, signal.SIG_DFL),
        signal.SIGTERM: (signal.SIG_DFL, signal.SIG_IGN),
    }
    try:
        for signal_number in STOP_SIGNALS:
            if signal.getsignal(signal_number) in replaceable[signal_number]:
                signal.signal(signal_number, handler)
    except ValueError:  # not the main thread
        return
    _interrupt_handler = handler


def run_node(
    name: str,
    factory: Callable[[], Node],
    args: list[str] | None,
    spin: Callable[[Any, Node], None] | None = None,
) -> int:
    """ros2/demos-style main: init, build, spin until Ctrl-C or shutdown, clean up.

    Args:
        name: Node name for the one-line error.
        factory: Builds the node (may raise :class:`NodeConfigurationError`).
        args: Command-line arguments for rclpy.
        spin: Custom spin loop ``spin(executor, node)`` (default ``executor.spin()``).

    Returns:
        Exit status: 0, or 2 for invalid arguments or parameters (one line on stderr).
    """
    return run_nodes(
        name,
        (factory,),
        args,
        None if spin is None else lambda executor, nodes: spin(executor, nodes[0]),
    )


def run_nodes(
    name: str,
    factories: Sequence[Callable[[], Node]],
    args: list[str] | None,
    spin: Callable[[Any, list[Node]], None] | None = None,
) -> int:
    """:func:`run_node` for several nodes in one process, one executor (ROS 2 composition).

    The nodes are built in order; if one rejects its parameters or the build is interrupted,
    those built before it are destroyed.
    At the end every node waits for its reliable samples to be acknowledged, then all are
    destroyed.

    Args:
        name: Process name for the one-line error.
        factories: Build the nodes, in order.
        args: Command-line arguments for rclpy (one parameter file may hold every node's section).
        spin: Custom spin loop ``spin(executor, nodes)`` (default: spin until shutdown).

    Returns:
        Exit status: 0, or 2 for invalid arguments or parameters (one line on stderr).
    """
    previous_hook = sys.unraisablehook

    def drop_interrupts(unraisable: Any) -> None:
        # A Ctrl-C that lands in a C callback (llvmlite's object-cache notice while numba
        # compiles) is swallowed there and printed as "Exception ignored ...": a traceback for a
        # stop that rclpy's handler carries out anyway.
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            previous_hook(unraisable)

    sys.unraisablehook = drop_interrupts
    try:
        return _run_nodes(name, factories, args, spin)
    finally:
        sys.unraisablehook = previous_hook


def _destroy(nodes: list[Node]) -> None:
    for node in nodes:
        node.destroy_node()


def _run_nodes(
    name: str,
    factories: Sequence[Callable[[], Node]],
    args: list[str] | None,
    spin: Callable[[Any, list[Node]], None] | None,
) -> int:
    try:
        check_parameter_files(sys.argv if args is None else args)
        install_interrupt_handler()
        init_rclpy_quietly(args)
    except NodeConfigurationError as error:
        print(f"{name}: error: {error}", file=sys.stderr)
        return 2
    except rclpy_implementation.RCLError as error:
        print(f"{name}: error: {describe_ros_arguments_error(error)}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        shut_down_rclpy()
        return 0
    nodes: list[Node] = []
    try:
        for factory in factories:
            nodes.append(factory())
            check_declared_parameters(nodes[-1])
    except (NodeConfigurationError, ParameterException) as error:
        message = (
            describe_parameter_exception(error)
            if isinstance(error, ParameterException)
            else str(error)
        )
        print(f"{name}: error: {message}", file=sys.stderr)
        _destroy(nodes)
        shut_down_rclpy()
        return 2
    except (KeyboardInterrupt, Exception) as error:
        # Ctrl-C while the node is still being built (a cold start compiles its kernels for tens
        # of seconds on a slow host) stops it as cleanly as Ctrl-C while it spins: status 0.
        # rclpy's SIGINT handler shuts the context down, so what is built next fails: RCLError
        # ("context is invalid"), or numba's "no compiled object yet" when the interrupt landed
        # in a compilation. With the context still up, an exception is a real failure.
        if not isinstance(error, (KeyboardInterrupt, ExternalShutdownException)) and rclpy.ok():
            raise
        _destroy(nodes)
        shut_down_rclpy()
        return 0
    executor = None
    try:
        # Everything built so far (rclpy, numba, pinocchio, the warmed kernels: ~130 000 objects)
        # lives to the end: keep it out of the collector, whose full passes took 33 ms each.
        gc.collect()
        gc.freeze()
        # rclpy's EventsExecutor (C++) dispatches callbacks as they arrive; the Python
        # SingleThreadedExecutor rebuilds its wait set on every spin and, measured with py-spy in a
        # lockstep run, spent 27–44 % of each node's CPU time there.
        # (spin_once in a loop: in rclpy 7.1.6 EventsExecutor.spin() never fires steady-clock
        # timers.)
        executor = EventsExecutor()
        for node in nodes:
            executor.add_node(node)
        if spin is None:
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        else:
            spin(executor, nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except rclpy_implementation.RCLError:
        if rclpy.ok():
            raise
        # A Ctrl-C just before the executor existed leaves the context invalid: no error.
    finally:
        # One bound for all: a container's nodes must not wait ACKNOWLEDGEMENT_TIMEOUT_S each
        # for a recorder that is gone.
        deadline = time.monotonic() + ACKNOWLEDGEMENT_TIMEOUT_S
        for node in nodes:
            wait_for_acknowledgements(node, max(0.0, deadline - time.monotonic()))
        if executor is not None:
            executor.shutdown()
        _destroy(nodes)
        shut_down_rclpy()
    return 0
