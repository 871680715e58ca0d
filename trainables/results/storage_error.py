"""What an error met reaching results storage or a dataset in object storage means: one line
naming the URI, what went wrong and the fix (the launch's checks, ``analyze`` of an
unreadable folder)."""

from __future__ import annotations

import os
import re

_CODE = re.compile(r"AWS Error ([A-Z_]+)")
_DENIED = ("ACCESS_DENIED", "INVALID_ACCESS_KEY_ID", "SIGNATURE_DOES_NOT_MATCH", "FORBIDDEN")
_CREDENTIALS = (
    "set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY (or AWS_PROFILE) to a key that may use it"
)


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def storage_error(uri: str, e: BaseException, write: bool, what: str = "storage") -> str:
    """One line naming ``uri`` (results ``storage`` or a ``dataset``), what went wrong with it
    and the fix, from a pyarrow error met while reading (``write`` False) or writing it."""
    msg = _first_line(e)
    m = _CODE.search(msg)
    code = m.group(1) if m else ""
    if code == "NETWORK_CONNECTION" or "Could not connect" in msg or "resolve host" in msg:
        endpoint = os.environ.get("AWS_ENDPOINT_URL") or "the provider's default endpoint"
        return (
            f"{what} {uri}: cannot reach {endpoint}: start the server or fix AWS_ENDPOINT_URL "
            "(unset it for AWS itself)"
        )
    if code in ("NO_SUCH_BUCKET",) or re.search(r"Bucket '[^']*' not found", msg):
        return f"{what} {uri}: {bucket_missing(uri)}"
    if code in _DENIED:
        if write:
            return (
                f"storage {uri} is read-only for these credentials ({code}): use a prefix "
                "they may write (s3:PutObject and s3:DeleteObject), or other credentials"
            )
        return f"{what} {uri}: the credentials were refused ({code}): {_CREDENTIALS}"
    if write:
        return f"{what} {uri} is not writable: {msg}: use a folder this user may write to"
    return f"{what} {uri} is not readable: {msg}: check the path and its permissions"


def bucket_missing(uri: str) -> str:
    """What a line says of ``uri``'s bucket when it does not exist, and the fix."""
    bucket = uri.split("://", 1)[1].split("/", 1)[0]
    return f"bucket {bucket} does not exist: create it or fix the bucket's name in the URI"
