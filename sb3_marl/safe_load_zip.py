"""
Reading a saved zip as untrusted input, for the safe loader (:mod:`sb3_marl.safe_load`).

Nothing is extracted: members are read into memory, each refused by its uncompressed size before it is read (the
central directory's size is also the most ``zipfile`` returns for a member), and the members the loader reads are
refused together when their sizes add up to more than :data:`MAX_TOTAL_BYTES`. A zip of more than :data:`MAX_MEMBERS`
members, or whose central directory is larger than :data:`MAX_DIRECTORY_BYTES`, is refused from its end record, before
``zipfile`` builds an entry per member. A member name that is a path out of the zip is refused. A file that is not a
zip, a truncated zip, a cut member or a bad CRC is a :class:`BrokenModelFileError` that says so (fetching or saving the
file again is the fix, not ``--unsafe-load``).
"""

from __future__ import annotations

import contextlib
import json
import struct
import zipfile
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path, PurePosixPath
from typing import IO, Any

from sb3_marl.safe_load_codec import UnsafeModelFileError

__all__ = [
    "MAX_DIRECTORY_BYTES",
    "MAX_JSON_MEMBER_BYTES",
    "MAX_MEMBERS",
    "MAX_TENSOR_MEMBER_BYTES",
    "MAX_TOTAL_BYTES",
    "BrokenModelFileError",
    "check_budget",
    "check_member_names",
    "check_torch_members",
    "open_zip",
    "read_json",
    "read_member",
]

#: Largest ``data`` or metadata member read (JSON; the last observations are in it, base64-encoded).
MAX_JSON_MEMBER_BYTES = 64 * 2**20
#: Largest ``.pth`` member read (uncompressed): a zip bomb is refused before it fills memory.
MAX_TENSOR_MEMBER_BYTES = 1 * 2**30
#: Largest sum of the uncompressed sizes of the members the loader reads (``data``, metadata, ``.pth``): far above
#: any model of this package (kilobytes to a few megabytes), low enough that the copy the loader holds, the tensors
#: and the network built from them fit in memory.
MAX_TOTAL_BYTES = 512 * 2**20
#: Most members a zip may have: a saved model has about ten (``data``, a few ``.pth``, the version files, metadata).
MAX_MEMBERS = 1000
#: Largest central directory read (its entries are what ``zipfile`` holds in memory, one object per member).
MAX_DIRECTORY_BYTES = 1 * 2**20
#: What ``zipfile`` raises for a damaged archive: bad central directory, CRC mismatch, cut or corrupt deflate stream,
#: unknown compression method.
_BROKEN = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError)
_CHUNK = 2**20


class BrokenModelFileError(ValueError):
    """A file that is not a zip, or a zip that is truncated or corrupted (cut member, bad CRC)."""


def _broken(path: Any, err: BaseException) -> BrokenModelFileError:
    try:
        with open(path, "rb") as file:
            magic = file.read(4)
    except (OSError, TypeError):
        magic = b"PK"
    if not magic.startswith(b"PK"):
        what = "it is empty" if not magic else f"it starts with {magic!r}"
        return BrokenModelFileError(
            f"{path} is not a zip file ({what}): a saved model is the .zip that model.save or train.py writes"
        )
    return BrokenModelFileError(
        f"{path} is not a valid zip file (truncated or corrupted download?): {err}. Fetch or save it again"
    )


@contextlib.contextmanager
def open_zip(path: str | Path) -> Iterator[zipfile.ZipFile]:
    """
    Open a zip for reading; a damaged archive, found on opening or while reading a member inside the ``with``
    block, raises :class:`BrokenModelFileError`.

    :param path: the zip
    :return: the open archive (context manager)
    """
    try:
        _check_directory(path)
        with zipfile.ZipFile(path) as archive:
            _check_start(archive, path)
            yield archive
    except _BROKEN as err:
        raise _broken(path, err) from err


_END = struct.Struct("<4s4H2LH")  # end of central directory record (APPNOTE 4.3.16)
_END64_LOCATOR = struct.Struct("<4sLQL")  # zip64 end of central directory locator (4.3.15)
_END64 = struct.Struct("<4sQ2H2L4Q")  # zip64 end of central directory record (4.3.14)


def _directory_extent(path: Any) -> tuple[int, int] | None:
    """
    :return: the member count and the central directory's size that the zip's end record declares (its zip64
        record's when it has one), or ``None`` when no end record is found (``zipfile`` then says why)
    """
    try:
        with open(path, "rb") as file:
            file.seek(0, 2)
            size = file.tell()
            start = max(0, size - _END.size - 0xFFFF)  # the record ends the file, after a comment of up to 64 KiB
            file.seek(start)
            tail = file.read()
            at = tail.rfind(b"PK\x05\x06")
            if at < 0 or len(tail) - at < _END.size:
                return None
            fields = _END.unpack_from(tail, at)
            count, directory = fields[4], fields[5]
            locator = start + at - _END64_LOCATOR.size
            if locator >= 0:
                file.seek(locator)
                signature, _, offset, _ = _END64_LOCATOR.unpack(file.read(_END64_LOCATOR.size))
                if signature == b"PK\x06\x07":
                    file.seek(offset)
                    record = file.read(_END64.size)
                    if len(record) == _END64.size and record[:4] == b"PK\x06\x06":
                        fields64 = _END64.unpack(record)
                        count, directory = fields64[7], fields64[8]
    except (OSError, TypeError):  # unreadable or not a path (a file object): zipfile reports it
        return None
    return count, directory


def _check_directory(path: Any) -> None:
    """Refuse a zip whose end record declares more than :data:`MAX_MEMBERS` members or too large a directory."""
    extent = _directory_extent(path)
    if extent is None:
        return
    count, directory = extent
    if count > MAX_MEMBERS or directory > MAX_DIRECTORY_BYTES:
        raise UnsafeModelFileError(
            f"{path} declares {count} members in a {directory}-byte central directory, more than the {MAX_MEMBERS} "
            f"members or {MAX_DIRECTORY_BYTES} bytes a saved model may have (about ten members): refusing the file"
        )


def _check_start(archive: zipfile.ZipFile, path: Any) -> None:
    """
    A zip whose members do not start at its first byte is a cut one: its own central directory (at the end) is
    gone, and ``zipfile`` found that of an archive inside it (a ``.pth`` member is itself a zip, stored as it is).
    """
    offsets = [info.header_offset for info in archive.infolist()]
    if len(offsets) > MAX_MEMBERS:  # the end record understated its count
        raise UnsafeModelFileError(
            f"{path} has {len(offsets)} members, more than the {MAX_MEMBERS} a saved model may have (about ten): "
            "refusing the file"
        )
    if not offsets:
        raise BrokenModelFileError(f"{path} is an empty zip, not a saved model")
    if min(offsets) != 0:
        raise _broken(path, zipfile.BadZipFile("its central directory is missing (the file ends early)"))


def check_member_names(archive: zipfile.ZipFile, path: Any) -> list[str]:
    """
    :param archive: the open zip
    :param path: the zip's name, for error messages
    :return: the member names
    :raises UnsafeModelFileError: for a member whose name is a path out of the zip (absolute, ``..``, backslash or
        drive), or a name given twice
    """
    names = archive.namelist()
    for name in names:
        parts = PurePosixPath(name).parts
        if name.startswith("/") or "\\" in name or ":" in name or ".." in parts:
            raise UnsafeModelFileError(
                f"{path}: member name {name!r} is a path out of the zip (absolute, '..', backslash or drive); "
                "a zip saved by SB3 has none: refusing the file"
            )
    if len(set(names)) != len(names):
        twice = sorted({name for name in names if names.count(name) > 1})
        raise UnsafeModelFileError(f"{path}: members {twice} appear twice (an edited zip): refusing the file")
    return names


def _too_big(path: Any, name: str, max_bytes: int) -> str:
    return f"{path}: member {name!r} is larger than {max_bytes} bytes uncompressed; refusing to read it (zip bomb?)"


def check_budget(archive: zipfile.ZipFile, caps: dict[str, int], path: Any, max_total_bytes: int = MAX_TOTAL_BYTES) -> None:
    """
    Refuse, from the central directory alone (nothing is decompressed), members above their cap and a total above
    the budget.

    :param archive: the open zip
    :param caps: member name -> largest uncompressed size accepted (the members the loader will read)
    :param path: the zip's name, for error messages
    :param max_total_bytes: largest sum of the uncompressed sizes of those members
    :raises UnsafeModelFileError: naming the member, or the total
    """
    total = 0
    for name, cap in caps.items():
        size = archive.getinfo(name).file_size
        if size > cap:
            raise UnsafeModelFileError(f"{_too_big(path, name, cap)} (declared {size} bytes)")
        total += size
    if total > max_total_bytes:
        raise UnsafeModelFileError(
            f"{path}: the members the loader reads ({', '.join(sorted(caps))}) add up to {total} bytes uncompressed, "
            f"over the {max_total_bytes}-byte budget; refusing to read them (zip bomb?)"
        )


@contextlib.contextmanager
def _open_member(archive: zipfile.ZipFile, name: str, path: Any) -> Iterator[IO[bytes]]:
    try:
        member = archive.open(name)
    except RuntimeError as err:  # zipfile's "File ... is encrypted, password required"
        raise BrokenModelFileError(f"{path}: member {name!r} cannot be read ({err})") from err
    with member:
        yield member


def _chunks(archive: zipfile.ZipFile, name: str, max_bytes: int, path: Any) -> Iterator[bytes]:
    """The member's bytes in chunks, refused by its declared size first and again while reading."""
    info = archive.getinfo(name)
    if info.file_size > max_bytes:
        raise UnsafeModelFileError(f"{_too_big(path, name, max_bytes)} (declared {info.file_size} bytes)")
    total = 0
    with _open_member(archive, name, path) as member:
        while chunk := member.read(_CHUNK):
            total += len(chunk)
            if total > max_bytes:
                raise UnsafeModelFileError(_too_big(path, name, max_bytes))
            yield chunk


def check_torch_members(archive: zipfile.ZipFile, names: Iterable[str], path: Any) -> None:
    """
    :raises BrokenModelFileError: for a ``.pth`` member that is not in torch's zip format (what ``th.save`` writes;
        its older pickle format is not read)
    """
    for name in names:
        with _open_member(archive, name, path) as member:
            if member.read(4) != b"PK\x03\x04":
                raise BrokenModelFileError(f"{path}: tensor member {name!r} is not a torch file (th.save's zip format)")


def read_member(archive: zipfile.ZipFile, name: str, max_bytes: int, path: Any = "zip") -> bytes:
    """
    Read one member into memory, refusing it by its size before reading (and again while reading).

    :param archive: the open zip
    :param name: the member
    :param max_bytes: largest uncompressed size accepted
    :param path: the zip's name, for error messages
    :return: the member's bytes
    :raises UnsafeModelFileError: when the member is larger than ``max_bytes``
    :raises BrokenModelFileError: for a cut member or a bad CRC
    """
    try:
        return b"".join(_chunks(archive, name, max_bytes, path))
    except _BROKEN as err:
        raise _broken(path, err) from err


def read_json(archive: zipfile.ZipFile, name: str, max_bytes: int, path: Any) -> dict[str, Any]:
    """
    :param archive: the open zip
    :param name: a JSON member
    :param max_bytes: largest uncompressed size accepted
    :param path: the zip's name, for error messages
    :return: the member's JSON object
    :raises BrokenModelFileError: when the member is not a JSON object
    """
    raw = read_member(archive, name, max_bytes, path)
    try:
        value = json.loads(raw)
    except (ValueError, RecursionError) as err:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise BrokenModelFileError(f"{path}: member {name!r} is not valid JSON ({type(err).__name__}: {err})") from err
    if not isinstance(value, dict):
        raise BrokenModelFileError(f"{path}: member {name!r} is not a JSON object")
    return value
