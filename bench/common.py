"""What the benchmark scripts share: the machine they ran on, running commands, free ports,
CPU time. Each script imports what it uses from here (`from common import run`)."""
import resource
import socket
import subprocess
import sys


def cpu_model():
    """The CPU's model name (Linux /proc/cpuinfo; None elsewhere): timings differ from one CPU to another."""
    try:
        with open("/proc/cpuinfo") as f:
            return next((l.split(":", 1)[1].strip() for l in f if l.startswith("model name")), None)
    except OSError:
        return None


def run(cmd, log=None, quiet=False, **kw):
    """Runs `cmd` (any values, turned into strings), echoed to stderr unless `quiet` and appended
    to the list `log` where one is given; its stdout, or CalledProcessError on a failure."""
    cmd = list(map(str, cmd))
    if log is not None:
        log.append(" ".join(cmd))
    if not quiet:
        print("+", " ".join(cmd), file=sys.stderr)
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw).stdout


def free_port():
    """A TCP port on the loopback interface that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cpu_self():
    """CPU seconds (user + system) of this process so far."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def cpu_children():
    """CPU seconds (user + system) of this process's waited-for children so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def mean_by_key(rows, keys):
    """The mean of each of `keys` over the dicts `rows`."""
    return {k: sum(r[k] for r in rows) / len(rows) for k in keys}
