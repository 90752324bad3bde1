"""MAVLink parameter protocol over the one registry (all values REAL32).

List streams every parameter in index order, a few per poll so a client's buffer never
overflows; read by name or index; set always answers with PARAM_VALUE holding the value now in
force (the old one when a set is refused, with a STATUSTEXT saying why).
"""
from __future__ import annotations

from flightstack.mavlink.codec import mavlink
from flightstack.params import ParamRegistry

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
BURST = 8          # PARAM_VALUEs per poll while streaming a list


class ParamProtocol:
    def __init__(self, registry: ParamRegistry):
        self.reg = registry
        self.streams: list[list] = []     # [link, next index]

    def value_msg(self, index: int):
        d, v = self.reg.at(index)
        return mavlink.MAVLink_param_value_message(d.name.encode(), v, REAL32, len(self.reg), index)

    def request_list(self, link) -> None:
        for s in self.streams:
            if s[0] is link:
                s[1] = 0          # a second request restarts the list
                return
        self.streams.append([link, 0])

    def pending(self):
        """(link, messages) to send this poll for the lists being streamed."""
        out = []
        for s in list(self.streams):
            link, i = s
            n = min(len(self.reg), i + BURST)
            out.append((link, [self.value_msg(k) for k in range(i, n)]))
            if n >= len(self.reg):
                self.streams.remove(s)
            else:
                s[1] = n
        return out

    def read(self, param_id: str, index: int):
        """(message or None, error text or None)."""
        if index >= 0:
            if index >= len(self.reg):
                return None, f"unknown parameter index {index}"
            return self.value_msg(index), None
        name = param_id.strip("\x00")
        if name not in self.reg:
            return None, f"unknown parameter {name!r}"
        return self.value_msg(self.reg.index(name)), None

    def set(self, param_id: str, value: float):
        """(PARAM_VALUE or None, refusal text or None): the value now in force is always sent
        back, the old one when the set is refused."""
        name = param_id.strip("\x00")
        if name not in self.reg:
            return None, f"PARAM_SET refused: unknown parameter {name!r}"
        before = self.reg.get(name)
        why = self.reg.set(name, value if isinstance(value, float) else float("nan"))
        msg = self.value_msg(self.reg.index(name))
        if why:
            return msg, f"PARAM_SET refused, kept {before:g}: {why}"
        return msg, None
