"""What the benchmark scripts record of the machine they ran on."""


def cpu_model():
    """The CPU's model name (Linux /proc/cpuinfo; None elsewhere): timings differ from one CPU to another."""
    try:
        with open("/proc/cpuinfo") as f:
            return next((l.split(":", 1)[1].strip() for l in f if l.startswith("model name")), None)
    except OSError:
        return None
