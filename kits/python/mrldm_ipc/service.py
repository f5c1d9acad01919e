"""Finding or starting ``mrldm serve`` for a host (the SUMO host, the
highway-env integration), and the service's profile names."""

import os
import shutil
import signal
import subprocess
import time
import tomllib
from typing import IO

from .host import Host

# The built-in profiles, in the service's order (mrldm_model::profile::BUILTIN).
BUILTIN_PROFILES = ["default", "polite", "cooperative", "aggressive", "passive"]


class ServiceError(Exception):
    """The service could not be found, started or reached."""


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
    """The ``mrldm`` executable: ``explicit``, ``$MRLDM_BIN``, ``mrldm`` on
    the PATH, or a build of this repository (release before debug)."""
    for candidate in (explicit, os.environ.get("MRLDM_BIN"), shutil.which("mrldm")):
        if candidate:
            return candidate
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
    for build in ("release", "debug"):
        path = os.path.join(root, "target", build, "mrldm")
        if os.path.exists(path):
            return path
    raise ServiceError("no mrldm executable: build it (cargo build --release), put it on PATH or set MRLDM_BIN")


class Service:
    """A ``mrldm serve`` this process started; stopped with SIGTERM on close."""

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
        # The service's log file, or None for no log.
        self.log: IO[str] | None = open(log, "w") if log else None
        env = dict(os.environ, RUST_LOG=os.environ.get("RUST_LOG", "info"))
        out = self.log if self.log is not None else subprocess.DEVNULL
        self.proc = subprocess.Popen(args, stdout=out, stderr=out, env=env)

    def check(self) -> None:
        """Raises when the service has exited."""
        code = self.proc.poll()
        if code is not None:
            raise ServiceError(f"mrldm serve exited with status {code}")

    def close(self, timeout_s: float = 10.0) -> None:
        """Stops the service and waits for it (it releases its shared memory)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.log is not None:
            self.log.close()


def wait_for(host: Host, service: Service | None = None, timeout_s: float = 20.0) -> None:
    """Waits until ``host`` sees a service under its prefix."""
    end = time.monotonic() + timeout_s
    while not host.service_connected():
        if service is not None:
            service.check()
        if time.monotonic() >= end:
            raise ServiceError(f"no mrldm service answered under prefix {host.prefix!r} within {timeout_s:.0f} s")
        time.sleep(0.01)
