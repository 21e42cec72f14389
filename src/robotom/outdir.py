"""Output folders as transactions: ``--out`` holds its previous complete result or the new complete one.

A command that writes a folder (``run``, ``observe``, ``study``, ``fit``)
writes into a staging folder beside it and, only when everything is
written, swaps the staging folder into place:

* on Linux with ``renameat2(RENAME_EXCHANGE)`` the swap of the old and the
  new folder is one atomic step; elsewhere the old folder is first renamed
  aside (``.NAME.robotom-old``), then the new one into place, and the next command
  on that folder repairs a swap that a kill interrupted;
* a second writer on the same folder is refused by an exclusive lock on
  ``.NAME.robotom-lock`` beside it (``flock``, released by the kernel when
  the process dies, SIGKILL included; the file is removed when done);
* the place is checked before any work starts: ``--out`` must name nothing
  yet, an empty folder or an earlier result of the same kind holding only
  what robotom wrote there (a ``.robotom-result`` marker says which), in a
  folder robotom can create and write in;
* staging folders a killed process left behind are removed by the next
  command on the same folder.

``reproduce`` keeps its finished runs and checkpoints in a *work* folder
beside ``DIR`` (``.NAME.robotom-partial``) that survives a kill, so a rerun
resumes; its complete result (runs, tables, figures) is swapped into
``DIR`` at the end in the same way (:meth:`Output.work_folder`).

Failures while writing (a full disk, a folder made read-only) are one-line
:class:`~robotom.errors.RobotomError`\\ s, and the previous result stays.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import glob
import json
import os
import stat
import shutil
import tempfile
from pathlib import Path
from types import TracebackType

from .errors import RobotomError, check_terminated

try:  # POSIX advisory locks; absent on Windows
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap the paths ``a`` and ``b``; False where the system cannot."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


class Output:
    """One output folder written as a transaction; a context manager holding its lock.

    ``with Output(out) as o:`` checks the place and takes the lock;
    :meth:`stage` gives a fresh staging folder to write the whole result
    into and :meth:`commit` swaps it into place. Leaving the block without
    a commit (an error, an interruption) removes the staging folder and
    leaves ``out`` as it was.
    """

    def __init__(self, out: str | os.PathLike[str], kind: str = "run", what: str = "--out") -> None:
        text = os.fspath(out)
        if not text.strip():
            raise RobotomError(f"{what} is empty: name the folder to write into")
        if kind not in RESULT_FILES:
            raise ValueError(f"unknown kind of result {kind!r}")
        self.kind = kind
        self.what = what
        self.path = Path(os.path.realpath(text))  # a link to a folder: the folder
        if self.path.parent == self.path:
            raise RobotomError(f"{what} {text!r}: cannot write a result in place of the root folder")
        self.parent = self.path.parent
        self.name = self.path.name
        self._lock_fd: int | None = None
        self._staged: list[Path] = []
        self._made: list[Path] = []  # folders this command created above ``out``
        self._made_work = False  # whether this command created the work folder (:meth:`work_folder`)

    # -- names beside the folder ------------------------------------------
    @property
    def lock_path(self) -> Path:
        return self.parent / f".{self.name}.robotom-lock"

    @property
    def old_path(self) -> Path:
        return self.parent / f".{self.name}.robotom-old"

    @property
    def partial_path(self) -> Path:
        return self.parent / f".{self.name}.robotom-partial"

    def _stage_prefix(self) -> str:
        return f".{self.name}.robotom-staging-"

    # -- checks, lock, repair ------------------------------------------------
    def check(self) -> None:
        """The place can hold a result: nothing yet, an empty folder or an earlier robotom result of
        the same kind, in a folder that can be created and written.

        A result replaces its folder whole, so a folder holding anything
        robotom did not write there (a user's documents, notes added to a
        result, the current folder) or another kind of result (a
        ``reproduce`` folder given to ``run``) is refused, not replaced.
        """
        p, show = self.path, _show(self.path)
        if p.exists() and not p.is_dir():
            raise RobotomError(f"{self.what} {show} exists and is not a folder")
        cwd = Path(os.getcwd()).resolve()
        if p == cwd or p in cwd.parents:
            raise RobotomError(f"{self.what} {show} is the current folder or holds it; name a folder inside it")
        if p.is_dir():
            _check_result(p, self.kind, f"{self.what} {show}")
        anc = self.parent
        while not anc.exists():
            anc = anc.parent
        if not anc.is_dir():
            raise RobotomError(f"{self.what} {show}: {_show(anc)} is not a folder")
        missing = []
        d = self.parent
        while not d.exists():
            missing.append(d)
            d = d.parent
        try:
            self.parent.mkdir(parents=True, exist_ok=True)
            self._made = missing
            probe = Path(tempfile.mkdtemp(dir=self.parent, prefix=f".{self.name}.robotom-probe-"))
            probe.rmdir()
        except OSError as exc:
            self._remove_made()
            raise RobotomError(f"{self.what} {show}: cannot write in {_show(self.parent)} ({_why(exc)})") from None

    def _remove_made(self) -> None:
        for d in self._made:  # innermost first
            try:
                d.rmdir()
            except OSError:
                break
        self._made = []

    def _lock(self) -> None:
        try:
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
        except OSError as exc:
            raise RobotomError(f"{self.what} {_show(self.path)}: cannot create the lock {_show(self.lock_path)} ({_why(exc)})") from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise RobotomError(f"{self.what} {_show(self.path)}: {_show(self.lock_path)} is not a lock file; remove it")
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise RobotomError(
                    f"{self.what} {_show(self.path)} is being written by another robotom process; wait for it or use another folder"
                ) from None
        self._lock_fd = fd

    def _repair(self) -> None:
        """Finish or undo what a killed process left: a half-done swap, staging folders."""
        old = self.old_path
        if old.exists():
            if self.path.exists():
                shutil.rmtree(old, ignore_errors=True)  # the swap finished: the old result is garbage
            else:
                os.rename(old, self.path)  # killed between the two renames: put the old result back
        for stale in self.parent.glob(glob.escape(self._stage_prefix()) + "*"):
            shutil.rmtree(stale, ignore_errors=True)

    def __enter__(self) -> "Output":
        self.check()
        try:
            self._lock()
            self._repair()
        except OSError as exc:
            self.release()
            raise RobotomError(f"{self.what} {_show(self.path)}: cannot tidy up after an earlier run ({_why(exc)})") from None
        except BaseException:
            self.release()
            raise
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> bool:
        for s in self._staged:
            shutil.rmtree(s, ignore_errors=True)
        self._staged.clear()
        if exc is not None and self._made_work and _holds_no_file(self.partial_path):
            shutil.rmtree(self.partial_path, ignore_errors=True)  # stopped before any work was kept in it (lock held)
        self.release()
        if exc is not None and not self.path.exists() and not self.partial_path.exists():
            self._remove_made()  # nothing written: not even the folders above ``out``
        if isinstance(exc, OSError) and not isinstance(exc, RobotomError):
            raise RobotomError(f"cannot write the result into {_show(self.path)} ({_why(exc)}); it is left as it was") from None
        return False

    def release(self) -> None:
        if self._lock_fd is not None:
            try:
                os.unlink(self.lock_path)  # while still held: no lock files left behind
            except OSError:
                pass
            os.close(self._lock_fd)  # closing the descriptor releases the flock
            self._lock_fd = None

    # -- the transaction -----------------------------------------------------
    def stage(self) -> Path:
        """A fresh, empty staging folder beside ``out`` to write the whole result into."""
        s = Path(tempfile.mkdtemp(dir=self.parent, prefix=self._stage_prefix()))
        os.chmod(s, 0o777 & ~_umask())  # as mkdir would, not mkdtemp's 0700
        self._staged.append(s)
        return s

    def work_folder(self) -> Path:
        """A work folder beside ``out`` that survives kills (``reproduce``'s runs and checkpoints).

        Created on first use with the finished work of the folder's current
        result linked in, so what was done before is not done again.
        """
        w = self.partial_path
        if not w.exists():
            tmp = self.stage()
            if self.path.is_dir():
                _link_tree(self.path, tmp)
            os.rename(tmp, w)
            self._staged.remove(tmp)
            self._made_work = True
        else:  # a killed run may have left a half-written file's temporary: it is not part of any result
            from .io import remove_stale_temporaries

            remove_stale_temporaries(w)
        return w

    def commit(self, staged: Path) -> None:
        """Put the complete result ``staged`` in place of ``out`` (atomically where the system can)."""
        check_terminated()  # a process told to stop never commits
        from . import __version__

        (staged / MARKER).write_text(json.dumps({"result": self.kind, "version": __version__}) + "\n")
        _fsync_tree(staged)
        if not self.path.exists():
            os.rename(staged, self.path)
        elif _exchange(staged, self.path):
            shutil.rmtree(staged, ignore_errors=True)  # now holds the previous result
        else:
            os.rename(self.path, self.old_path)
            os.rename(staged, self.path)
            shutil.rmtree(self.old_path, ignore_errors=True)
        _fsync_dir(self.parent)
        if staged in self._staged:
            self._staged.remove(staged)


#: written into every result folder: what kind of result it is
MARKER = ".robotom-result"

#: what a result of each kind holds (top-level names); anything else in a folder is the user's
RESULT_FILES = {
    "run": {"report.json", "actor.json", "models", "data.npz"},
    "study": {"study.json", "study.md", "timings.json", "rows", "timings"},
    "reproduce": {"runs", "checkpoints", "figures", "table3.json", "table3.md", "table3.csv",
                  "active_vs_passive.json", "active_vs_passive.md"},
}
#: the file that shows a folder without a marker (written by an earlier robotom) is a result of a kind
PRIMARY = {"run": "report.json", "study": "study.json", "reproduce": "table3.json"}


def _check_result(folder: Path, kind: str, where: str) -> None:
    """Refuse ``folder`` unless it is empty or holds only a robotom result of ``kind``."""
    names = {p.name for p in folder.iterdir()}
    if not names:
        return
    found = None
    if MARKER in names:
        try:
            found = json.loads((folder / MARKER).read_text()).get("result")
        except (OSError, ValueError, AttributeError):
            found = None
    if found is None:  # an earlier robotom's result has no marker: tell it by its files
        found = next((k for k, f in PRIMARY.items() if f in names), None)
        if found is None and "runs" in names:
            found = "reproduce"
    if found is None:
        raise RobotomError(
            f"{where} holds files that are not a robotom result, and a result replaces its folder whole; "
            "use a new or empty folder"
        )
    if found != kind:
        raise RobotomError(f"{where} holds a {found} result, not a {kind} one; use another folder")
    extra = sorted(names - RESULT_FILES[kind] - {MARKER})
    if extra:
        shown = ", ".join(_show(e) for e in extra[:3]) + (", ..." if len(extra) > 3 else "")
        raise RobotomError(
            f"{where} also holds files robotom did not write there ({shown}), and a result replaces its "
            "folder whole; move them or use another folder"
        )


def _show(path: Path | str) -> str:
    """A path for a one-line message: control characters (a newline in a name) escaped."""
    text = str(path)
    if text.isprintable():
        return text
    return text.encode("unicode_escape").decode("ascii")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _holds_no_file(folder: Path) -> bool:
    """Whether ``folder`` exists and holds folders at most (no file at any depth)."""
    if not folder.is_dir():
        return False
    try:
        return not any(not p.is_dir() for p in folder.rglob("*"))
    except OSError:
        return False


def _link_tree(src: Path, dst: Path) -> None:
    """Hard-link (or copy, across file systems) every file of ``src`` into ``dst``."""

    def link(a: str, b: str) -> None:
        try:
            os.link(a, b)
        except OSError:
            shutil.copy2(a, b)

    shutil.copytree(src, dst, dirs_exist_ok=True, copy_function=link)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_tree(root: Path) -> None:
    """Flush every folder of a staged result (its files were flushed as they were written)."""
    for d, _, _ in os.walk(root):
        _fsync_dir(Path(d))
