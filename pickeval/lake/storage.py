"""Where a lake's files live: local disk or S3, behind one small set of operations.

A lake path is a `Path` either way, so that every layer's path arithmetic (``lake / "picks"``,
``relative_to``, ``parts``, ``name``) stays as it is: ``Path("s3://bucket/prefix")`` is
``s3:/bucket/prefix``, and a path whose first part is ``s3:`` is an object key in that bucket. This
module alone turns such a path into what each library needs: a pyarrow filesystem and its path
(`location`), a URI with storage options for delta-rs and polars (`uri`, `delta_options`).

S3 is configured from the environment, as every AWS client is: ``AWS_ENDPOINT_URL_S3`` or
``AWS_ENDPOINT_URL`` (an S3-compatible server; ``http://`` allows plain HTTP), ``AWS_REGION`` or
``AWS_DEFAULT_REGION`` (default ``us-east-1``), and the credentials of the standard chain
(``AWS_ACCESS_KEY_ID``/``AWS_SECRET_ACCESS_KEY``/``AWS_SESSION_TOKEN``, a profile, an instance role).

What S3 lacks and how the lake does without it: there is no rename, so a file is written once under
its final, never reused name (an upload is invisible until it is complete); there is no lock, so
concurrent writers rely on the conditional writes of Delta's commits (`pickeval.lake.transaction`).
"""

from __future__ import annotations

import contextlib
import functools
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow.fs as pafs

from pickeval.errors import ConfigError, LakeError

if TYPE_CHECKING:
    from collections.abc import Iterator

__all__ = [
    "S3_SCHEME",
    "LocalOnlyError",
    "delta_options",
    "exists",
    "file_stat",
    "is_dir",
    "is_file",
    "is_remote",
    "list_files",
    "list_folders",
    "location",
    "move",
    "open_input",
    "open_output",
    "put_if_absent",
    "put_if_match",
    "read_bytes",
    "read_tagged",
    "remove",
    "remove_if_match",
    "upload",
    "uri",
    "write_bytes",
]

_UPLOAD_CHUNK = 8 << 20
S3_SCHEME = "s3:"
"""The first part of a lake path on S3 (``Path("s3://bucket/key")`` keeps one slash)."""


def is_remote(path: Path) -> bool:
    """Whether ``path`` names an object on S3 rather than a local file."""
    return bool(path.parts) and path.parts[0] == S3_SCHEME


def _key(path: Path) -> str:
    """``bucket/key`` of an S3 path."""
    parts = path.parts[1:]
    if not parts:
        msg = f"{path}: no bucket; give the lake as s3://BUCKET/PREFIX"
        raise LakeError(msg)
    return "/".join(parts)


def uri(path: Path) -> str:
    """``s3://bucket/key`` for an S3 path, the plain path otherwise: what delta-rs and polars open."""
    return f"s3://{_key(path)}" if is_remote(path) else str(path)


def _endpoint() -> str | None:
    return os.environ.get("AWS_ENDPOINT_URL_S3") or os.environ.get("AWS_ENDPOINT_URL") or None


def _region() -> str:
    return os.environ.get("AWS_REGION") or os.environ.get("AWS_DEFAULT_REGION") or "us-east-1"


@functools.cache
def _s3(endpoint: str | None, region: str) -> pafs.S3FileSystem:
    if endpoint is None:
        return pafs.S3FileSystem(region=region)
    scheme, _, host = endpoint.partition("://")
    return pafs.S3FileSystem(
        region=region, endpoint_override=host or scheme, scheme=scheme if host else "https"
    )


def location(path: Path) -> tuple[pafs.FileSystem, str]:
    """The pyarrow filesystem holding ``path`` and the path in its terms."""
    if is_remote(path):
        return _s3(_endpoint(), _region()), _key(path)
    return pafs.LocalFileSystem(), str(path)


def delta_options(path: Path) -> dict[str, str] | None:
    """delta-rs's (and polars') storage options for the table at ``path``; None on local disk.

    The endpoint and region are passed explicitly (the same as pyarrow's); credentials are left to
    the standard chain, which both read from the environment."""
    if not is_remote(path):
        return None
    options = {"AWS_REGION": _region()}
    endpoint = _endpoint()
    if endpoint is not None:
        options["AWS_ENDPOINT_URL"] = endpoint
        if endpoint.startswith("http://"):
            options["AWS_ALLOW_HTTP"] = "true"
    for name in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_SESSION_TOKEN"):
        if name in os.environ:
            options[name] = os.environ[name]
    return options


class LocalOnlyError(LakeError, ConfigError):
    """A command that works on a lake on local disk only was given one on S3: bad usage (exit 2);
    its message names the fix (the command run on a local copy)."""


def _info(path: Path) -> pafs.FileInfo:
    fs, where = location(path)
    return fs.get_file_info(where)


def exists(path: Path) -> bool:
    if not is_remote(path):
        return path.exists()
    return bool(_info(path).type != pafs.FileType.NotFound)


def is_dir(path: Path) -> bool:
    """A local folder, or an S3 prefix that holds at least one object (S3 has no empty folders)."""
    if not is_remote(path):
        return path.is_dir()
    return bool(_info(path).type == pafs.FileType.Directory)


def is_file(path: Path) -> bool:
    if not is_remote(path):
        return path.is_file()
    return bool(_info(path).type == pafs.FileType.File)


def file_stat(path: Path) -> tuple[int, int]:
    """``(size in bytes, modification time in ns)`` of the file at ``path``."""
    if not is_remote(path):
        stat = path.stat()
        return stat.st_size, stat.st_mtime_ns
    info = _info(path)
    if info.type != pafs.FileType.File:
        raise FileNotFoundError(uri(path))
    return int(info.size or 0), int(info.mtime_ns or 0)


def list_files(folder: Path, *, recursive: bool = False) -> Iterator[Path]:
    """The files below ``folder`` (directly in it unless ``recursive``); none when it does not exist."""
    fs, where = location(folder)
    selector = pafs.FileSelector(where, allow_not_found=True, recursive=recursive)
    for info in fs.get_file_info(selector):
        if info.type == pafs.FileType.File:
            yield folder / Path(info.path).relative_to(where)


def list_folders(folder: Path) -> list[Path]:
    """The folders (S3: common prefixes) directly in ``folder``, sorted."""
    if not is_remote(folder):
        return sorted(p for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []
    fs, where = location(folder)
    selector = pafs.FileSelector(where, allow_not_found=True)
    infos = fs.get_file_info(selector)
    return sorted(folder / Path(i.path).name for i in infos if i.type == pafs.FileType.Directory)


def open_input(path: Path) -> pafs.NativeFile:
    """``path`` opened for random-access reads."""
    fs, where = location(path)
    return fs.open_input_file(where)


def open_output(path: Path) -> pafs.NativeFile:
    """A new object at ``path``, written as a stream: on S3 nobody sees it until it is closed whole
    (a multipart upload completes on close). Local writers use `pickeval.lake.durable` instead."""
    fs, where = location(path)
    return fs.open_output_stream(where)


def read_bytes(path: Path) -> bytes:
    if not is_remote(path):
        return path.read_bytes()
    with open_input(path) as handle:
        return bytes(handle.read())


def write_bytes(path: Path, data: bytes) -> None:
    """Write the whole object ``path`` (S3 only: a PUT is atomic; local files go through `durable`)."""
    with open_output(path) as handle:
        handle.write(data)


def upload(local: Path, path: Path) -> None:
    """Copy the finished local file ``local`` to the new object ``path`` (S3 only), as one stream:
    no folder marker objects beside it (which pyarrow's ``copy_files`` makes, and a Delta vacuum
    would list as files no commit references)."""
    with local.open("rb") as source, open_output(path) as sink:
        while chunk := source.read(_UPLOAD_CHUNK):
            sink.write(chunk)


@functools.cache
def _boto_client(endpoint: str | None, region: str) -> Any:
    try:
        import boto3  # the `s3` extra: the one S3 call that pyarrow lacks, a conditional PUT
    except ImportError as err:
        msg = "committing to a lake on S3 needs boto3 (conditional writes): pip install 'pickeval[s3]'"
        raise LakeError(msg) from err
    return boto3.client("s3", endpoint_url=endpoint, region_name=region)


def _bucket_key(path: Path) -> tuple[str, str]:
    bucket, _, key = _key(path).partition("/")
    return bucket, key


def _status(err: Any) -> object:
    return err.response.get("ResponseMetadata", {}).get("HTTPStatusCode")


def _conditional_put(path: Path, data: bytes, **condition: str) -> str | None:
    """PUT ``data`` at ``path`` under ``condition`` (``IfNoneMatch``/``IfMatch``); the new object's
    ETag, or None when the condition failed (a 409 too: a concurrent conditional write of the same
    key is in progress, and S3 lets one of them win)."""
    bucket, key = _bucket_key(path)
    client = _boto_client(_endpoint(), _region())
    try:
        reply = client.put_object(Bucket=bucket, Key=key, Body=data, **condition)
    except client.exceptions.ClientError as err:
        if _status(err) in (404, 409, 412):  # 404: an If-Match of an object deleted meanwhile
            return None
        msg = f"{uri(path)}: cannot be written ({err}); check the bucket's permissions and run again"
        raise LakeError(msg) from err
    return str(reply["ETag"])


def put_if_absent(path: Path, data: bytes) -> str | None:
    """Create the object ``path`` holding ``data`` unless it exists (S3's ``If-None-Match: *``);
    the new object's ETag when this call created it, else None. Of writers racing for one name,
    exactly one wins."""
    return _conditional_put(path, data, IfNoneMatch="*")


def put_if_match(path: Path, data: bytes, etag: str) -> str | None:
    """Replace the object ``path`` by ``data`` if it still is the version ``etag`` (S3's
    ``If-Match``); the new ETag, or None when another writer replaced or deleted it first. Of
    writers racing to replace one version, exactly one wins."""
    return _conditional_put(path, data, IfMatch=etag)


def read_tagged(path: Path) -> tuple[bytes, str] | None:
    """The bytes of the object ``path`` and their ETag (what `put_if_match` compares); None when
    there is no such object."""
    bucket, key = _bucket_key(path)
    client = _boto_client(_endpoint(), _region())
    try:
        reply = client.get_object(Bucket=bucket, Key=key)
    except client.exceptions.ClientError as err:
        if _status(err) == 404:
            return None
        msg = f"{uri(path)}: cannot be read ({err}); check the bucket's permissions and run again"
        raise LakeError(msg) from err
    return bytes(reply["Body"].read()), str(reply["ETag"])


def remove_if_match(path: Path, etag: str) -> bool:
    """Delete the object ``path`` if it still is the version ``etag``; whether this call deleted it."""
    bucket, key = _bucket_key(path)
    client = _boto_client(_endpoint(), _region())
    try:
        client.delete_object(Bucket=bucket, Key=key, IfMatch=etag)
    except client.exceptions.ClientError as err:
        if _status(err) in (404, 409, 412):
            return False
        msg = f"{uri(path)}: cannot be deleted ({err}); check the bucket's permissions and run again"
        raise LakeError(msg) from err
    return True


def move(path: Path, target: Path) -> None:
    """Move the file ``path`` to ``target`` within one store: a rename on disk (folders made);
    on S3, which has no rename, a copy inside the bucket, then the delete of the original."""
    if not is_remote(path):
        target.parent.mkdir(parents=True, exist_ok=True)
        path.replace(target)
        return
    # boto's calls, not pyarrow's: pyarrow leaves a folder marker object where a delete empties a
    # prefix, which a Delta vacuum would list as a file no commit references.
    (bucket, key), (target_bucket, target_key) = _bucket_key(path), _bucket_key(target)
    client = _boto_client(_endpoint(), _region())
    try:
        client.copy_object(Bucket=target_bucket, Key=target_key, CopySource={"Bucket": bucket, "Key": key})
        client.delete_object(Bucket=bucket, Key=key)
    except client.exceptions.ClientError as err:
        msg = f"{uri(path)}: cannot be moved to {uri(target)} ({err}); check the bucket's permissions"
        raise LakeError(msg) from err


def remove(path: Path) -> None:
    """Delete the file at ``path``; nothing when it is missing."""
    if not is_remote(path):
        path.unlink(missing_ok=True)
        return
    fs, where = location(path)
    with contextlib.suppress(FileNotFoundError):
        fs.delete_file(where)
