"""The safetensors layout the zoo scripts read and write, in the standard library: an 8-byte
little-endian header length, a JSON header (tensor dtypes, shapes and byte offsets, and
`__metadata__`), then the tensors' bytes, whose offsets count from the end of the header."""
import json
import struct


def _header(f):
    (n,) = struct.unpack("<Q", f.read(8))
    return json.loads(f.read(n))


def read_header(path):
    """The JSON header alone, without reading the tensors."""
    with open(path, "rb") as f:
        return _header(f)


def read(path):
    """The header and the tensors' bytes."""
    with open(path, "rb") as f:
        return _header(f), f.read()


def write(path, header, body):
    """A file with this header and these tensors' bytes. The header is padded with spaces to a
    multiple of 8 bytes, as safetensors writes it; the offsets stay valid because they are
    relative to the header's end."""
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + body)
