"""rosbag2-style MCAP bags: a crash-tolerant writer and a damage-tolerant reader.

A bag is a directory ``<name>/`` holding ``<name>_0.mcap`` and, once the
writer has been closed, ``metadata.yaml``, laid out as rosbag2's MCAP storage
plugin writes them, so that ``ros2 bag info/play``, Foxglove and the
``rosbags`` library open it:

* MCAP profile ``ros2``; one schema per message type, encoding ``ros2msg``,
  named ``pkg/msg/Type``, whose text is the type's ``.msg`` file followed,
  for each dependency once (depth first, sorted, as rosbag2 does), by a line
  of 80 ``=``, ``MSG: pkg/Type`` and that type's ``.msg`` text;
* one channel per topic, message encoding ``cdr``, channel metadata
  ``offered_qos_profiles`` (YAML, rosbag2 version 9 spelling) and
  ``topic_type_hash`` (RIHS01, from the type's installed ``.json``);
* messages serialised with :func:`rclpy.serialization.serialize_message`;
  ``log_time`` = receive time (ns since the epoch), ``publish_time`` = the
  header stamp where the type starts with a ``std_msgs/Header`` (simulation
  time on this stack), else the receive time;
* on close an MCAP metadata record ``rosbag2`` (``serialized_metadata``) and
  ``metadata.yaml`` (``rosbag2_bagfile_information``, version 9).

Crash tolerance
    The writer keeps only the open chunk in memory and writes every finished
    chunk (with its message indexes) straight to the file descriptor, with
    no user-space buffer. A chunk is finished when it holds ``chunk_size``
    bytes or has been open for ``chunk_interval_s`` of wall time, whichever
    comes first; so a writer killed with SIGKILL loses at most its open
    chunk (at most ``chunk_interval_s`` of data) and leaves a file that
    :class:`BagReader` reads up to the last complete chunk.

Damage tolerance
    :class:`BagReader` (:mod:`aeroelastic_control.bag_reader`, importable
    from here) reads each file front to back (it needs neither the summary
    nor the footer), checks the chunk CRCs, skips a damaged chunk or stretch
    of garbage and goes on with the next intact record, keeps every message
    it can trust and reports what was lost in :attr:`BagReader.problems`
    (human-readable sentences) instead of raising. Only a bag that cannot be
    read at all (missing, not MCAP, unreadable) raises :class:`BagError`.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import struct
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message

from aeroelastic_control.core.errors import ConfigError

__all__ = [
    "BagError",
    "BagMessage",
    "BagReader",
    "BagWriter",
    "Bag",
    "TopicInfo",
    "message_definition",
    "message_class",
    "type_name_of",
    "qos_to_dicts",
    "read_bag",
    "default_qos",
]

METADATA_VERSION = 9
"""rosbag2 metadata version written to ``metadata.yaml`` (what Jazzy and Kilted write)."""
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
_SEPARATOR = "=" * 80
_MCAP_MAGIC = b"\x89MCAP0\r\n"


class BagError(ConfigError):
    """A bag cannot be written or read at all (exists already, missing, not MCAP, unknown type).

    Subclasses :class:`ConfigError` because it is nearly always a wrong path
    given by the user: the command line prints it and exits with 2. Damage
    inside a readable bag is not an exception: see :attr:`BagReader.problems`.
    """


# --------------------------------------------------------------------------- message types

_PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
                         "int32", "uint32", "int64", "uint64", "string", "wstring"})
# Field types of a .msg text: the same expression rosbag2_storage_mcap uses, so that the
# dependencies (and hence the concatenated schema text) come out identical.
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_TYPE_NAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:msg/)?([a-zA-Z][a-zA-Z0-9_]*)$")


def _split_type(name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``(pkg, Type)``; BagError if not a message type name."""
    m = _TYPE_NAME.match(name)
    if m is None:
        raise BagError(f"not a ROS 2 message type name: {name!r} (expected pkg/msg/Type)")
    return m.group(1), m.group(2)


def type_name_of(msgtype: type | str) -> str:
    """Canonical ``pkg/msg/Type`` of a message class or a type name."""
    if isinstance(msgtype, str):
        pkg, name = _split_type(msgtype)
        return f"{pkg}/msg/{name}"
    module = getattr(msgtype, "__module__", "")
    if ".msg" not in module:
        raise BagError(f"{msgtype!r} is not a ROS 2 message class")
    return f"{module.split('.')[0]}/msg/{msgtype.__name__}"


def message_class(msgtype: str) -> type:
    """The Python class of message type ``pkg/msg/Type`` (imported from ``pkg.msg``)."""
    pkg, name = _split_type(msgtype)
    try:
        cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise BagError(f"message type {msgtype} is not installed (no Python module {pkg}.msg.{name})") from None
    return cls


def _share_dirs(package: str) -> list[Path]:
    """Candidate ``share/<package>`` directories: the ament index first, then this interpreter's prefix.

    The PyPI ROS wheels install .msg files under ``<venv>/share`` but do not
    put the venv on ``AMENT_PREFIX_PATH``; looking there too saves every user
    from setting it.
    """
    out: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory

        out.append(Path(get_package_share_directory(package)))
    except Exception:  # PackageNotFoundError, or no AMENT_PREFIX_PATH at all
        pass
    for prefix in dict.fromkeys((sys.prefix, sys.base_prefix)):
        out.append(Path(prefix) / "share" / package)
    return out


def _interface_file(package: str, name: str, suffix: str) -> Path | None:
    for share in _share_dirs(package):
        path = share / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


_DEFINITION_CACHE: dict[str, str] = {}


def message_definition(msgtype: type | str) -> str:
    """Full ``ros2msg`` schema text of a message type, as rosbag2's MCAP storage plugin writes it.

    The root ``.msg`` text, then for each dependency (sorted, depth first,
    each once) ``"\\n" + 80 * "=" + "\\nMSG: pkg/Type\\n"`` and its text.

    Raises
    ------
    BagError
        If a ``.msg`` file cannot be found (package not installed).
    """
    root = type_name_of(msgtype)
    if root in _DEFINITION_CACHE:
        return _DEFINITION_CACHE[root]
    seen: set[str] = set()

    def text_of(name: str) -> str:
        pkg, typ = _split_type(name)
        path = _interface_file(pkg, typ, ".msg")
        if path is None:
            raise BagError(f"no .msg definition found for {name} (looked in {', '.join(map(str, _share_dirs(pkg)))})")
        return path.read_text(encoding="utf-8")

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"message definition of {root} nests too deep")
        pkg, _ = _split_type(name)
        text = text_of(name)
        deps: set[str] = set()
        for m in _MSG_FIELD_TYPE.finditer(text):
            t = m.group(1)
            if t in _PRIMITIVES:
                continue
            deps.add(t if "/" in t else f"{pkg}/{t}")
        result = text
        for dep in sorted(deps):
            if dep not in seen:
                seen.add(dep)
                result += f"\n{_SEPARATOR}\nMSG: {dep}\n" + append(dep, depth - 1)
        return result

    full = append(root, 50)
    _DEFINITION_CACHE[root] = full
    return full


def type_description_hash(msgtype: type | str) -> str:
    """RIHS01 hash of a message type from its installed ``.json`` type description ("" if not installed)."""
    name = type_name_of(msgtype)
    pkg, typ = _split_type(name)
    path = _interface_file(pkg, typ, ".json")
    if path is None:
        return ""
    try:
        for entry in json.loads(path.read_text(encoding="utf-8")).get("type_hashes", []):
            if entry.get("type_name") == name:
                return str(entry.get("hash_string", ""))
    except (OSError, ValueError):
        pass
    return ""


def _header_first(cls: type) -> bool:
    """True when the type's first field is a ``std_msgs/Header`` (its stamp is then at a fixed CDR offset)."""
    try:
        fields = list(cls.get_fields_and_field_types().items())  # type: ignore[attr-defined]
    except AttributeError:
        return False
    return bool(fields) and fields[0] == ("header", "std_msgs/Header")


def _cdr_header_stamp_ns(data: bytes | memoryview) -> int | None:
    """Header stamp (ns) of a CDR message whose first field is a std_msgs/Header, or None if too short."""
    if len(data) < 12:
        return None
    little = data[1] & 1  # encapsulation id: 0x0000 CDR_BE, 0x0001 CDR_LE (and PL_CDR variants alike)
    sec, nanosec = struct.unpack_from("<iI" if little else ">iI", data, 4)
    return sec * 1_000_000_000 + nanosec


# rclpy's serialize_message (rmw_fastrtps) sets the buffer length to Fast CDR's
# *estimated* size, which can exceed the bytes actually serialised: a
# JointState comes out 4 bytes too long. Recorded wire payloads are exact, and
# strict readers (rosbags) reject more than 3 bytes of trailing padding, so the
# writer cuts every payload to the end of its last field, found by walking the
# type's layout over the bytes (XCDR1: alignment relative to the body, at most 8).
_BASIC_SIZES = {"boolean": 1, "octet": 1, "char": 1, "uint8": 1, "int8": 1, "int16": 2, "uint16": 2,
                "int32": 4, "uint32": 4, "float": 4, "int64": 8, "uint64": 8, "double": 8, "wchar": 2}


def _cdr_end(data: bytes | memoryview, cls: type) -> int | None:
    """Offset just past the last field of a CDR message of class ``cls`` in ``data``, or None if unknown."""
    from rosidl_parser import definition as d

    little = bool(data[1] & 1)
    u32 = struct.Struct("<I" if little else ">I")
    body = 4

    def align(off: int, n: int) -> int:
        n = min(n, 8)
        return off + (-(off - body)) % n

    def count(off: int) -> tuple[int, int]:
        off = align(off, 4)
        if off + 4 > len(data):
            raise IndexError("sequence length beyond the data")
        return u32.unpack_from(data, off)[0], off + 4

    def walk_type(t: Any, off: int) -> int:
        if isinstance(t, d.BasicType):
            n = _BASIC_SIZES[t.typename]
            return align(off, n) + n
        if isinstance(t, d.AbstractWString):
            raise NotImplementedError("wstring")
        if isinstance(t, d.AbstractString):
            n, off = count(off)
            return off + n
        if isinstance(t, d.NamespacedType):
            nested = getattr(importlib.import_module(".".join(t.namespaces)), t.name)
            return walk_msg(nested, off)
        if isinstance(t, (d.Array, d.AbstractSequence)):
            if isinstance(t, d.Array):
                n = t.size
            else:
                n, off = count(off)
            vt = t.value_type
            if isinstance(vt, d.BasicType):
                size = _BASIC_SIZES[vt.typename]
                return (align(off, size) + n * size) if n else off
            for _ in range(n):
                off = walk_type(vt, off)
            return off
        raise NotImplementedError(type(t).__name__)

    def walk_msg(c: type, off: int) -> int:
        for t in c.SLOT_TYPES:  # type: ignore[attr-defined]
            off = walk_type(t, off)
        return off

    try:
        end = walk_msg(cls, body)
    except Exception:
        return None
    return end if end <= len(data) else None


# --------------------------------------------------------------------------- QoS

def qos_to_dicts(qos: QoSProfile | Mapping[str, Any] | Sequence[QoSProfile | Mapping[str, Any]] | None
                 ) -> list[dict[str, Any]]:
    """Offered QoS profiles as rosbag2 version 9 writes them (policy names in lower case, durations as sec/nsec).

    ``qos`` is one rclpy :class:`QoSProfile`, one already-converted dict, or a
    sequence of them (one per publisher); None gives an empty list.
    """
    if qos is None:
        return []
    items: Sequence[Any] = [qos] if isinstance(qos, (QoSProfile, Mapping)) else list(qos)
    out: list[dict[str, Any]] = []
    for item in items:
        if isinstance(item, Mapping):
            out.append(dict(item))
            continue
        if not isinstance(item, QoSProfile):
            raise BagError(f"offered QoS must be rclpy QoSProfile or dict, got {type(item).__name__}")

        def duration(d: Any) -> dict[str, int]:
            ns = int(d.nanoseconds)
            return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

        out.append({
            "history": item.history.name.lower(),
            "depth": int(item.depth),
            "reliability": item.reliability.name.lower(),
            "durability": item.durability.name.lower(),
            "deadline": duration(item.deadline),
            "lifespan": duration(item.lifespan),
            "liveliness": item.liveliness.name.lower(),
            "liveliness_lease_duration": duration(item.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(item.avoid_ros_namespace_conventions),
        })
    return out


def default_qos(topic: str) -> QoSProfile | None:
    """The QoS the stack's publishers offer on ``topic`` (SPEC §3, from :mod:`interfaces`), or None if not ours."""
    from aeroelastic_control import interfaces as ifc
    from aeroelastic_control.core import contract

    if topic in (contract.STATE_TOPIC, contract.FLAP_APPLIED_TOPIC):
        return ifc.STATE_QOS
    if topic == contract.FLAP_CMD_TOPIC or (topic.startswith("/controllers/") and topic.endswith("/flap_cmd")):
        return ifc.COMMAND_QOS
    if topic in (contract.PITCH_REF_TOPIC, contract.ACTIVE_CONTROLLER_TOPIC):
        return ifc.LATCHED_QOS
    if topic == contract.CLOCK_TOPIC:
        return ifc.CLOCK_QOS
    if topic == contract.DIAGNOSTICS_TOPIC:
        return ifc.DIAGNOSTICS_QOS
    return None


def _yaml_dump(value: Any) -> str:
    return yaml.safe_dump(value, sort_keys=False, default_flow_style=False)


# --------------------------------------------------------------------------- writer

class _DirectFile:
    """Write-only file on a raw descriptor: every ``write`` reaches the kernel at once.

    The MCAP writer hands over whole records (a finished chunk and its
    indexes) in one call; with no user-space buffer in between, a SIGKILL
    right after it cannot lose them. Deliberately not an ``io.RawIOBase``
    (the MCAP writer would wrap one in a ``BufferedWriter``).
    """

    def __init__(self, path: Path, *, fsync: bool) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0
        self._fsync = fsync

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
            self._pos += n
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        if self._fsync:
            os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


@dataclass
class _Channel:
    id: int
    topic: str
    msgtype: str
    cls: type
    header_first: bool
    qos: list[dict[str, Any]]
    type_hash: str
    count: int = 0


class BagWriter:
    """Write a rosbag2-style MCAP bag directory; a context manager.

    Parameters
    ----------
    path:
        Bag directory to create. It must not exist (an existing bag is never
        overwritten); its parent is created if needed.
    chunk_size:
        A chunk is finished once it holds this many bytes (> 0). Small
        chunks bound what a crash can lose.
    chunk_interval_s:
        ... or once it has been open this long, s of wall time (> 0), so a
        slow stream is not held in memory either.
    compression:
        Chunk compression: ``"none"`` (default; fastest, best for recovery),
        ``"zstd"`` or ``"lz4"``.
    fsync:
        Also ``fsync`` after every chunk (survives power loss, not just a
        killed process; slower).
    custom_data:
        String key-values stored as ``custom_data`` in ``metadata.yaml``.

    Examples
    --------
    >>> with BagWriter("run1") as bag:                       # doctest: +SKIP
    ...     bag.write("/aeroelastic/state", msg, log_time_ns=time.time_ns())
    """

    def __init__(self, path: str | os.PathLike[str], *, chunk_size: int = 32 * 1024,
                 chunk_interval_s: float = 1.0, compression: str = "none", fsync: bool = False,
                 custom_data: Mapping[str, str] | None = None) -> None:
        from mcap.writer import CompressionType, Writer

        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size <= 0:
            raise BagError(f"chunk_size must be an integer > 0 bytes, got {chunk_size!r}")
        if not (isinstance(chunk_interval_s, (int, float)) and chunk_interval_s > 0):
            raise BagError(f"chunk_interval_s must be > 0 s, got {chunk_interval_s!r}")
        kinds = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}
        if compression not in kinds:
            raise BagError(f"compression must be one of {', '.join(kinds)}, got {compression!r}")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"bag {str(self.path)!r} already exists; refusing to overwrite it")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.path.mkdir()
        except FileExistsError:  # created by someone else between the check and here
            raise BagError(f"bag {str(self.path)!r} already exists; refusing to overwrite it") from None
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._compression = compression
        self._chunk_size = chunk_size
        self._chunk_interval = float(chunk_interval_s)
        self._file = _DirectFile(self.mcap_path, fsync=fsync)
        # Chunks are finished by this class (size or age) through Writer.flush(); older mcap
        # releases have no flush(), then the writer's own size limit is the only trigger.
        self._can_flush = hasattr(Writer, "flush")
        self._writer = Writer(self._file, chunk_size=(1 << 62) if self._can_flush else chunk_size,
                              compression=kinds[compression])
        self._writer.start(profile=PROFILE, library="aeroelastic_control bag.py (mcap-python)")
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, _Channel] = {}
        self._open_bytes = 0
        self._open_since: float | None = None
        self.chunks_written = 0
        """Chunks finished so far (each is on disk once counted)."""
        self.message_count = 0
        self._t_min: int | None = None
        self._t_max: int | None = None
        self._closed = False

    # ------------------------------------------------------------------ topics
    def add_topic(self, topic: str, msgtype: type | str, *,
                  qos: QoSProfile | Mapping[str, Any] | Sequence[Any] | None = None) -> None:
        """Register ``topic`` with message type ``msgtype`` (class or ``pkg/msg/Type``).

        ``qos`` is the QoS offered by the topic's publishers (one profile or
        one per publisher); by default the stack's own profile for that topic
        (:func:`default_qos`). Registering the same topic again with the same
        type does nothing; with another type it raises :class:`BagError`.
        """
        name = type_name_of(msgtype)
        with self._lock:
            self._check_open()
            existing = self._channels.get(topic)
            if existing is not None:
                if existing.msgtype != name:
                    raise BagError(f"topic {topic} is already recorded as {existing.msgtype}, not {name}")
                return
            cls = msgtype if isinstance(msgtype, type) else message_class(name)
            if qos is None:
                qos = default_qos(topic)
            profiles = qos_to_dicts(qos)
            if name not in self._schemas:
                self._schemas[name] = self._writer.register_schema(
                    name=name, encoding=SCHEMA_ENCODING, data=message_definition(name).encode("utf-8"))
            type_hash = type_description_hash(name)
            metadata = {"offered_qos_profiles": _yaml_dump(profiles) if profiles else "",
                        "topic_type_hash": type_hash}
            cid = self._writer.register_channel(topic=topic, message_encoding=MESSAGE_ENCODING,
                                                schema_id=self._schemas[name], metadata=metadata)
            self._channels[topic] = _Channel(cid, topic, name, cls, _header_first(cls), profiles, type_hash)

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics: name -> ``pkg/msg/Type``."""
        return {t: c.msgtype for t, c in self._channels.items()}

    # ------------------------------------------------------------------ messages
    def write(self, topic: str, message: Any, *, log_time_ns: int | None = None,
              publish_time_ns: int | None = None) -> None:
        """Serialise ``message`` and append it to ``topic`` (registered on first use with its class).

        Parameters
        ----------
        log_time_ns:
            Receive time, ns since the epoch (default: now, ``time.time_ns()``).
        publish_time_ns:
            Default: the header stamp for types that start with a header, else
            ``log_time_ns``.
        """
        if topic not in self._channels:
            self.add_topic(topic, type(message))
        self.write_serialized(topic, serialize_message(message), log_time_ns=log_time_ns,
                              publish_time_ns=publish_time_ns)

    def write_serialized(self, topic: str, data: bytes, *, log_time_ns: int | None = None,
                         publish_time_ns: int | None = None) -> None:
        """Append already CDR-serialised ``data`` (e.g. from a ``raw=True`` subscription) to a registered topic.

        Times as in :meth:`write`; the header stamp is read from the CDR bytes.
        """
        with self._lock:
            self._check_open()
            ch = self._channels.get(topic)
            if ch is None:
                raise BagError(f"topic {topic} is not registered; call add_topic() first")
            log_time = time.time_ns() if log_time_ns is None else int(log_time_ns)
            if publish_time_ns is None:
                stamp = _cdr_header_stamp_ns(data) if ch.header_first else None
                publish_time_ns = log_time if stamp is None or stamp < 0 else stamp
            end = _cdr_end(data, ch.cls) if len(data) >= 4 else None
            payload = bytes(data[:end]) if end is not None else bytes(data)
            ch.count += 1
            self._writer.add_message(channel_id=ch.id, log_time=log_time, data=payload,
                                     publish_time=int(publish_time_ns), sequence=ch.count)
            self.message_count += 1
            self._t_min = log_time if self._t_min is None else min(self._t_min, log_time)
            self._t_max = log_time if self._t_max is None else max(self._t_max, log_time)
            if self._can_flush:
                now = time.monotonic()
                if self._open_since is None:
                    self._open_since = now
                self._open_bytes += len(payload) + 31  # message record overhead: opcode, length, fixed fields
                if self._open_bytes >= self._chunk_size or now - self._open_since >= self._chunk_interval:
                    self._finish_chunk()

    def flush(self) -> None:
        """Finish the open chunk now (it is on disk when this returns)."""
        with self._lock:
            self._check_open()
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        if self._open_since is None:
            return
        self._writer.flush()  # type: ignore[attr-defined]
        self._open_bytes = 0
        self._open_since = None
        self.chunks_written += 1

    # ------------------------------------------------------------------ closing
    def close(self) -> None:
        """Finish the last chunk, write the MCAP summary and footer, then ``metadata.yaml``. Idempotent."""
        with self._lock:
            if self._closed:
                return
            if self._can_flush:
                self._finish_chunk()
            info = self.metadata()
            self._writer.add_metadata("rosbag2", {"serialized_metadata": _yaml_dump(info)})
            self._writer.finish()
            self._file.flush()
            self._file.close()
            self._closed = True
        meta = self.path / "metadata.yaml"
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(_yaml_dump({"rosbag2_bagfile_information": info}), encoding="utf-8")
        tmp.replace(meta)  # atomic: a reader never sees half a metadata file

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping for the messages written so far."""
        start = self._t_min or 0
        duration = (self._t_max - self._t_min) if self._t_min is not None and self._t_max is not None else 0
        fname = self.mcap_path.name
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": c.topic, "type": c.msgtype, "serialization_format": MESSAGE_ENCODING,
                                    "offered_qos_profiles": c.qos, "type_description_hash": c.type_hash},
                 "message_count": c.count}
                for c in self._channels.values()],
            # Chunk compression is internal to the MCAP file: rosbag2 reports no bag-level compression then.
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [fname],
            "files": [{"path": fname, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": self.message_count}],
            "custom_data": dict(self.custom_data) if self.custom_data else None,
            "ros_distro": os.environ.get("ROS_DISTRO", "kilted"),
        }

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {str(self.path)!r} is closed")

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        # Close properly even when the body raised: what was recorded up to the
        # error is exactly what a user wants to look at.
        self.close()


# --------------------------------------------------------------------------- reader

_READER_NAMES = frozenset({"Bag", "BagMessage", "BagReader", "TopicInfo", "read_bag"})


def __getattr__(name: str) -> Any:
    """The reader lives in :mod:`aeroelastic_control.bag_reader`; its names are importable from here too."""
    if name in _READER_NAMES:
        from aeroelastic_control import bag_reader

        return getattr(bag_reader, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
