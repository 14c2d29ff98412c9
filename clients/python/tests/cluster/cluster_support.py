"""A replica set on loopback for the cluster tests: replicas of the
project's server sharing their sessions through a real redis-server, behind
nginx running deploy/nginx/skyhold.conf itself with loopback ports in place
of the replicas' names.

nginx runs as the current user from a prefix directory of its own (`-p`),
in the foreground (`daemon off`), with its pid file, error log and
temporary files in that directory: nothing of the machine's nginx is used.
"""

from __future__ import annotations

import grp
import os
import pwd
import re
import shutil
import socket
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

from skyhold import LocalServer
from skyhold.server import find_repo_root

REPO = find_repo_root()
assert REPO is not None, "the cluster tests run inside the skyhold repository"
NGINX_CONF = REPO / "deploy" / "nginx" / "skyhold.conf"

# The deploy file's `server NAME:PORT ...;` lines in its upstream, and its listen line.
_SERVER_LINE = re.compile(r"(?m)^(\s*server\s+)\S+:\d+(.*;)$")
_LISTEN_LINE = re.compile(r"(?m)^(\s*listen\s+)\d+(.*;)$")


def upstream_config(replica_ports: list[int], listen_port: int) -> str:
    """deploy/nginx/skyhold.conf with the replicas on loopback ports."""
    text = NGINX_CONF.read_text()
    servers = _SERVER_LINE.findall(text)
    if len(servers) != len(replica_ports):
        raise ValueError(f"{NGINX_CONF} names {len(servers)} replicas, the test runs {len(replica_ports)}")
    ports = iter(replica_ports)
    text = _SERVER_LINE.sub(lambda m: f"{m[1]}127.0.0.1:{next(ports)}{m[2]}", text)
    text, listens = _LISTEN_LINE.subn(lambda m: f"{m[1]}127.0.0.1:{listen_port}{m[2]}", text)
    if listens != 1:
        raise ValueError(f"{NGINX_CONF} has {listens} listen lines, the test expects one")
    return text


def wait_listening(
    what: str, process: subprocess.Popen[bytes], port: int, timeout: float, log: Callable[[], str]
) -> None:
    """Waits until `process` accepts connections on 127.0.0.1:`port`; fails
    with `log()` if it exits or does not within `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"{what} exited with {process.returncode}:\n{log()}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return
        except OSError:
            time.sleep(0.05)
    raise RuntimeError(f"{what} not listening on 127.0.0.1:{port} within {timeout} s:\n{log()}")


class Nginx:
    """nginx over `replica_ports`, listening on 127.0.0.1:`port`."""

    def __init__(self, prefix: Path, replica_ports: list[int], port: int) -> None:
        binary = shutil.which("nginx") or ("/usr/sbin/nginx" if os.access("/usr/sbin/nginx", os.X_OK) else None)
        if binary is None:
            raise RuntimeError("nginx is not installed (Debian: apt-get install nginx; .ci/run installs it)")
        self.binary = binary
        self.prefix = prefix
        self.port = port
        self.address = f"127.0.0.1:{port}"
        self.error_log = prefix / "error.log"
        self.process: subprocess.Popen[bytes] | None = None
        prefix.mkdir(parents=True, exist_ok=True)
        (prefix / "skyhold.conf").write_text(upstream_config(replica_ports, port))
        # Workers run as the master's user: as root, nginx would switch them
        # to `nobody`, who cannot write this directory.
        user = ""
        if os.geteuid() == 0:
            user = f"user {pwd.getpwuid(os.geteuid()).pw_name} {grp.getgrgid(os.getegid()).gr_name};"
        temp = "\n".join(
            f"    {kind}_temp_path {prefix / kind};" for kind in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi")
        )
        (prefix / "nginx.conf").write_text(
            f"""{user}
daemon off;
worker_processes 1;
pid {prefix / "nginx.pid"};
error_log {self.error_log} warn;
events {{ worker_connections 4096; }}
http {{
    access_log off;
{temp}
    include {prefix / "skyhold.conf"};
}}
"""
        )

    def _command(self, *extra: str) -> list[str]:
        return [self.binary, "-p", str(self.prefix), "-e", str(self.error_log), "-c", "nginx.conf", *extra]

    def check(self) -> str:
        """`nginx -t` on the configuration: the deploy file must load."""
        result = subprocess.run(self._command("-t"), capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"nginx -t refused the configuration:\n{result.stderr}")
        return result.stderr

    def start(self, timeout: float = 10.0) -> Nginx:
        self.check()
        self.process = subprocess.Popen(self._command(), stdin=subprocess.DEVNULL)
        wait_listening("nginx", self.process, self.port, timeout, self.log_tail)
        return self

    def log_tail(self, lines: int = 20) -> str:
        try:
            return "\n".join(self.error_log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()  # SIGTERM: nginx's fast shutdown
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.process = None


class Redis:
    """redis-server on 127.0.0.1:`port`, persisting nothing, from a
    directory of its own (Debian's redis-server; .ci/run installs it)."""

    def __init__(self, root: Path, port: int) -> None:
        binary = shutil.which("redis-server")
        if binary is None:
            raise RuntimeError("redis-server is not installed (Debian: apt-get install redis-server)")
        root.mkdir(parents=True, exist_ok=True)
        self.command = [binary, "--bind", "127.0.0.1", "--port", str(port), "--save", "", "--appendonly", "no", "--dir", str(root)]
        self.port = port
        self.url = f"redis://127.0.0.1:{port}/0"
        self.process: subprocess.Popen[bytes] | None = None

    def start(self, timeout: float = 10.0) -> Redis:
        self.process = subprocess.Popen(self.command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        wait_listening("redis-server", self.process, self.port, timeout, lambda: "")
        return self

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self.process = None


def replica(redis: Redis, name: str, port: int) -> LocalServer:
    """A replica of the set sharing `redis`. Commits lag by seconds and
    checkpoints come every 25 steps, so that a SIGKILL loses steps it had
    answered, which only the clients' replay restores; a drain takes half
    a second of NOT_SERVING and a second of grace."""
    args = [
        "--state-url", redis.url,
        "--replica-name", name,
        "--commit-interval", "2s",
        "--checkpoint-every", "25",
        "--drain-delay", "500ms",
        "--grace-period", "1s",
    ]  # fmt: skip
    return LocalServer(args=args, port=port)
