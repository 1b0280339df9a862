"""stack_bridge: the sim bridge of the box-stacking scene (``ros_nodes.sacq_bridge_node``, scene ``stack``).

    skillgraph-stack-bridge --ros-args -p episodes:=5 -p seed:=0
"""

from __future__ import annotations

import sys

from ros_nodes.sacq_bridge_node import SacqBridge, format_result, main

__all__ = ["SacqBridge", "format_result", "main"]

if __name__ == "__main__":
    sys.exit(main())
