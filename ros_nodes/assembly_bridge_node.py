"""assembly_bridge: the sim bridge of the gear-assembly scene (``ros_nodes.sacq_bridge_node``, scene ``assembly``).

    skillgraph-assembly-bridge --ros-args -p episodes:=5 -p seed:=0
"""

from __future__ import annotations

import sys

from ros_nodes.sacq_bridge_node import AssemblyBridge, format_result
from ros_nodes.sacq_bridge_node import main_assembly as main

__all__ = ["AssemblyBridge", "format_result", "main"]

if __name__ == "__main__":
    sys.exit(main())
