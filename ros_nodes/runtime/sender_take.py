"""Take a subscription's messages together with the GID of the publisher that sent each.

rclpy (Jazzy) gives a callback the message and its timestamps but not its sender, although
rmw records it in every ``rmw_message_info_t`` (``publisher_gid``). :class:`SenderTake`
calls rcl's own ``rcl_take_serialized_message`` through ctypes on the subscription rclpy
made, and returns each message's CDR bytes with that GID: what a node needs to trust a
command only from a named publisher (``skillgraph.teleop.SenderFilter``).

The subscription must belong to a node that no executor spins, or the executor would take
the messages first: :meth:`SenderTake.create` makes such a node in the caller's context.
The layouts below are rmw's and rcutils' of the pinned Jazzy wheels (``rmw/types.h``:
``RMW_GID_STORAGE_SIZE`` 16).
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterator
from typing import Any

from rclpy.node import Node

from ros_nodes.runtime.graph_wait import endpoint_node

__all__ = ["SenderTake"]

GID_SIZE = 16
RET_OK = 0
RET_TAKE_FAILED = 401  # RCL_RET_SUBSCRIPTION_TAKE_FAILED: nothing (more) to take
BUFFER_BYTES = 1024  # grown by rmw when a message is larger


class _Allocator(ctypes.Structure):
    _fields_ = [("allocate", ctypes.c_void_p), ("deallocate", ctypes.c_void_p), ("reallocate", ctypes.c_void_p),
                ("zero_allocate", ctypes.c_void_p), ("state", ctypes.c_void_p)]


class _Bytes(ctypes.Structure):  # rcutils_uint8_array_t (rcl_serialized_message_t)
    _fields_ = [("buffer", ctypes.POINTER(ctypes.c_uint8)), ("buffer_length", ctypes.c_size_t),
                ("buffer_capacity", ctypes.c_size_t), ("allocator", _Allocator)]


class _Gid(ctypes.Structure):
    _fields_ = [("implementation_identifier", ctypes.c_char_p), ("data", ctypes.c_uint8 * GID_SIZE)]


class _MessageInfo(ctypes.Structure):
    _fields_ = [("source_timestamp", ctypes.c_int64), ("received_timestamp", ctypes.c_int64),
                ("publication_sequence_number", ctypes.c_uint64), ("reception_sequence_number", ctypes.c_uint64),
                ("publisher_gid", _Gid), ("from_intra_process", ctypes.c_bool)]


def _libraries() -> tuple[Any, Any]:
    # rclpy has loaded both already: dlopen by soname finds them in the process.
    rcl, rcutils = ctypes.CDLL("librcl.so"), ctypes.CDLL("librcutils.so")
    rcutils.rcutils_get_default_allocator.restype = _Allocator
    rcutils.rcutils_uint8_array_init.argtypes = [ctypes.POINTER(_Bytes), ctypes.c_size_t,
                                                 ctypes.POINTER(_Allocator)]
    rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_Bytes)]
    rcl.rcl_take_serialized_message.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Bytes),
                                                ctypes.POINTER(_MessageInfo), ctypes.c_void_p]
    rcl.rcl_take_serialized_message.restype = ctypes.c_int
    return rcl, rcutils


class SenderTake:
    """``take()`` -> every waiting message of ``subscription`` as (CDR bytes, publisher GID)."""

    def __init__(self, reader: Node, subscription: Any) -> None:
        self.reader, self.subscription = reader, subscription
        self._rcl, self._rcutils = _libraries()
        self._buf = _Bytes()
        allocator = self._rcutils.rcutils_get_default_allocator()
        if self._rcutils.rcutils_uint8_array_init(ctypes.byref(self._buf), BUFFER_BYTES, ctypes.byref(allocator)):
            raise MemoryError("SenderTake: the serialized-message buffer could not be allocated")

    @classmethod
    def create(cls, owner: Node, name: str, msg_type: Any, topic: str, qos: Any) -> SenderTake:
        """A reader node ``<owner>_<name>`` (never spun) subscribed to ``topic``, in ``owner``'s context."""
        reader = Node(f"{owner.get_name()}_{name}", namespace=owner.get_namespace(), context=owner.context,
                      start_parameter_services=False)
        sub = reader.create_subscription(msg_type, topic, lambda _msg: None, qos, raw=True)
        return cls(reader, sub)

    def take(self, limit: int = 1000) -> Iterator[tuple[bytes, bytes]]:
        for _ in range(limit):
            info = _MessageInfo()
            with self.subscription.handle:
                rc = self._rcl.rcl_take_serialized_message(self.subscription.handle.pointer, ctypes.byref(self._buf),
                                                           ctypes.byref(info), None)
            if rc == RET_TAKE_FAILED:
                return
            if rc != RET_OK:
                raise RuntimeError(f"rcl_take_serialized_message on {self.subscription.topic_name} returned {rc}")
            yield (ctypes.string_at(self._buf.buffer, self._buf.buffer_length),
                   bytes(info.publisher_gid.data))

    def publisher_nodes(self) -> list[str]:
        """The nodes (``/ns/name``) that publish on this topic now."""
        return [endpoint_node(i) for i in self.reader.get_publishers_info_by_topic(self.subscription.topic_name)]

    def publisher_node(self, gid: bytes) -> str | None:
        """The node (``/ns/name``) of the publisher ``gid`` on this topic, as the graph knows it now."""
        for info in self.reader.get_publishers_info_by_topic(self.subscription.topic_name):
            if bytes(info.endpoint_gid)[:GID_SIZE] == gid:
                return endpoint_node(info)
        return None

    def close(self) -> None:
        if self._buf.buffer:
            self._rcutils.rcutils_uint8_array_fini(ctypes.byref(self._buf))
        self.reader.destroy_node()
