"""Streaming a render to the tev HDR viewer (https://github.com/Tom94/tev) while it runs, as pbrt-v4's
``--display-server host:port`` does: the only module that imports tevclient, tev's own Python client
and an optional dependency (the `tev` extra: pip install 'pathtracer[tev]').

tev's IPC protocol, on one TCP connection to the viewer (its default port is 14158): each packet is
a uint32 little-endian length that counts itself, an int8 packet type, then the fields: bools as one
byte, int32 and int64 little-endian, strings UTF-8 and NUL-terminated, pixels float32
little-endian. This module sends two kinds, built by tevclient.packet:

- CreateImage (type 4): grab_focus, image name, width, height, channel count, channel names. tev
  replaces an open image of the same name, so rendering the same file again reuses its slot.
- UpdateImage V3 (type 6): grab_focus, image name, channel count, channel names, x, y, width,
  height of the region, an int64 offset and an int64 stride per channel, then the floats: channel
  c of the region's pixel p (row-major) is data[offset[c] + p * stride[c]]. Here the channels are
  interleaved (offset c, stride = channel count), one band of whole rows per packet.

tev reads each connection into a 1 MiB buffer that grows for a longer packet; bands are cut to
about that size (packet_bytes) so neither side holds a whole large frame twice. tev never writes
to a client, so a socket that turns readable means the viewer hung up (end of stream or reset).

The socket is this module's (tevclient.Ipc connects without a timeout): a viewer that is not
there, or that goes away, costs one warning, and the render goes on without it.
"""
from __future__ import annotations

import select
import socket
import warnings

import numpy as np

from pathtracer.core.errors import PathtracerError
from pathtracer.io.exr import LAYER_CHANNELS

INSTALL_HINT = "pip install 'pathtracer[tev]'"
CONNECT_TIMEOUT = 2.0  # seconds: a black-holed address must not hold up the render
SEND_TIMEOUT = 10.0  # seconds a packet may wait for a viewer that stopped reading before it is given up
BEAUTY = ("R", "G", "B")  # the image's channels, as the EXR names them (layer "")


def require_tevclient():
    """The tevclient.packet module: PathtracerError if tevclient cannot be imported."""
    try:
        from tevclient import packet
    except ImportError as exc:
        detail = "" if isinstance(exc, ModuleNotFoundError) else f" ({exc})"
        raise PathtracerError(f"showing the render in tev (--display-server) needs tev's client, the tevclient "
                              f"package, which cannot be imported{detail}: {INSTALL_HINT}") from None
    return packet


def parse_address(address: str) -> tuple[str, int]:
    """(host, port) of "HOST:PORT" ("[::1]:PORT" for an IPv6 address); ValueError if malformed."""
    host, colon, port = str(address).rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{address!r}: a display server address is HOST:PORT, a port from 1 to 65535 "
                         "(tev listens on 127.0.0.1:14158 by default)")
    return host, int(port)


def exr_layer_channels(layer_names=()) -> dict:
    """{layer: channel names} as write_exr names them: R, G, B for the image (layer ""), name.X for
    each letter X of LAYER_CHANNELS[name] (RGB for other names), so tev shows the EXR's layers."""
    channels = {"": BEAUTY}
    for name in layer_names:
        channels[name] = tuple(f"{name}.{letter}" for letter in LAYER_CHANNELS.get(name, "RGB"))
    return channels


class TevStream:
    """One render's image in tev: update() sends the image so far, close() hangs up.

    address "HOST:PORT"; name the image's name in tev (the output file's name); width, height the
    image's size; channels {layer: channel names}, the image's as layer "" (exr_layer_channels).
    Nothing is sent, nor connected, before the first update()."""

    packet_bytes = 1 << 20  # pixel bytes per UpdateImage packet (at least one row): tev's initial buffer

    def __init__(self, address: str, name: str, width: int, height: int, channels: dict | None = None) -> None:
        self.address, self.name = address, str(name)
        self.host, self.port = parse_address(address)
        self.width, self.height = int(width), int(height)
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"the image size must be positive (got {width}x{height})")
        self.channels = {layer: tuple(names) for layer, names in (channels or {"": BEAUTY}).items()}
        if len(self.channels.get("", ())) != 3:
            raise ValueError("channels must name the image's three channels as layer \"\"")
        self._packet = require_tevclient()
        self._socket = None
        self._created = False
        self.alive = True  # False once the viewer is unreachable or gone, or after close(): update() does nothing

    def __enter__(self) -> TevStream:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def update(self, image: np.ndarray, layers: dict | None = None) -> None:
        """Send image (H, W, 3) float32 linear RGB and layers {name: (H, W, k)} (a layer of the
        constructor's channels, k its channel count; (H, W) for one channel) to the viewer,
        replacing what it shows. The first call connects and creates the image in tev. A network
        failure warns once (UserWarning) and turns this and every later call into a no-op."""
        if not self.alive:
            return
        pixels, names = self._interleave(image, layers or {})
        if self._socket is None and not self._connect():
            return
        try:
            if self._peer_hung_up():
                raise ConnectionResetError("the viewer hung up")
            if not self._created:
                # grab_focus: tev selects the new render; updates do not, so the user may look elsewhere
                self._socket.sendall(self._packet.create_image(
                    self.name, self.width, self.height, [n for group in self.channels.values() for n in group], True))
                self._created = True
            rows = max(1, self.packet_bytes // (self.width * len(names) * 4))
            for y in range(0, self.height, rows):
                self._socket.sendall(self._packet.update_image(self.name, pixels[y:y + rows], names, 0, y, False))
        except OSError as exc:  # BrokenPipeError, ConnectionResetError, TimeoutError, ...
            self._give_up(f"the display server at {self.address} closed the connection ({_reason(exc)}); "
                          "the render goes on without it", 3)

    def close(self) -> None:
        """Hang up (tev keeps showing the image); quiet, and safe to call more than once."""
        self.alive = False
        if self._socket is not None:
            try:
                self._socket.close()
            except OSError:
                pass
            self._socket = None

    def _interleave(self, image, layers: dict):
        """(pixels (H, W, C) float32 with the channels side by side, their C names): the image's
        channels first, then each layer's in the order given. ValueError for a wrong shape or an
        unknown layer (a caller's bug, not the viewer's)."""
        shape = (self.height, self.width)
        arrays, names = [], []
        for layer, array in (("", image), *layers.items()):
            if layer not in self.channels:
                raise ValueError(f"layer {layer!r} was not among the channels the tev image was created with")
            array = np.asarray(array, dtype=np.float32)
            array = array.reshape(*array.shape[:2], -1) if array.ndim == 2 else array
            if array.shape != (*shape, len(self.channels[layer])):
                raise ValueError(f"layer {layer!r} has shape {array.shape}, "
                                 f"{(*shape, len(self.channels[layer]))} expected")
            arrays.append(array)
            names.extend(self.channels[layer])
        return np.concatenate(arrays, axis=2), names

    def _connect(self) -> bool:
        """Open the connection; on failure warn, give up and return False."""
        try:
            self._socket = socket.create_connection((self.host, self.port), timeout=CONNECT_TIMEOUT)
            self._socket.settimeout(SEND_TIMEOUT)
        except OSError as exc:  # ConnectionRefusedError, TimeoutError, socket.gaierror, ...
            self._give_up(f"the display server at {self.address} is unreachable ({_reason(exc)}); "
                          "the render goes on without it", 4)
            return False
        return True

    def _peer_hung_up(self) -> bool:
        """Whether the viewer closed its end: tev never writes, so readable means end of stream
        (recv returns nothing) or a reset (recv raises, handled by update as a closed connection).
        A send to a closed peer often still succeeds once, so this is how the next update knows."""
        readable, _, _ = select.select([self._socket], [], [], 0)
        return bool(readable) and self._socket.recv(1, socket.MSG_PEEK) == b""

    def _give_up(self, message: str, depth: int) -> None:
        """Stop streaming, with the one warning; depth: stack frames up to update()'s caller."""
        self.close()
        warnings.warn(message, UserWarning, stacklevel=depth)


def _reason(exc: OSError) -> str:
    """The OS's words for a socket error ("Connection refused"), else its message ("timed out")."""
    return exc.strerror or str(exc) or type(exc).__name__
