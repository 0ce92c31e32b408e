"""The ``main()`` of every node executable: start, refuse a bad configuration, spin, stop cleanly.

One behaviour for all nodes: a configuration the node refuses (a bad
parameter or file, an undeclared parameter) is one ``[FATAL] ... refusing to
start: <reason>`` line and exit status 2, before anything is published;
SIGINT and SIGTERM (Ctrl-C, ``ros2 launch``, a supervisor) end the spin loop,
after which the node's ``close()`` runs (a video or a bag is finished), the
node is destroyed and rclpy shut down, exit status 0. The signal handlers are
this module's, not rclpy's: rclpy's would shut the context down under a
running ``spin_once`` and the node could not close.

Every node spins on rclpy's ``EventsExecutor`` (its wait and dispatch loop in
C++) unless it asks for another: rclpy's Python ``SingleThreadedExecutor``
costs about twice the CPU per callback, and with five node processes and a
monitor on two cores taking 200 Hz state and ``/clock`` streams that was what
made the real-time bridge path miss control periods (measured in the
m3imic_bridge README).
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from m3imic_core.parameters import unknown_parameters_error

#: exit status of a node that refused its configuration
EXIT_REFUSED = 2
#: longest wait of the default spin loop, so a stop request is seen promptly
SPIN_TIMEOUT_S = 0.1

#: ``spin(node, executor, running)``: run until ``running()`` turns false
SpinLoop = Callable[[Node, Executor, Callable[[], bool]], None]


class ConfigRefused(ValueError):
    """The node was given parameters it does not declare."""


#: executor kinds by name: rclpy's C++ ``EventsExecutor`` (the default), its Python one
EXECUTORS: dict[str, type[Executor]] = {
    "events": EventsExecutor,
    "single_threaded": SingleThreadedExecutor,
}


def make_executor(kind: str = "events", context=None) -> Executor:
    """An executor of :data:`EXECUTORS` by name, on ``context``."""
    if kind not in EXECUTORS:
        raise ValueError(f"executor {kind!r}: choose one of {list(EXECUTORS)}")
    return EXECUTORS[kind](context=context)


def spin_until_stopped(node: Node, executor: Executor, running: Callable[[], bool]) -> None:
    """The default loop: the executor's callbacks until a stop request or an rclpy shutdown."""
    while running():
        executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)


def run_node(
    make_node: Callable[[], Node],
    name: str,
    *,
    refused: tuple[type[BaseException], ...] = (),
    args: Sequence[str] | None = None,
    spin: SpinLoop = spin_until_stopped,
    drain_s: float = 0.0,
    executor: Callable[[Node], Executor] | None = None,
) -> int:
    """Create the node, spin it until SIGINT/SIGTERM, close it; the process's exit status.

    ``refused``: the exceptions of ``make_node`` that mean "this configuration
    cannot run" (exit 2 with the reason); anything else is a bug and raises.
    ``spin`` replaces the default loop (a node with its own clock loop).
    ``drain_s``: after the stop request, keep taking callbacks this long
    (what already arrived still gets written). ``executor(node)`` makes the
    executor (default: ``make_executor()``, the ``EventsExecutor``). The node's ``close()``,
    if it has one, runs before it is destroyed.
    """
    stop = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)
    }
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        try:
            node = make_node()
            unknown = unknown_parameters_error(
                getattr(node, "_parameter_overrides", {}) or {}, node._parameters
            )
            if unknown:
                raise ConfigRefused(unknown)
        except (ConfigRefused, *refused) as e:
            rclpy.logging.get_logger(name).fatal(f"refusing to start: {e}")
            return EXIT_REFUSED
        ex = make_executor() if executor is None else executor(node)
        ex.add_node(node)

        def running() -> bool:
            return not stop.is_set() and rclpy.ok()

        spin(node, ex, running)
        t_end = time.monotonic() + drain_s
        while time.monotonic() < t_end and rclpy.ok():
            ex.spin_once(timeout_sec=min(0.05, drain_s))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
