"""Finding or starting ``mrldm serve`` for a host (the SUMO host, the
highway-env integration), and the service's profile names."""

import atexit
import os
import shutil
import signal
import subprocess
import tempfile
import time
import tomllib
import weakref
from typing import IO

from .host import _USED_PREFIXES, Host, cleanup_prefix

# The built-in profiles, in the service's order (mrldm_model::profile::BUILTIN).
BUILTIN_PROFILES = ["default", "polite", "cooperative", "aggressive", "passive"]


class ServiceError(Exception):
    """The service could not be found, started or reached."""


class Terminated(SystemExit):
    """Raised in the main thread by SIGTERM, SIGHUP or SIGINT once
    :func:`handle_termination` is installed. It is a ``SystemExit`` whose
    code is 128 plus the signal's number (143 for SIGTERM, 130 for
    SIGINT), the shell's convention, so an entry point that lets it
    through exits with a status that says what ended it, after its
    ``finally`` blocks and ``atexit`` handlers (which stop the services it
    started) have run."""

    def __init__(self, signum: int) -> None:
        super().__init__(128 + signum)
        self.signum = signum
        # What the interrupted work had done, when it hands that on
        # (``mrldm_sumo.run.run``: its summary and host).
        self.partial: object = None

    def __str__(self) -> str:
        return f"stopped by {signal.Signals(self.signum).name}"


def handle_termination() -> None:
    """Turns SIGTERM, SIGHUP and SIGINT into :class:`Terminated` in the
    main thread, so that a program can write what it has and stop its
    services before it exits. For entry points (the SUMO host, the
    highway-env scripts); a library never calls it for its user."""

    def raise_terminated(signum: int, _frame: object) -> None:
        raise Terminated(signum)

    for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
        signal.signal(s, raise_terminated)


def profile_names(config: str | None = None) -> list[str]:
    """The service's profiles by index: those of ``config`` (its
    ``[[profile]]`` tables, in order), or the built-ins."""
    if config is None:
        return list(BUILTIN_PROFILES)
    with open(config, "rb") as f:
        table = tomllib.load(f)
    names = [str(p.get("name")) for p in table.get("profile", [])]
    return names or list(BUILTIN_PROFILES)


def profile_index(name: str, config: str | None = None) -> int:
    """The index agents give in ``AgentState.profile`` for profile ``name``."""
    names = profile_names(config)
    if name not in names:
        raise ServiceError(f"profile {name!r} is not one of the service's ({', '.join(names)})")
    return names.index(name)


def mrldm_binary(explicit: str | None = None) -> str:
    """The ``mrldm`` executable: ``explicit``, ``$MRLDM_BIN``, the one the
    ``mrldm-bin`` wheel installed into this environment, ``mrldm`` on the
    PATH, or a build of this repository (release before debug)."""
    for candidate in (explicit, os.environ.get("MRLDM_BIN"), _wheel_binary(), shutil.which("mrldm")):
        if candidate:
            return candidate
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
    for build in ("release", "debug"):
        path = os.path.join(root, "target", build, "mrldm")
        if os.path.exists(path):
            return path
    raise ServiceError("no mrldm executable: build it (cargo build --release), put it on PATH or set MRLDM_BIN")


def _wheel_binary() -> str | None:
    """The ``mrldm`` of the ``mrldm-bin`` wheel, when it is installed."""
    try:
        from mrldm_bin import find_mrldm_bin
    except ImportError:
        return None
    try:
        return str(find_mrldm_bin())
    except FileNotFoundError:
        return None


# The services this process started and has not closed: closed at exit.
_OPEN_SERVICES: "weakref.WeakSet[Service]" = weakref.WeakSet()


@atexit.register
def _close_open_services() -> None:
    for service in list(_OPEN_SERVICES):
        service.close()


class Service:
    """A ``mrldm serve`` this process started, for itself.

    It never outlives this process: it is closed on ``close()``, when it
    is garbage collected, at interpreter exit, and, when this process ends
    without any of those (a crash, ``os._exit``, SIGKILL, a signal without
    a handler), by the service itself (``mrldm serve --exit-with-parent``:
    it stops within 50 ms of its parent and releases its shared memory).
    Its standard error is kept in a temporary file when no ``log`` is
    given, so that a service that fails says why (:meth:`check`)."""

    def __init__(
        self,
        prefix: str,
        binary: str | None = None,
        config: str | None = None,
        capacity: int = 2048,
        wait_mode: str = "event",
        log: str | None = None,
    ) -> None:
        args = [
            mrldm_binary(binary),
            "serve",
            "--prefix",
            prefix,
            "--capacity",
            str(capacity),
            "--wait-mode",
            wait_mode,
        ]
        if config is not None:
            args += ["--config", config]
        args.append("--exit-with-parent")
        self.prefix = prefix
        _USED_PREFIXES.add(prefix)
        self.args = args
        # The service's log file, or None for no log.
        self.log: IO[str] | None = open(log, "w") if log else None
        # Without a log, the warnings and errors only, kept for check().
        self.errors: IO[bytes] | None = None if self.log is not None else tempfile.TemporaryFile()
        level = "info" if self.log is not None else "warn"
        env = dict(os.environ, RUST_LOG=os.environ.get("RUST_LOG", level))
        out: IO[str] | IO[bytes] | int = self.log if self.log is not None else subprocess.DEVNULL
        err = self.log if self.log is not None else self.errors
        self.proc = subprocess.Popen(args, stdout=out, stderr=err, env=env)
        self.closed = False
        _OPEN_SERVICES.add(self)

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass  # at interpreter exit, modules may already be gone

    def alive(self) -> bool:
        """Whether the service is still running."""
        return self.proc.poll() is None

    def reason(self) -> str:
        """The last lines the service wrote to its standard error (or its
        log), for a message."""
        try:
            if self.errors is not None:
                self.errors.seek(0)
                text = self.errors.read().decode(errors="replace")
            elif self.log is not None:
                self.log.flush()
                with open(self.log.name, errors="replace") as f:
                    text = f.read()
            else:
                return ""
        except (OSError, ValueError):
            return ""
        lines = [line for line in text.strip().splitlines() if line.strip()]
        return "\n".join(lines[-5:])

    def check(self) -> None:
        """Raises :class:`ServiceError`, with the service's own reason, when
        the service has exited."""
        code = self.proc.poll()
        if code is not None:
            why = self.reason()
            raise ServiceError(f"mrldm serve exited with status {code}" + (f": {why}" if why else ""))

    def close(self, timeout_s: float = 2.0) -> None:
        """Stops the service and waits for it: SIGTERM, then after
        ``timeout_s`` (a frozen service) SIGKILL, and then the shared memory
        it could not release itself is cleaned up. Closing twice is fine."""
        if getattr(self, "closed", True):
            return
        self.closed = True
        _OPEN_SERVICES.discard(self)
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        # Whatever way it ended: a killed or crashed service leaves its
        # files, and a clean one leaves the prefix's last file when a host
        # of this process closed while it was still alive (the host could
        # not remove a file the service used). Only dead nodes' files go,
        # and the last one only once no live process uses the prefix.
        cleanup_prefix(self.prefix)
        if self.log is not None:
            self.log.close()
        if self.errors is not None:
            self.errors.close()


def wait_for(host: Host, service: Service | None = None, timeout_s: float = 20.0) -> None:
    """Waits until ``host`` sees a service under its prefix."""
    end = time.monotonic() + timeout_s
    while not host.service_connected():
        if service is not None:
            service.check()
        if time.monotonic() >= end:
            raise ServiceError(f"no mrldm service answered under prefix {host.prefix!r} within {timeout_s:.0f} s")
        time.sleep(0.01)
