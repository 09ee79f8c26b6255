"""Pure-Python YARP client: name-server query, binary tcp reader in reverse mode, text RPC.

Wire facts are the ones checked against real YARP 3.5.0 (docs/icub.md 5.0):

* name server: text carrier, ``CONNECT <name>\\n`` -> ``Welcome <name>\\r\\n``; ``d\\nquery <port>\\n``
  -> ``registration name <port> ip <ip> port <n> type tcp\\r\\n*** end of message\\r\\n``.
* skin Vector ports: the text carrier does **not** carry them, so ``VectorReader`` speaks the binary
  tcp carrier and reverses the connection with the port command ``r`` (no port of our own, no
  registration). Each message is ``YA\\x0a\\0\\0\\0RP``, a 10-byte index ``{nblocks, 1, 0xff x 8}``,
  ``nblocks`` int32 block lengths, an int32 reply length, then the blocks: the port command
  (``{len, '~', 0, 0, 1}`` + ``"D <seq> <time>"`` with an envelope, ``{0, '~', 'D'|'d', 0, 1}``
  without), then the Bottle: int32 tag 266 (YARP <= 3) or 276 (YARP 4) = list of float64, int32
  count, count little-endian doubles.
* RPC (the face): ``CONNACK <name>\\n`` -> ``Welcome``; ``d\\n<command>\\n`` -> reply lines such as
  ``[ok]`` then ``<ACK>``.
"""

from __future__ import annotations

import math
import socket
import struct
from dataclasses import dataclass

import numpy as np

from perception.errors import TouchEmotionError

from .config import NameServer

TCP_MAGIC = b"YA\x64\x1e\x00\x00RP"  # binary tcp carrier, no acks
MESSAGE_MAGIC = b"YA\x0a\x00\x00\x00RP"
#: homogeneous float64 list: BOTTLE_TAG_LIST (256) + FLOAT64 (10 in YARP <= 3.x, 20 from YARP 4.0)
FLOAT64_LIST_TAGS = (256 + 10, 256 + 20)
_MAX_MESSAGE = 64 << 20  # refuse absurd block lengths instead of allocating them


class YarpError(TouchEmotionError):
    """A YARP name, port or protocol problem the user can act on."""


class PortNotFound(YarpError):
    """The name server has no such port (nothing is publishing it right now)."""


class ConnectionLost(YarpError):
    """The other side closed or broke the connection."""


@dataclass(frozen=True)
class PortAddress:
    """Where a registered port listens."""

    name: str
    host: str
    port: int
    carrier: str


def _recv_line(sock: socket.socket, limit: int = 65536) -> bytes:
    """One ``\\n``-terminated line (without ``\\r\\n``), read byte by byte: text exchanges are short."""
    out = bytearray()
    while len(out) < limit:
        b = sock.recv(1)
        if not b:
            raise ConnectionLost("connection closed during a text reply")
        if b == b"\n":
            return bytes(out).rstrip(b"\r")
        out += b
    raise YarpError("text reply line too long")


def query_port(name: str, server: NameServer, timeout: float = 3.0) -> PortAddress:
    """Ask the name server where ``name`` is.

    Raises:
        YarpError: the name server cannot be reached.
        PortNotFound: the port is not registered.
    """
    try:
        sock = socket.create_connection((server.host, server.port), timeout=timeout)
    except OSError as exc:
        raise YarpError(
            f"cannot reach the YARP name server at {server} ({server.origin}): {exc.strerror or exc}"
        ) from None
    with sock:
        try:
            sock.sendall(b"CONNECT touch-emotion\n")
            welcome = _recv_line(sock)
            if not welcome.startswith(b"Welcome"):
                raise YarpError(f"{server} is not a YARP name server (said {welcome[:40]!r})")
            sock.sendall(f"d\nquery {name}\n".encode())
            words: list[str] = []
            while True:
                line = _recv_line(sock).decode(errors="replace")
                if line.startswith("*** end of message"):
                    break
                words += line.split()
        except (OSError, ConnectionLost) as exc:
            raise YarpError(f"YARP name server at {server} broke off the query for {name}: {exc}") from None
    fields = dict(zip(words[1::2], words[2::2])) if words[:1] == ["registration"] else {}
    if fields.get("name") != name or "ip" not in fields or not fields.get("port", "").isdigit():
        raise PortNotFound(f"YARP port {name} is not registered on the name server at {server}")
    return PortAddress(name, fields["ip"], int(fields["port"]), fields.get("type", "tcp"))


@dataclass(frozen=True)
class VectorMessage:
    """One Vector message.

    Attributes:
        values: shape ``(n,)`` float64.
        seq: the sender's envelope count, or None without an envelope.
        time: the sender's envelope time, s (None without an envelope).
    """

    values: np.ndarray
    seq: int | None
    time: float | None


class VectorReader:
    """Reads a ``BufferedPort<Vector>`` output port over the binary tcp carrier, reverse mode.

    Args:
        address: where the port listens (from ``query_port``).
        name: the name we announce to the sender (any string starting with ``/``).
        timeout: socket timeout, s; ``read`` raises ``TimeoutError`` when nothing arrives in time.
    """

    def __init__(self, address: PortAddress, name: str = "/touch-emotion/reader", timeout: float = 2.0) -> None:
        self.address = address
        try:
            self._sock = socket.create_connection((address.host, address.port), timeout=timeout)
        except OSError as exc:
            raise ConnectionLost(
                f"cannot connect to {address.name} at {address.host}:{address.port}: {exc.strerror or exc}"
            ) from None
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buf = bytearray(1 << 17)
        self._pos = self._end = 0  # unread bytes are self._buf[_pos:_end]
        try:
            raw = name.encode() + b"\0"
            self._sock.sendall(TCP_MAGIC + struct.pack("<i", len(raw)) + raw)
            reply = self._exact(8)
            if reply[:2] != b"YA" or reply[6:8] != b"RP":
                raise YarpError(f"{address.name} did not answer the tcp carrier handshake (got {bytes(reply)!r})")
            # one message holding the port command "r": reverse the connection, the port streams to us
            command = b"\0\0\0\0~r\0\x01"
            self._sock.sendall(
                MESSAGE_MAGIC + bytes([1, 1]) + b"\xff" * 8 + struct.pack("<i", len(command)) + b"\0\0\0\0" + command
            )
        except TimeoutError:
            # a starved sender may answer late: a retry, not a dead reader thread (TimeoutError is
            # neither a ConnectionLost nor a YarpError, so it used to end the reader silently)
            self._sock.close()
            raise ConnectionLost(
                f"{address.name} did not answer the tcp carrier handshake within {timeout:g} s"
            ) from None
        except BaseException:
            self._sock.close()
            raise

    def _exact(self, n: int) -> memoryview:
        """Exactly ``n`` bytes, as a view valid until the next call.

        Reads go through one receive buffer, filled with as much as the socket has (one system
        call per burst of messages rather than three per message).
        """
        view = self._peek(n)
        self._pos += n
        return view

    def _fill(self, n: int) -> None:
        pending = self._end - self._pos
        if n > _MAX_MESSAGE:
            raise YarpError(f"{self.address.name}: message of {n} bytes is not a skin vector")
        if len(self._buf) < max(n, 1 << 16) * 2:
            grown = bytearray(max(n, 1 << 16) * 2)
            grown[:pending] = self._buf[self._pos : self._end]
            self._buf = grown
        elif self._pos:
            self._buf[:pending] = self._buf[self._pos : self._end]  # keep the unread tail at the front
        self._pos, self._end = 0, pending
        view = memoryview(self._buf)
        while self._end < n:
            try:
                k = self._sock.recv_into(view[self._end :])
            except TimeoutError:
                raise  # what came so far stays buffered: the next read goes on from there
            except OSError as exc:
                raise ConnectionLost(f"{self.address.name}: {exc.strerror or exc}") from None
            if k == 0:
                raise ConnectionLost(f"{self.address.name} closed the connection")
            self._end += k

    def has_buffered_message(self) -> bool:
        """True when a whole message is already received, so ``read`` will not block."""
        avail = self._end - self._pos
        if avail < 18:
            return False
        nblocks = self._buf[self._pos + 8]
        need = 18 + 4 * nblocks + 4
        if avail < need:
            return False
        return avail >= need + sum(struct.unpack_from(f"<{nblocks}i", self._buf, self._pos + 18))

    def _peek(self, n: int) -> memoryview:
        """The next ``n`` bytes, received but not consumed (valid until the next call)."""
        if self._end - self._pos < n:
            self._fill(n)
        return memoryview(self._buf)[self._pos : self._pos + n]

    def read(self) -> VectorMessage:
        """The next Vector message (blocks up to ``timeout``).

        A message is consumed only once it is here whole, so a sender that stalls in the middle
        of one (starved on a loaded machine) is a timeout like any other, not a broken stream.

        Raises:
            TimeoutError: no whole message arrived within the timeout (the connection is still
                usable: the next ``read`` goes on with what came so far).
            ConnectionLost: the sender closed or broke the connection.
            YarpError: a message that is not a float64 Vector.
        """
        while True:
            head = bytes(self._peek(18))  # magic (8) + index (10)
            if head[:8] != MESSAGE_MAGIC:
                raise YarpError(f"{self.address.name}: bad message header {head[:8]!r}")
            nblocks = head[8]
            start = 18 + 4 * nblocks + 4  # the block lengths and the reply length, then the blocks
            sizes = struct.unpack_from(f"<{nblocks}i", self._peek(start), 18)
            end = start + sum(sizes)
            body = self._peek(end)[start:]
            self._pos += end
            msg = self._parse(body)
            if msg is not None:
                return msg

    def _parse(self, body: memoryview) -> VectorMessage | None:
        """A message's blocks -> ``VectorMessage`` (None for a port command carrying no data)."""
        if len(body) < 8 or body[4] != ord("~"):
            raise YarpError(f"{self.address.name}: message without a port command header")
        length, kind = struct.unpack_from("<i", body, 0)[0], body[5]
        seq = stamp = None
        offset = 8
        if kind == 0:  # a string command: "D <seq> <time>" / "d <seq> <time>" with an envelope, or q, ...
            text = bytes(body[8 : 8 + length]).split(b"\0", 1)[0].decode(errors="replace").split()
            offset = 8 + length
            if not text or text[0] not in ("d", "D", "do"):
                if text and text[0] == "q":
                    raise ConnectionLost(f"{self.address.name} closed the connection (q)")
                return None  # another port command: nothing to read
            if len(text) >= 3:
                try:
                    seq, stamp = int(text[1]), float(text[2])
                except ValueError:
                    seq = stamp = None
                if stamp is not None and not math.isfinite(stamp):
                    stamp = None
        elif kind not in (ord("d"), ord("D")):
            return None
        if len(body) < offset + 8:
            raise YarpError(f"{self.address.name}: data message without a Bottle")
        tag, count = struct.unpack_from("<ii", body, offset)
        if tag not in FLOAT64_LIST_TAGS:
            raise YarpError(f"{self.address.name}: not a Vector of float64 (Bottle tag {tag}; expected 266 or 276)")
        offset += 8
        if count < 0 or len(body) < offset + 8 * count:
            raise YarpError(f"{self.address.name}: Vector of {count} values but only {len(body) - offset} bytes")
        values = np.frombuffer(body, dtype="<f8", count=count, offset=offset).copy()  # body is a reused buffer
        return VectorMessage(values, seq, stamp)

    def close(self) -> None:
        try:
            self._sock.close()
        except OSError:
            pass

    def __enter__(self) -> VectorReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RpcClient:
    """A text RPC connection with acknowledgements (``CONNACK``), e.g. to ``/icub/face/emotions/in``."""

    def __init__(self, address: PortAddress, name: str = "/touch-emotion/face", timeout: float = 2.0) -> None:
        self.address = address
        try:
            self._sock = socket.create_connection((address.host, address.port), timeout=timeout)
        except OSError as exc:
            raise ConnectionLost(
                f"cannot connect to {address.name} at {address.host}:{address.port}: {exc.strerror or exc}"
            ) from None
        try:
            self._sock.sendall(f"CONNACK {name}\n".encode())
            welcome = _recv_line(self._sock)
            if not welcome.startswith(b"Welcome"):
                raise YarpError(f"{address.name} did not accept a text connection (said {welcome[:40]!r})")
        except (OSError, ConnectionLost) as exc:
            self._sock.close()
            raise ConnectionLost(f"{address.name}: connection failed during the handshake: {exc}") from None

    def call(self, command: str) -> str:
        """Send one command line and return the reply text (e.g. ``"[ok]"``), waiting for ``<ACK>``."""
        if "\n" in command or "\r" in command:
            raise YarpError(f"an RPC command is one line, got {command!r}")
        try:
            self._sock.sendall(f"d\n{command}\n".encode())
            lines = []
            while True:
                line = _recv_line(self._sock).decode(errors="replace")
                if line == "<ACK>":
                    return "\n".join(lines)
                lines.append(line)
        except TimeoutError:
            raise ConnectionLost(f"{self.address.name}: no reply to {command!r}") from None
        except OSError as exc:
            raise ConnectionLost(f"{self.address.name}: {exc.strerror or exc}") from None

    def close(self) -> None:
        try:
            self._sock.close()
        except OSError:
            pass

    def __enter__(self) -> RpcClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
