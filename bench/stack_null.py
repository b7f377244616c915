"""A service with its compute replaced by nothing: the baseline of ``tandem bench stack``.

``python -m bench.stack_null services.wbc [the service's own flags]`` runs the real service's
node (its inputs, outputs, rate, deadline, clock mode: the same topology on the same runtime),
with ``step`` reduced to reading every input and putting a default message on every output.
The clock master (the sim bridge) keeps its clock and puts the same cached state every tick
(a LiDAR frame at every frame end) with no physics. What is left is transport and runtime.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

from services.runtime import Node
from services.runtime.io import LatestInput, QueueInput
from shared_msgs import Header, topics

__all__ = ["main", "null_node_class"]

LIDAR_EVERY_TICKS = 50  # the bridge's 10 Hz frame on its 2 ms tick


def _node_class(module: str) -> type[Node]:
    mod = importlib.import_module(module + ".node")
    found = [
        c
        for c in vars(mod).values()
        if isinstance(c, type) and issubclass(c, Node) and c is not Node and c.__module__ == mod.__name__
    ]
    if len(found) != 1:
        raise SystemExit(f"bench.stack_null: {module}.node defines {len(found)} node classes, expected one")
    return found[0]


def _read_inputs(node: Node) -> None:
    for inp in node._inputs:
        if isinstance(inp, QueueInput):
            inp.drain()
        elif isinstance(inp, LatestInput):
            inp.get()


def null_node_class(module: str) -> type[Node]:
    """The node class of ``module`` with its compute replaced by nothing (see the module docstring)."""
    base = _node_class(module)

    def step(self: Any, t_ns: int) -> None:
        _read_inputs(self)
        if self.is_master:
            low, base_state, truth, lidar = self._null_state
            self.hop.on_state(t_ns)
            self.pub_low.put(low)
            self.pub_base.put(base_state)
            self.pub_truth.put(truth)
            if lidar is not None and self.tick % LIDAR_EVERY_TICKS == LIDAR_EVERY_TICKS - 1:
                self.pub_lidar.put(lidar)
            return
        for pub in self._pubs:
            if pub.topic.name != topics.MISSION_STOP.name:  # a default stop would end the run
                pub.put(pub.topic.type(header=Header()))

    def advance(self: Any, t_ns: int) -> None:
        return None

    def on_start(self: Any) -> None:
        base.on_start(self)
        if self.is_master:  # the state to repeat, and one LiDAR frame (physics stepped until a frame ends)
            out = self.core.outputs()
            lidar = None
            for _ in range(2 * LIDAR_EVERY_TICKS):
                got = self.core.step(None, None)
                if got.lidar is not None:
                    lidar = got.lidar
                    break
            self._null_state = (out.low_state, out.base_state, out.truth, lidar)

    return type(base.__name__ + "Null", (base,), {"step": step, "advance": advance, "on_start": on_start})


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or not argv[0].startswith("services."):
        print("usage: python -m bench.stack_null services.<name> [flags of the service]", file=sys.stderr)
        return 2
    module, rest = argv[0], argv[1:]
    node_mod = importlib.import_module(module + ".node")
    cls = _node_class(module)
    setattr(node_mod, cls.__name__, null_node_class(module))  # the service's main builds the null node
    main_mod = importlib.import_module(module + ".__main__")
    if getattr(main_mod, cls.__name__, None) is cls:
        setattr(main_mod, cls.__name__, getattr(node_mod, cls.__name__))
    return int(main_mod.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
