"""The HDF5 superblock's "open for writing" mark (h5clear's status flags), read and cleared in place.

A run killed while it writes leaves the mark set; HDF5 1.10+ then refuses a plain open. h5py has no
call to clear it, so the version 2/3 superblock is rewritten here with its checksum (Bob Jenkins'
lookup3, as HDF5 computes it for its metadata)."""


def is_marked_open(path: str) -> bool:
    """Whether the file's superblock (version 2/3) says "open for writing" (h5clear's status flags)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(12)
    except OSError:
        return False
    return head[:8] == b"\x89HDF\r\n\x1a\n" and len(head) == 12 and head[8] in (2, 3) and head[11] != 0


def clear_open_mark(path: str):
    """Zero the file consistency flags of a version 2/3 superblock and fix its checksum, in place."""
    with open(path, "r+b") as fh:
        head = bytearray(fh.read(12))
        if head[:8] != b"\x89HDF\r\n\x1a\n" or head[8] not in (2, 3):
            raise OSError(f"{path}: not an HDF5 file with a version 2/3 superblock")
        size = 12 + 4 * head[9]            # 4 addresses of size-of-offsets bytes, then the checksum
        fh.seek(0)
        sb = bytearray(fh.read(size))
        sb[11] = 0
        fh.seek(0)
        fh.write(bytes(sb) + _lookup3(bytes(sb)).to_bytes(4, "little"))


def _rot(x, k):
    return ((x << k) | (x >> (32 - k))) & 0xFFFFFFFF


def _lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 ``hashlittle``, the checksum of HDF5 metadata."""
    m = 0xFFFFFFFF
    n = len(data)
    a = b = c = (0xDEADBEEF + n + initval) & m
    i = 0

    def w(j):
        return int.from_bytes(data[j:j + 4], "little")
    while n > 12:
        a, b, c = (a + w(i)) & m, (b + w(i + 4)) & m, (c + w(i + 8)) & m
        a = (a - c) & m; a ^= _rot(c, 4); c = (c + b) & m     # noqa: E702
        b = (b - a) & m; b ^= _rot(a, 6); a = (a + c) & m     # noqa: E702
        c = (c - b) & m; c ^= _rot(b, 8); b = (b + a) & m     # noqa: E702
        a = (a - c) & m; a ^= _rot(c, 16); c = (c + b) & m    # noqa: E702
        b = (b - a) & m; b ^= _rot(a, 19); a = (a + c) & m    # noqa: E702
        c = (c - b) & m; c ^= _rot(b, 4); b = (b + a) & m     # noqa: E702
        n -= 12
        i += 12
    if n == 0:
        return c
    tail = data[i:i + n].ljust(12, b"\0")
    a = (a + int.from_bytes(tail[0:4], "little")) & m
    b = (b + int.from_bytes(tail[4:8], "little")) & m
    c = (c + int.from_bytes(tail[8:12], "little")) & m
    c ^= b; c = (c - _rot(b, 14)) & m     # noqa: E702
    a ^= c; a = (a - _rot(c, 11)) & m     # noqa: E702
    b ^= a; b = (b - _rot(a, 25)) & m     # noqa: E702
    c ^= b; c = (c - _rot(b, 16)) & m     # noqa: E702
    a ^= c; a = (a - _rot(c, 4)) & m      # noqa: E702
    b ^= a; b = (b - _rot(a, 14)) & m     # noqa: E702
    c ^= b; c = (c - _rot(b, 24)) & m     # noqa: E702
    return c
