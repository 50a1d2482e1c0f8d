"""Untrusted bytes read within bounds, for :mod:`avatar_steps.io`: a file's size and text
encoding, the nesting of JSON and YAML before it can exhaust the parsers' recursion, a YAML
loader that also bounds aliases, image headers read before any pixel is decoded, the headers
of an .npz archive's arrays, the decoders' own messages kept off stderr, and a schema's first
error as the one line.

Each function takes its limits as arguments (their values are :mod:`avatar_steps.io`'s) and
raises :class:`~avatar_steps.errors.InputError` naming the file and the field.
"""

from __future__ import annotations

import contextlib
import difflib
import math
import os
import re
import struct
import sys
import threading
from pathlib import Path

import numpy as np
import yaml

from avatar_steps.errors import InputError, require


def size_text(n: int) -> str:
    return f"{n / 2**20:.1f} MiB" if n >= 2**20 else f"{n} bytes"


def short(msg: str) -> str:
    """A message on one line, at most 200 characters."""
    msg = " ".join(str(msg).split())
    return msg if len(msg) < 200 else msg[:197] + "..."


def key_text(k) -> str:
    """A key as it can stand in the one line (no newline, nothing unprintable)."""
    return k if isinstance(k, str) and k and k.isprintable() and k.strip() == k else short(repr(k))


# ---------------------------------------------------------------- schema errors
def schema_error(e, file) -> InputError:
    """A jsonschema error as the one line: the field, then what was expected (an unknown field
    with the allowed ones and the nearest, a missing one, exactly one of, unique items)."""
    field = field_name(e.absolute_path) or "(top level)"
    if e.validator == "additionalProperties":
        known = sorted(e.schema.get("properties", {}))
        patterns = list(e.schema.get("patternProperties", {}))
        extra = [k for k in e.instance if k not in known and not any(re.search(p, k) for p in patterns)]
        key = key_text(extra[0])
        allowed = known + ([e.schema.get("description", "names matching " + patterns[0])] if patterns else [])
        near = difflib.get_close_matches(extra[0], known, 1)
        return InputError(
            file,
            f"{field}.{key}" if field != "(top level)" else key,
            f"unknown field (allowed: {', '.join(allowed)}" + (f"; did you mean '{near[0]}'?)" if near else ")"),
        )
    if e.validator == "pattern" and "description" in e.schema:
        return InputError(file, field, f"{e.schema['description']} (found {short(repr(e.instance))})")
    if e.validator == "uniqueItems":
        seen = set()  # by repr: the items may be unhashable, and a list may be long
        twice = next((repr(x) for x in e.instance if repr(x) in seen or seen.add(repr(x))), None)
        return InputError(file, field, "unique items" + (f" ({short(twice)} is given twice)" if twice else ""))
    if e.validator == "required":
        missing = [r for r in e.validator_value if r not in e.instance]
        name = missing[0] if missing else "?"
        return InputError(file, f"{field}.{name}" if field != "(top level)" else name, "required field is missing")
    if e.validator == "oneOf" and all("required" in alt for alt in e.validator_value):
        alts = " or ".join("+".join(alt["required"]) for alt in e.validator_value)
        return InputError(file, field, f"exactly one of: {alts}")
    return InputError(file, field, short(e.message))


def field_name(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{key_text(p)}" if out else key_text(p))
    return out


# ---------------------------------------------------------------- text files
def read_bytes(path: Path, kind: str, max_bytes: int) -> bytes:
    """The bytes of a regular, readable file of at most ``max_bytes`` (its size from stat)."""
    try:
        require(path.is_file(), path, "(file)", f"a readable {kind} file")
        size = path.stat().st_size
        require(size <= max_bytes, path, "(file)", f"at most {size_text(max_bytes)} (found {size_text(size)})")
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise InputError(path, "(file)", f"a readable {kind} file ({e.strerror or e})") from None
    require(len(data) <= max_bytes, path, "(file)", f"at most {size_text(max_bytes)}")
    return data


def utf8(data: bytes, path: Path) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise InputError(
            path, "(file)", f"UTF-8 text (byte 0x{data[e.start]:02x} on line {line} is not UTF-8)"
        ) from None


def check_values(x, file, field: str, depth: int, max_depth: int) -> None:
    """Keys are text, nesting at most ``max_depth``, numbers finite (what no schema says)."""
    here = field or "(top level)"
    if isinstance(x, (dict, list)):
        require(depth < max_depth, file, here, f"at most {max_depth} nested levels of lists and mappings")
    if isinstance(x, dict):
        for k, v in x.items():
            require(isinstance(k, str), file, here, f"text keys (found the key {short(repr(k))})")
            check_values(v, file, f"{field}.{key_text(k)}" if field else key_text(k), depth + 1, max_depth)
    elif isinstance(x, list):
        for i, v in enumerate(x):
            check_values(v, file, f"{here}[{i}]", depth + 1, max_depth)
    elif isinstance(x, float):
        require(math.isfinite(x), file, here, f"a finite number (found {x})")


# ---------------------------------------------------------------- JSON
_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)


def json_depth(data: bytes, path: Path, max_depth: int) -> None:
    """Refuse nesting deeper than ``max_depth`` (json's parser recurses) by a scan of the
    brackets outside strings, before parsing."""
    if data.count(b"[") + data.count(b"{") <= max_depth:
        return
    bare = _JSON_STRING.sub(b'""', data)
    a = np.frombuffer(bare, np.uint8)
    at = np.flatnonzero((a == 91) | (a == 123) | (a == 93) | (a == 125))  # [ { ] }
    depth = np.cumsum(np.where((a[at] == 91) | (a[at] == 123), 1, -1))
    over = np.flatnonzero(depth > max_depth)
    if len(over):
        line = bare.count(b"\n", 0, int(at[over[0]])) + 1
        raise InputError(path, f"line {line}", f"at most {max_depth} nested levels of lists and objects")


class DuplicateKey(ValueError):
    pass


def unique_keys(pairs):
    """json's ``object_pairs_hook``: a key given twice in an object is refused, not dropped."""
    d = dict(pairs)
    if len(d) != len(pairs):
        seen = set()
        key = next(k for k, _ in pairs if k in seen or seen.add(k))
        raise DuplicateKey(f"unique keys in every object ('{key_text(key)}' is given twice)")
    return d


# ---------------------------------------------------------------- YAML
class _Refused(Exception):
    def __init__(self, mark, expected: str):
        super().__init__(expected)
        self.line, self.expected = (mark.line + 1 if mark else None), expected


class _BoundedLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses nesting deeper than ``max_depth`` (its composer recurses),
    more than ``max_values`` values with aliases expanded (an alias bomb), an alias inside
    its own anchor (a cycle) and a key given twice in a mapping."""

    max_depth, max_values = 32, 10**6

    def __init__(self, stream):
        super().__init__(stream)
        self._depth, self._values, self._open, self._memo = 0, 0, [], {}

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            if event.anchor in self._open:
                raise _Refused(event.start_mark, f"no alias inside its own anchor ('*{event.anchor}')")
            if event.anchor in self.anchors:
                height, values = self._stats(self.anchors[event.anchor])
                self._count(self._depth + height, values, event.start_mark)
            return super().compose_node(parent, index)
        nested = isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent))
        self._count(self._depth + nested, 1, event.start_mark)
        self._depth += nested
        self._open.append(getattr(event, "anchor", None))
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= nested
            self._open.pop()

    def _count(self, depth: int, values: int, mark) -> None:
        self._values += values
        if depth > self.max_depth:
            raise _Refused(mark, f"at most {self.max_depth} nested levels of lists and mappings")
        if self._values > self.max_values:
            raise _Refused(mark, f"at most {self.max_values} values (aliases expanded)")

    def _stats(self, node) -> tuple[int, int]:
        """(nesting height, values) of a composed node, aliases expanded."""
        if id(node) not in self._memo:
            if isinstance(node, yaml.ScalarNode):
                self._memo[id(node)] = (0, 1)
            else:
                kids = node.value if isinstance(node, yaml.SequenceNode) else [x for kv in node.value for x in kv]
                stats = [self._stats(k) for k in kids]
                self._memo[id(node)] = (1 + max((h for h, _ in stats), default=0), 1 + sum(n for _, n in stats))
        return self._memo[id(node)]

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key, _ in node.value:
            if isinstance(key, yaml.ScalarNode) and key.tag != "tag:yaml.org,2002:merge":
                if (key.tag, key.value) in seen:
                    raise _Refused(key.start_mark, f"unique keys ('{key_text(key.value)}' is given twice)")
                seen.add((key.tag, key.value))
        return super().construct_mapping(node, deep)


def load_yaml(text: str, path: Path, max_depth: int, max_values: int):
    """``yaml.safe_load`` within the bounds; every failure an InputError naming the line."""
    loader = None
    try:
        loader = type("Loader", (_BoundedLoader,), {"max_depth": max_depth, "max_values": max_values})(text)
        return loader.get_single_data()
    except _Refused as e:
        raise InputError(path, f"line {e.line}" if e.line else "(file)", e.expected) from None
    except yaml.reader.ReaderError as e:
        line = text.count("\n", 0, e.position) + 1
        raise InputError(
            path, f"line {line}", f"YAML text without control characters (found #x{e.character:04x})"
        ) from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "(file)"
        raise InputError(path, where, f"valid YAML ({short(getattr(e, 'problem', None) or 'parse error')})") from None
    except (ValueError, TypeError, RecursionError) as e:  # a constructor's (a date out of range)
        raise InputError(path, "(file)", f"valid YAML ({short(e)})") from None
    finally:
        if loader is not None:
            loader.dispose()


# ---------------------------------------------------------------- images
_PNG = b"\x89PNG\r\n\x1a\n"


def image_header(path: Path, field: str, max_bytes: int, max_pixels: int) -> tuple[int, int]:
    """(width, height) of a PNG or JPEG from its header, without decoding its pixels; refuses
    a file that is too large, unreadable, truncated or corrupt (a PNG's chunk checksums, a
    JPEG's end marker), or of more than ``max_pixels`` (a decompression bomb)."""
    from PIL import Image

    try:
        require(path.is_file(), path, field, "an existing image file")
        nbytes = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(24)
    except OSError as e:
        raise InputError(path, field, f"a readable image file ({e.strerror or e})") from None
    require(nbytes <= max_bytes, path, field, f"an image file of at most {size_text(max_bytes)}")
    bomb = f"an image of at most {max_pixels // 10**6} megapixels"
    if head[:8] == _PNG and head[12:16] == b"IHDR":
        w, h = struct.unpack(">II", head[16:24])
        require(w * h <= max_pixels, path, field, f"{bomb} (its header says {w}x{h})")
    try:
        with Image.open(path) as im:
            w, h = im.size
            require(w * h <= max_pixels, path, field, f"{bomb} (its header says {w}x{h})")
            if im.format == "PNG":
                im.verify()  # every chunk's checksum, up to the end chunk
            elif im.format == "JPEG":
                require(_jpeg_ends(path, nbytes), path, field, "a whole JPEG image (its end marker is missing)")
    except Image.DecompressionBombError:
        raise InputError(path, field, f"{bomb} (its header says far more)") from None
    except (OSError, SyntaxError, ValueError, EOFError, struct.error) as e:
        raise InputError(path, field, f"a decodable PNG or JPEG image ({short(e)})") from None
    return w, h


def _jpeg_ends(path: Path, nbytes: int) -> bool:
    """An end-of-image marker after the main image's start of scan (a truncated file has none)."""
    with open(path, "rb") as f:
        f.seek(2)
        while True:  # the segments before the scan (an EXIF thumbnail's own markers are inside one)
            m = f.read(4)
            if len(m) < 4 or m[0] != 0xFF:
                return False
            if m[1] == 0xFF:  # a fill byte
                f.seek(-3, 1)
                continue
            if m[1] == 0xDA:
                break
            f.seek(struct.unpack(">H", m[2:])[0] - 2, 1)
        start = f.tell()
        f.seek(max(start, nbytes - 2**16))
        return b"\xff\xd9" in f.read()


_QUIET = threading.Lock()
_quiet = [0, None]  # decoders running, the saved stderr


@contextlib.contextmanager
def quiet_codecs():
    """Keep what libpng and libjpeg print on the process's stderr (a corrupt chunk, a premature
    end) from breaking the one-line error. Counted: views decode on several threads."""
    with _QUIET:
        if _quiet[0] == 0:
            with contextlib.suppress(OSError, ValueError):
                sys.stderr.flush()
                saved, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, 2)
                os.close(null)
                _quiet[1] = saved
        _quiet[0] += 1
    try:
        yield
    finally:
        with _QUIET:
            _quiet[0] -= 1
            if _quiet[0] == 0 and _quiet[1] is not None:
                os.dup2(_quiet[1], 2)
                os.close(_quiet[1])
                _quiet[1] = None


# ---------------------------------------------------------------- .npz
def npz_headers(path: Path, names, max_elements: int) -> None:
    """Each array's header before any is read: present, numbers, at most ``max_elements``."""
    import zipfile

    fmt = np.lib.format
    with zipfile.ZipFile(path) as z:
        for name in names:
            if f"{name}.npy" not in z.namelist():
                raise InputError(path, name, f"present in {path.name}")
            with z.open(f"{name}.npy") as f:
                version = fmt.read_magic(f)
                shape, _, dtype = (fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0)(f)
            require(not dtype.hasobject and dtype.kind in "biuf", path, name, f"an array of numbers (found {dtype})")
            require(math.prod(shape) <= max_elements, path, name, f"at most {max_elements} values (found {shape})")
