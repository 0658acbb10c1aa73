"""High-speed camera files as uploads: a Phantom ``.cine``, a Photron ``.mraw`` with its ``.cih``.

Two media types (or the ``format=`` query parameter of the upload):

``application/x-phantom-cine`` (``format=cine``)
    The ``.cine`` file as the raw request body.
``application/x-photron-mraw`` (``format=mraw``; ``application/x-tar`` is accepted with it)
    An uncompressed POSIX tar (``tar -cf drop.tar drop.cih drop.mraw``)
    holding exactly two regular files: the header (``.cih`` or ``.cihx``)
    and the image data (``.mraw``), in any order. Nothing else: no
    directories, links, devices or compression.

The body has been streamed to a temporary file under the upload limit
(413) before anything here runs. The file is read with
`acquisition.read_camera_file` (frames stay on disk: a memory map or
`LazyFrames`), its decoded size is checked against the memory budget
(``max_decoded_bytes``, 422) and its metadata with `check_recording_meta`;
the store then writes its HDF5 64 frames at a time, with the camera's
metadata (make, model, serial, exposure, frame rate, bit depth, trigger
time, source file name and sha256) under ``/entry/instrument/camera``.
A tar's two members are copied out (bounded by the tar's own size) into
``<upload>.parts/`` under fixed names, which `discard` removes with the
upload. Errors name what is wrong with the file, by the client's file name,
never a server path.
"""

from __future__ import annotations

import os
import re
import shutil
import tarfile
from pathlib import Path

import acquisition
from api.core import InvalidInput, UnsupportedMediaType

CINE_MEDIA_TYPE = "application/x-phantom-cine"
MRAW_MEDIA_TYPE = "application/x-photron-mraw"
CAMERA_MEDIA_TYPES = (CINE_MEDIA_TYPE, MRAW_MEDIA_TYPE)
MRAW_INSTALL = 'pip install ".[mraw]"'
_MAX_HEADER_BYTES = 1 << 20  # a .cih is a few kB
_MAX_TAR_MEMBERS = 2
_SAFE_NAME = re.compile(r"[^A-Za-z0-9._ -]")


def parts_dir(upload: Path) -> Path:
    """The directory a tar upload's members are copied to (removed with the upload)."""
    return upload.with_name(upload.name + ".parts")


def client_file_name(filename: str | None, default: str) -> str:
    """The client's file name, reduced to a safe base name (no directories), or `default`."""
    if not filename:
        return default
    name = _SAFE_NAME.sub("_", filename.replace("\\", "/").rsplit("/", 1)[-1]).strip(" .")
    return name[:200] or default


def _readable(error: Exception, paths: dict[Path, str]) -> str:
    """An acquisition error's text with server paths replaced by the client's file names."""
    text = str(error)
    for path, name in paths.items():
        text = text.replace(repr(os.fspath(path)), repr(name)).replace(os.fspath(path), name)
    return text


def _mraw_members(path: Path) -> tuple[tarfile.TarFile, tarfile.TarInfo, tarfile.TarInfo]:
    """The open tar and its (header, data) members, checked before anything is copied."""
    try:
        archive = tarfile.open(path, mode="r:")  # uncompressed only
    except (tarfile.TarError, OSError, EOFError):
        raise InvalidInput(
            "body: a Photron upload must be an uncompressed tar holding the .cih (or .cihx) "
            "and the .mraw (tar -cf drop.tar drop.cih drop.mraw); this is not one") from None
    try:
        members = []
        for member in archive:
            members.append(member)
            if len(members) > _MAX_TAR_MEMBERS:
                break
    except (tarfile.TarError, OSError, EOFError):
        archive.close()
        raise InvalidInput("body: the Photron tar is truncated or corrupt") from None
    names = [m.name for m in members]
    headers = [m for m in members if m.name.lower().endswith((".cih", ".cihx"))]
    data = [m for m in members if m.name.lower().endswith(".mraw")]
    problem = None
    if len(members) != 2 or len(headers) != 1 or len(data) != 1:
        problem = (f"must hold exactly one .cih (or .cihx) and one .mraw, holds "
                   f"{names[:_MAX_TAR_MEMBERS]}{' and more' if len(members) > 2 else ''}")
    elif not all(m.isreg() for m in members):
        problem = "members must be regular files (no links, directories or devices)"
    elif headers[0].size > _MAX_HEADER_BYTES:
        problem = f"the header {headers[0].name!r} is over {_MAX_HEADER_BYTES} bytes"
    elif any(m.offset_data + m.size > path.stat().st_size for m in members):
        problem = "is truncated (a member ends past the end of the upload)"
    if problem is not None:
        archive.close()
        raise InvalidInput(f"body: the Photron tar {problem}")
    return archive, headers[0], data[0]


def _copy_member(archive: tarfile.TarFile, member: tarfile.TarInfo, target: Path) -> None:
    source = archive.extractfile(member)
    if source is None:
        raise InvalidInput(f"body: the Photron tar member {member.name!r} cannot be read")
    try:
        with source, open(target, "wb") as sink:
            shutil.copyfileobj(source, sink, 1 << 20)
    except (tarfile.TarError, EOFError):
        raise InvalidInput(f"body: the Photron tar member {member.name!r} is truncated") from None


def read_camera_upload(path: Path, kind: str, *, filename: str | None = None):
    """A received camera-file upload as a `Recording` (frames still on disk).

    Parameters
    ----------
    path : Path
        The received upload (a temporary file).
    kind : str
        ``CINE_MEDIA_TYPE`` or ``MRAW_MEDIA_TYPE``.
    filename : str or None
        The client's name of the .cine (kept as ``camera.source_file``);
        a tar's member names are used for Photron files.

    Returns
    -------
    Recording
        As `acquisition.read_camera_file`, ``meta["source"]`` and the
        camera's file names those of the client.

    Raises
    ------
    InvalidInput
        Unreadable, truncated or corrupt file, naming what is wrong.
    UnsupportedMediaType
        A Photron upload on a server without pyMRAW (naming the extra).
    """
    if kind == CINE_MEDIA_TYPE:
        name = client_file_name(filename, "upload.cine")
        names = {path: name}
        try:
            recording = acquisition.read_camera_file(path, file_format="cine")
        except ValueError as error:  # RecordingFormatError and its kin
            raise InvalidInput(f"body: not a readable Phantom .cine file: "
                               f"{_readable(error, names)}") from None
        camera = dict(recording.meta.get("camera") or {})
        camera["source_file"] = name
    else:
        archive, header_member, data_member = _mraw_members(path)
        directory = parts_dir(path)
        directory.mkdir(exist_ok=True)
        header_path = directory / ("upload" + Path(header_member.name.lower()).suffix)
        data_path = directory / "upload.mraw"
        header_name = client_file_name(header_member.name, "upload.cih")
        data_name = client_file_name(data_member.name, "upload.mraw")
        names = {header_path: header_name, data_path: data_name}
        with archive:
            _copy_member(archive, header_member, header_path)
            _copy_member(archive, data_member, data_path)
        try:
            recording = acquisition.read_camera_file(data_path, file_format="mraw",
                                                     header=header_path)
        except ModuleNotFoundError:
            raise UnsupportedMediaType(
                f"Photron .mraw uploads need pyMRAW on the server ({MRAW_INSTALL}); this server "
                "does not have it") from None
        except ValueError as error:
            raise InvalidInput(f"body: not a readable Photron .mraw/.cih pair: "
                               f"{_readable(error, names)}") from None
        camera = dict(recording.meta.get("camera") or {})
        camera["source_file"], camera["header_file"] = data_name, header_name
        name = data_name
    meta = dict(recording.meta)
    meta["camera"] = camera
    meta["source"] = f"upload:{meta.get('file_kind', 'camera')}:{name}"
    return acquisition.Recording(recording.frames, recording.timestamps_s, recording.frame_ids, meta)


def discard_parts(upload: Path) -> None:
    """Remove a tar upload's copied members (no error if there are none)."""
    shutil.rmtree(parts_dir(upload), ignore_errors=True)
