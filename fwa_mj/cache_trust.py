"""Which cache folders the rig trusts, and how it checks what it reads from them (README
"Security"; docs/design.md, "Hostile input").

A cache is code and data the rig runs: numba's kernel cache holds index files that numba
unpickles and machine code it links, the ahead-of-time build folder holds an extension
module the rig imports, and the wrench-map cache holds the tables a flapping flight's
allocator flies on. Whoever can write into one of these folders can make fwa-mj run their
code, or fly a plant other than the one asked for, with the user's rights. So:

- **Permissions prevent attacks.** :func:`trusted_folder` refuses (:class:`UntrustedCache`, exit
  code 2, with how to fix it) a cache folder that is not owned by the user or that its group
  or others may write, and any folder above it that someone other than the user or root may
  write to without the sticky bit (``/tmp`` has it: nobody can rename or replace another's
  entries there). Group write is no sharing when the group is the user's private group (the
  user's primary group, named as the user, with no other member: what a umask of 0o002
  gives every file on Debian and its kin). A folder it has to create is created private
  (``0o700``).
- **Hashes detect accidents.** :func:`verify_artefact` checks a file read from such a folder
  against the sha256 recorded when it was written (:func:`record_artefact`, a ``.sha256``
  file beside it): a file cut short, a disk error or a stray edit is rebuilt, never loaded.
  A hash stored beside the file is no defence against someone who may write both (that is
  what the permission check is for), and the rig says so instead of promising more.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import stat
from pathlib import Path

from fwa_mj.outputs import OutputError, atomic_write_text

__all__ = ["UntrustedCache", "trusted_folder", "verify_artefact", "record_artefact",
           "HASH_SUFFIX", "PRIVATE_DIR_MODE", "PRIVATE_FILE_MODE"]

#: the recorded hash of artefact ``name`` is the file ``name + HASH_SUFFIX`` beside it
HASH_SUFFIX = ".sha256"
PRIVATE_DIR_MODE = 0o700
PRIVATE_FILE_MODE = 0o600


class UntrustedCache(OutputError):
    """A cache folder (or a file in it) that someone other than the user may write: refused
    (bad input, exit code 2), the message says how to fix it."""


def _owner(uid: int) -> str:
    try:
        import pwd

        return f"{pwd.getpwuid(uid).pw_name} (uid {uid})"
    except (ImportError, KeyError):
        return f"uid {uid}"


def _private_group(gid: int) -> bool:
    """Whether `gid` is the user's private group (the user's primary group, named as the user,
    with no other member): group write there lets nobody else in, and it is what a umask of
    0o002 gives every file (the user-private-group scheme of Debian and others)."""
    try:
        import grp
        import pwd

        me = pwd.getpwuid(os.geteuid())
        group = grp.getgrgid(gid)
    except (ImportError, KeyError):
        return False
    return gid == me.pw_gid and group.gr_name == me.pw_name and set(group.gr_mem) <= {me.pw_name}


def _problem(st: os.stat_result, *, own: bool) -> str | None:
    """Why a folder with stat `st` cannot hold a cache (`own`: the cache folder itself or a
    file in it, which must be the user's and private to the user; else a folder above it,
    which the user or root must own and only they may write, unless it is sticky)."""
    me = os.geteuid()
    if own and st.st_uid != me:
        return (f"it is owned by {_owner(st.st_uid)}, not by you ({_owner(me)}); whoever owns "
                f"it can put code there that fwa-mj would run")
    if not own and st.st_uid not in (me, 0):
        return (f"it is owned by {_owner(st.st_uid)}, who could replace the cache folder "
                f"below it")
    shared = st.st_mode & stat.S_IWOTH | (st.st_mode & stat.S_IWGRP
                                           if not _private_group(st.st_gid) else 0)
    if shared and (own or not st.st_mode & stat.S_ISVTX):
        who = " and ".join(w for w, bit in (("its group", stat.S_IWGRP),
                                            ("others", stat.S_IWOTH)) if shared & bit)
        return (f"{who} may write to it (mode 0o{stat.S_IMODE(st.st_mode):03o}); whoever can "
                f"write there can make fwa-mj run their code")
    return None


def _refusal(path: Path, what: str, setting: str, problem: str, *, own: bool) -> UntrustedCache:
    fix = ("make it yours and private: chown \"$(id -un)\" '{p}' && chmod go-w '{p}'" if own
           else "chmod go-w '{p}' (or ask its owner to)").format(p=path)
    return UntrustedCache(f"{path}: refused as the {what} ({problem}). Either {fix}, or "
                          f"choose a private folder with {setting} (README \"Security\")")


def trusted_folder(path: str | Path, *, what: str, setting: str, create: bool = True,
                   entries: bool = False) -> Path:
    """`path` as an absolute folder the rig may read a cache from; created private (0o700)
    where missing when `create`. Raises :class:`UntrustedCache` naming the folder, what is
    wrong and how to fix it (module doc): the folder must be the user's, private to them, and
    every folder above it (as written and after resolving links) the user's or root's, writable
    by nobody else unless sticky. `entries`: everything below the folder must be the user's
    and private too (numba's cache files, whose index numba unpickles; the plugin's library).
    `what` names the cache in the message ("kernel cache folder"), `setting` where the user
    chooses another.
    Raises OSError when the folder cannot be created. Outside POSIX (no uids) nothing is
    checked."""
    folder = Path(os.path.abspath(path))
    if not hasattr(os, "geteuid"):  # pragma: no cover - not POSIX
        if create:
            folder.mkdir(parents=True, exist_ok=True)
        return folder
    if create and not folder.is_dir():
        missing = [p for p in (folder, *folder.parents) if not p.exists()]
        for p in reversed(missing):
            with contextlib.suppress(FileExistsError):  # another process at the same moment
                p.mkdir(mode=PRIVATE_DIR_MODE)
    chain = {folder, *folder.parents, folder.resolve(), *folder.resolve().parents}
    for p in sorted(chain, key=lambda q: len(q.parts)):
        try:
            st = p.lstat() if p.is_symlink() else p.stat()
        except FileNotFoundError:
            continue  # not created (create=False): nothing there to trust or distrust
        if stat.S_ISLNK(st.st_mode):
            continue  # the link's folder (checked) decides who can change it; its target too
        own = p in (folder, folder.resolve())
        if own and not stat.S_ISDIR(st.st_mode):
            raise UntrustedCache(f"{p}: refused as the {what}: not a folder")
        problem = _problem(st, own=own)
        if problem is not None:
            raise _refusal(p, what, setting, problem, own=own)
    if entries and folder.is_dir():
        # every file and folder below it (numba keeps its index files in subfolders named
        # after the sources' folders); links are refused, never followed
        for entry in sorted(folder.rglob("*")):
            st = entry.lstat()
            problem = ("it is a symbolic link" if stat.S_ISLNK(st.st_mode)
                       else _problem(st, own=True))
            if problem is not None:
                raise UntrustedCache(f"{entry}: refused as a file of the {what} ({problem}). "
                                     f"Remove it (fwa-mj rebuilds what it needs), or choose a "
                                     f"private folder with {setting} (README \"Security\")")
    return folder


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    with os.fdopen(fd, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _hash_path(path: Path) -> Path:
    return path.with_name(path.name + HASH_SUFFIX)


def record_artefact(path: str | Path) -> str:
    """Record the sha256 of the file at `path` beside it (``<name>.sha256``, written
    atomically and private), after the rig wrote the file; returns the hex digest."""
    path = Path(path)
    digest = _sha256(path)
    atomic_write_text(_hash_path(path), f"{digest}  {path.name}\n", mode=PRIVATE_FILE_MODE)
    return digest


def verify_artefact(path: str | Path, sha256: str | None = None) -> bool:
    """Whether the file at `path` may be loaded: a regular file (not a link) of the user's
    that nobody else may write, whose sha256 equals `sha256` (None: the one
    :func:`record_artefact` recorded beside it). False means: rebuild it (or refuse it),
    never load it. A file that is missing is False too."""
    path = Path(path)
    try:
        st = path.lstat()
    except OSError:
        return False
    if not stat.S_ISREG(st.st_mode) or (hasattr(os, "geteuid")
                                        and _problem(st, own=True) is not None):
        return False
    if sha256 is None:
        try:
            sha256 = _hash_path(path).read_text(encoding="ascii").split()[0]
        except (OSError, UnicodeDecodeError, IndexError):
            return False
    try:
        return _sha256(path) == sha256
    except OSError:
        return False
