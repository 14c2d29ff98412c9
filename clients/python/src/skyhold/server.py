"""Starts the project's own server on a free loopback port, for tests,
examples and notebooks.

    with LocalServer() as server, Client(server.address) as client:
        ...

The binary is `binary`, else `$SKYHOLD_BIN`, else `<repo>/target/release/skyhold`,
built with `cargo build --release` in the repository when it is missing.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import grpc

from skyhold.channel import TlsLike, credentials

LISTENING = re.compile(r"^skyhold listening on (?P<host>\S+):(?P<port>\d+)\s*$")


def parse_listening(line: str) -> tuple[str, int] | None:
    """The (host, port) of the server's listening line: `skyhold listening on
    HOST:PORT`, or under `--log-format json` a JSON object whose `fields.addr`
    is HOST:PORT. None for any other line."""
    text = line.strip()
    if text.startswith("{"):
        try:
            record = json.loads(text)
            text = "skyhold listening on " + str(record["fields"]["addr"])
        except (ValueError, KeyError, TypeError):
            return None
    match = LISTENING.match(text)
    return (match["host"], int(match["port"])) if match else None

_HEALTH_CHECK = "/grpc.health.v1.Health/Check"
_SERVING = 1


class ServerError(RuntimeError):
    """The server could not be found, built or started."""


def find_repo_root(start: Path | None = None) -> Path | None:
    """The nearest ancestor holding the skyhold Cargo.toml: from `start`,
    `$SKYHOLD_REPO`, the working directory, then this file's location."""
    candidates: list[Path] = []
    if start is not None:
        candidates.append(Path(start))
    if os.environ.get("SKYHOLD_REPO"):
        candidates.append(Path(os.environ["SKYHOLD_REPO"]))
    candidates += [Path.cwd(), Path(__file__).resolve().parent]
    for candidate in candidates:
        for directory in (candidate.resolve(), *candidate.resolve().parents):
            manifest = directory / "Cargo.toml"
            if manifest.is_file() and re.search(r'(?m)^name\s*=\s*"skyhold"', manifest.read_text(errors="replace")):
                return directory
    return None


def find_binary(
    binary: os.PathLike[str] | str | None = None, *, repo_root: Path | None = None, build: bool = True
) -> Path:
    """The server executable, building it with cargo when allowed and needed."""
    if binary is not None:
        path = Path(binary)
    elif os.environ.get("SKYHOLD_BIN"):
        path = Path(os.environ["SKYHOLD_BIN"])
    else:
        root = find_repo_root(repo_root)
        if root is None:
            raise ServerError("no skyhold binary: set SKYHOLD_BIN or run inside the skyhold repository")
        path = root / "target" / "release" / "skyhold"
        if not path.exists():
            if not build:
                raise ServerError(f"{path} does not exist; run `cargo build --release` in {root}")
            print(f"building the skyhold server: cargo build --release in {root}", file=sys.stderr)
            result = subprocess.run(["cargo", "build", "--release"], cwd=root)
            if result.returncode != 0 or not path.exists():
                raise ServerError(f"`cargo build --release` in {root} failed (exit {result.returncode})")
    if not path.is_file() or not os.access(path, os.X_OK):
        raise ServerError(f"{path} is not an executable file")
    return path


def wait_serving(address: str, timeout: float, *, service: str = "", tls: TlsLike = None) -> None:
    """Polls grpc.health.v1 Check until `service` is SERVING or `timeout` passes.
    `tls` as for `Client` (a server with `--tls-cert` needs it; health needs no token).

    The messages are encoded by hand (HealthCheckRequest is field 1 = service,
    HealthCheckResponse field 1 = status) so the client needs no health package.
    """
    request = b"\x0a" + bytes([len(service)]) + service.encode() if service else b""
    deadline = time.monotonic() + timeout
    last = "no answer"
    creds = credentials(tls)
    channel = grpc.insecure_channel(address) if creds is None else grpc.secure_channel(address, creds)
    with channel:
        check: grpc.UnaryUnaryMultiCallable[bytes, bytes] = channel.unary_unary(
            _HEALTH_CHECK, request_serializer=None, response_deserializer=None
        )
        while time.monotonic() < deadline:
            try:
                response = check(request, timeout=min(1.0, max(0.05, deadline - time.monotonic())))
                status = response[1] if len(response) >= 2 and response[0] == 0x08 else 0
                if status == _SERVING:
                    return
                last = f"health status {status}"
            except grpc.RpcError as error:
                last = f"{error.code().name}: {error.details()}"
            time.sleep(0.05)
    raise ServerError(f"{address} not SERVING within {timeout} s ({last})")


class LocalServer:
    """The project's server on 127.0.0.1 and a free port, stopped (SIGTERM)
    on exit. `address` is "127.0.0.1:PORT" once started; the server's logs
    go to `log_path`.

    Args:
        binary: the executable (default: `$SKYHOLD_BIN`, else the repository's
            target/release/skyhold, built when missing).
        args: extra arguments after `serve --addr 127.0.0.1:PORT`.
        state_dir: where the server keeps its sessions (`--state-dir`); the
            default "" keeps them in memory, so that throwaway servers never
            share a directory. Ignored when `args` name `--state-dir`.
        port: the port to listen on (0: a free one); a server started again
            on the same port is found by the clients it had.
        startup_timeout: seconds to wait for the listening line and SERVING.
        repo_root: where to look for the repository.
        env: environment of the server (default: this process's).
        tls: how to reach a server started with `--tls-cert` (as for
            `Client`: a CA bundle path, `True`, or `grpc.ChannelCredentials`),
            to wait until it is SERVING.
    """

    def __init__(
        self,
        binary: os.PathLike[str] | str | None = None,
        *,
        args: Sequence[str] = (),
        startup_timeout: float = 30.0,
        repo_root: Path | None = None,
        env: dict[str, str] | None = None,
        build: bool = True,
        tls: TlsLike = None,
        state_dir: os.PathLike[str] | str = "",
        port: int = 0,
    ) -> None:
        self.binary = find_binary(binary, repo_root=repo_root, build=build)
        self.tls = tls
        self.args = list(args)
        if "--state-dir" not in self.args:
            self.args += ["--state-dir", str(state_dir)]
        self.requested_port = port
        self.startup_timeout = startup_timeout
        self.env = env
        self.process: subprocess.Popen[str] | None = None
        self.address: str | None = None
        self.port: int | None = None
        self._log = tempfile.NamedTemporaryFile(prefix="skyhold-server-", suffix=".log", delete=False)
        self.log_path = Path(self._log.name)

    def __enter__(self) -> LocalServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def __repr__(self) -> str:
        return f"LocalServer({self.address or 'not started'})"

    def log_tail(self, lines: int = 40) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def start(self) -> LocalServer:
        if self.process is not None:
            return self
        command = [str(self.binary), "serve", "--addr", f"127.0.0.1:{self.requested_port}", *self.args]
        self.process = subprocess.Popen(
            command,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._log,
            env=self.env,
            text=True,
        )
        found = threading.Event()
        lines: list[str] = []

        def read_stdout() -> None:
            # Keep draining after the listening line so the server never blocks on a full pipe.
            assert self.process is not None and self.process.stdout is not None
            for line in self.process.stdout:
                if self.address is None:
                    lines.append(line.rstrip("\n"))
                    listening = parse_listening(line)
                    if listening:
                        self.port = listening[1]
                        self.address = f"{listening[0]}:{self.port}"
                        found.set()
            found.set()

        threading.Thread(target=read_stdout, name="skyhold-server-stdout", daemon=True).start()
        started = time.monotonic()
        found.wait(self.startup_timeout)
        if self.address is None:
            code = self.process.poll()
            self.stop()
            if code is not None:
                state = f"exited with {code}"
            else:
                state = f"printed no listening line in {self.startup_timeout} s"
            raise ServerError(
                f"`{' '.join(command)}` {state}; stdout: {lines[-5:]}\nstderr tail:\n{self.log_tail()}"
            )
        try:
            wait_serving(
                self.address, max(1.0, self.startup_timeout - (time.monotonic() - started)), tls=self.tls
            )
        except ServerError as error:
            self.stop()
            raise ServerError(f"{error}\nstderr tail:\n{self.log_tail()}") from None
        return self

    def kill(self) -> int | None:
        """SIGKILL, as a crash: nothing is flushed; returns the exit code.
        `start()` runs the server again (on the same port and directory)."""
        process, self.process = self.process, None
        if process is None:
            return None
        process.kill()
        process.wait()
        self.address = None
        return process.returncode

    def terminate(self, timeout: float = 10.0) -> int | None:
        """Sends SIGTERM (a graceful drain), waits up to `timeout` (then
        SIGKILL); returns the exit code. `start()` runs the server again."""
        process, self.process = self.process, None
        if process is None:
            return None
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(timeout)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        self.address = None
        return process.returncode

    def stop(self, timeout: float = 10.0) -> int | None:
        """As `terminate`, for good: the log is closed."""
        code = self.terminate(timeout)
        self._log.close()
        return code
