"""pathtracer.io.tev against a stand-in for tev: a TCP server on 127.0.0.1 that decodes what it is
sent by tev's IPC packet layout (written here from the protocol, not taken from tevclient): a
uint32 little-endian length counting itself, an int8 type, then the fields, strings NUL-terminated.
tevclient (Python 3.11 and later) is in the test extra; without it the tests that stream skip."""
from __future__ import annotations

import select
import socket
import struct
import sys
import threading
import warnings

import numpy as np
import OpenEXR
import pytest

from pathtracer.core.errors import PathtracerError
from pathtracer.io.exr import write_exr
from pathtracer.io.tev import TevStream, exr_layer_channels, parse_address

CREATE_IMAGE, UPDATE_IMAGE_V3 = 4, 6
WIDTH, HEIGHT = 7, 5


@pytest.fixture
def tevclient():
    return pytest.importorskip("tevclient")


class Fields:
    """Reads a packet's fields in order; done() checks that nothing is left over."""

    def __init__(self, body: bytes) -> None:
        self.body, self.at = body, 0

    def take(self, fmt: str):
        values = struct.unpack_from("<" + fmt, self.body, self.at)
        self.at += struct.calcsize("<" + fmt)
        return values if len(values) > 1 else values[0]

    def string(self) -> str:
        end = self.body.index(b"\0", self.at)
        text, self.at = self.body[self.at:end].decode(), end + 1
        return text

    def floats(self, count: int) -> np.ndarray:
        out = np.frombuffer(self.body, dtype="<f4", count=count, offset=self.at)
        self.at += 4 * count
        return out

    def done(self) -> None:
        assert self.at == len(self.body), f"{len(self.body) - self.at} bytes left in the packet"


def split_packets(data: bytes) -> list:
    """The complete packets at the start of the byte stream."""
    packets, at = [], 0
    while at + 4 <= len(data):
        (length,) = struct.unpack_from("<I", data, at)
        assert length >= 5, f"a packet of {length} bytes"
        if at + length > len(data):
            break
        packets.append(data[at:at + length])
        at += length
    return packets


def decode(packet: bytes) -> dict:
    """A CreateImage or UpdateImage (V3) packet's fields; the pixels as {channel: (h, w) floats}."""
    kind, fields = packet[4], Fields(packet[5:])
    out = {"type": kind, "grab_focus": fields.take("b"), "name": fields.string()}
    if kind == CREATE_IMAGE:
        out["width"], out["height"], count = fields.take("iii")
        out["channels"] = [fields.string() for _ in range(count)]
    elif kind == UPDATE_IMAGE_V3:
        count = fields.take("i")
        names = [fields.string() for _ in range(count)]
        out["x"], out["y"], width, height = fields.take("iiii")
        offsets, strides = fields.take(f"{count}q"), fields.take(f"{count}q")
        offsets, strides = np.atleast_1d(offsets), np.atleast_1d(strides)
        n = width * height
        data = fields.floats(int(max(offsets + (n - 1) * strides + 1)))
        # channel c of pixel p (row-major within the region) is data[offset[c] + p * stride[c]]
        out["pixels"] = {name: data[o + np.arange(n) * s].reshape(height, width)
                         for name, o, s in zip(names, offsets, strides)}
    else:
        raise AssertionError(f"unexpected packet type {kind}")
    fields.done()
    return out


class Viewer(threading.Thread):
    """Accepts one client and records the bytes it sends, until it hangs up or, with close_after,
    until that many packets have arrived: then this end closes (reset: with a TCP reset)."""

    def __init__(self, close_after: int | None = None, reset: bool = False) -> None:
        super().__init__(daemon=True)
        self.close_after, self.reset = close_after, reset
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.listener.settimeout(10)
        self.address = f"127.0.0.1:{self.listener.getsockname()[1]}"
        self.data, self.hung_up = bytearray(), threading.Event()
        self.start()

    def run(self) -> None:
        try:
            conn, _ = self.listener.accept()
            with conn:
                conn.settimeout(10)
                while chunk := conn.recv(1 << 16):
                    self.data += chunk
                    if self.close_after is not None and len(split_packets(self.data)) >= self.close_after:
                        if self.reset:  # linger 0: close() sends RST, not FIN
                            conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                        break
        finally:
            self.listener.close()
            self.hung_up.set()

    def packets(self) -> list:
        self.join(10)
        assert not self.is_alive(), "the client did not hang up"
        return [decode(p) for p in split_packets(bytes(self.data))]


def _images(seed: int):
    """An image and an albedo layer of random floats, with a few special values (their bits must
    arrive unchanged)."""
    rng = np.random.default_rng(seed)
    image = rng.normal(size=(HEIGHT, WIDTH, 3)).astype(np.float32) * 10
    image[0, 0] = [np.inf, -np.inf, -0.0]
    image[1, 2, 0] = np.uint32(0x7FC01234).view(np.float32)  # a NaN with a payload
    return image, {"albedo": rng.random((HEIGHT, WIDTH, 3), dtype=np.float32)}


def _bits(array) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float32).view(np.uint32)


def _assemble(updates: list) -> dict:
    """{channel: (H, W) image} painted by the update packets in order; each row painted once."""
    canvas, painted = {}, {}
    for update in updates:
        for name, tile in update["pixels"].items():
            h, w = tile.shape
            canvas.setdefault(name, np.full((HEIGHT, WIDTH), np.nan, np.float32))
            canvas[name][update["y"]:update["y"] + h, update["x"]:update["x"] + w] = tile
            painted.setdefault(name, np.zeros((HEIGHT, WIDTH), int))[update["y"]:update["y"] + h] += 1
    assert all((count == 1).all() for count in painted.values())
    return canvas


def _stacked(image, layers) -> dict:
    names = exr_layer_channels(layers)
    planes = {n: image[:, :, c] for c, n in enumerate(names[""])}
    for layer, array in layers.items():
        planes.update({n: array[:, :, c] for c, n in enumerate(names[layer])})
    return planes


@pytest.mark.parametrize("packet_bytes", [TevStream.packet_bytes, 400])
def test_two_updates_create_the_image_then_send_its_pixels(tevclient, packet_bytes):
    """400 bytes: two rows of 7 pixels of 6 channels (336 bytes) a packet, so bands of 2, 2, 1 rows."""
    viewer = Viewer()
    first, second = _images(1), _images(2)
    with TevStream(viewer.address, "out.exr", WIDTH, HEIGHT, exr_layer_channels(["albedo"])) as stream:
        stream.packet_bytes = packet_bytes
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            stream.update(*first)
            stream.update(*second)
    packets = viewer.packets()
    create, updates = packets[0], packets[1:]
    assert create == {"type": CREATE_IMAGE, "grab_focus": 1, "name": "out.exr", "width": WIDTH, "height": HEIGHT,
                      "channels": ["R", "G", "B", "albedo.R", "albedo.G", "albedo.B"]}
    bands = 1 if packet_bytes > 1000 else 3
    assert len(updates) == 2 * bands
    assert all(u["type"] == UPDATE_IMAGE_V3 and u["name"] == "out.exr" and u["x"] == 0 and not u["grab_focus"]
               for u in updates)
    for sent, received in ((first, _assemble(updates[:bands])), (second, _assemble(updates[bands:]))):
        expected = _stacked(*sent)
        assert list(received) == list(expected)
        for name in expected:
            np.testing.assert_array_equal(_bits(received[name]), _bits(expected[name]), err_msg=name)


def test_the_channel_names_are_those_of_the_exr(tmp_path):
    image, layers = _images(3)
    layers.update(depth=np.ones((HEIGHT, WIDTH, 1), np.float32), normal=np.zeros((HEIGHT, WIDTH, 3), np.float32))
    write_exr(str(tmp_path / "out.exr"), image, layers=layers)
    in_file = set(OpenEXR.File(str(tmp_path / "out.exr"), separate_channels=True).channels())
    assert in_file == {n for names in exr_layer_channels(layers).values() for n in names}


def test_no_viewer_warns_once_and_the_render_goes_on(tevclient):
    with socket.create_server(("127.0.0.1", 0)) as bound:  # a port that was bound, then closed
        address = f"127.0.0.1:{bound.getsockname()[1]}"
    stream = TevStream(address, "out.exr", WIDTH, HEIGHT)
    image, _ = _images(4)
    with pytest.warns(UserWarning, match=rf"display server at {address} is unreachable .*render goes on") as seen:
        stream.update(image)
    assert len(seen) == 1 and not stream.alive
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        stream.update(image)
        stream.close()


@pytest.mark.parametrize("reset", [False, True], ids=["end-of-stream", "reset"])
def test_a_viewer_that_goes_away_warns_once_and_later_updates_do_nothing(tevclient, reset):
    viewer = Viewer(close_after=2, reset=reset)  # CreateImage, then the first update's one packet
    stream = TevStream(viewer.address, "out.exr", WIDTH, HEIGHT)
    image, _ = _images(5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        stream.update(image)
    assert viewer.hung_up.wait(10)
    # the hang-up has reached the client's socket (loopback delivers it at once; this only waits for it)
    assert select.select([stream._socket], [], [], 10)[0]
    with pytest.warns(UserWarning, match=rf"display server at {viewer.address} closed the connection .*goes on") as seen:
        stream.update(image)
    assert len(seen) == 1 and not stream.alive
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        stream.update(image)
        stream.update(image)
        stream.close()
    assert len(viewer.packets()) == 2


@pytest.mark.parametrize("address", ["localhost", "localhost:", ":14158", "localhost:tev", "localhost:0",
                                     "localhost:65536", "localhost:-1", ""])
def test_a_malformed_address_is_a_clear_error(address):
    with pytest.raises(ValueError, match=r"display server address is HOST:PORT"):
        TevStream(address, "out.exr", WIDTH, HEIGHT)


def test_addresses():
    assert parse_address("127.0.0.1:14158") == ("127.0.0.1", 14158)
    assert parse_address("[::1]:14158") == ("::1", 14158)
    assert parse_address("render-box.local:1") == ("render-box.local", 1)


def test_a_wrong_shape_or_unknown_layer_is_the_callers_error(tevclient):
    """Checked before anything is sent (here, before connecting to a port nobody listens on)."""
    with socket.create_server(("127.0.0.1", 0)) as bound:
        address = f"127.0.0.1:{bound.getsockname()[1]}"
    with TevStream(address, "out.exr", WIDTH, HEIGHT) as stream, warnings.catch_warnings():
        warnings.simplefilter("error")
        image, layers = _images(6)
        with pytest.raises(ValueError, match="not among the channels"):
            stream.update(image, layers)
        with pytest.raises(ValueError, match="shape"):
            stream.update(image[:, :-1])
        assert stream.alive


def test_without_tevclient_the_error_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "tevclient", None)
    monkeypatch.setitem(sys.modules, "tevclient.packet", None)
    with pytest.raises(PathtracerError, match=r"tevclient.*pip install 'pathtracer\[tev\]'"):
        TevStream("127.0.0.1:14158", "out.exr", WIDTH, HEIGHT)
