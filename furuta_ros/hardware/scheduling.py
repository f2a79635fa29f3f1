"""
How a process asks the kernel for a real-time loop: SCHED_FIFO and a core of its own.

The driver's exchange loop asks for both (``realtime_priority``, ``cpu_affinity``), as
ros2_control_node does for its control thread (``thread_priority``, ``cpu_affinity``); the fake
device can be pinned too. Each call returns (done, message), and a refusal is not an error: the
loop runs on with normal scheduling and says so on /diagnostics.
"""

import os


def set_realtime_priority(priority):
    """
    Run the calling thread (and threads it starts later) under SCHED_FIFO at ``priority``.

    :return: (done, message); ``priority`` 0 leaves the scheduling alone.
    """
    if priority <= 0:
        return False, 'normal scheduling'
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as error:
        return False, (f'realtime priority {priority} refused ({error}): normal scheduling '
                       '(docs/hardware.md: permissions)')
    return True, f'SCHED_FIFO, priority {priority}'


def drop_realtime_priority() -> str:
    """
    Return the calling thread to normal scheduling (SCHED_OTHER); return the policy it had.

    For a real-time loop that has ended: what its process does next (report, exit, the
    interpreter's teardown) must not hold its core at SCHED_FIFO over the threads it shares it
    with, a fake device's loop at a lower priority among them.
    """
    had = 'SCHED_FIFO' if os.sched_getscheduler(0) == os.SCHED_FIFO else 'normal scheduling'
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass  # already normal, or not Linux
    return had


def set_cpu_affinity(cpu):
    """
    Pin every thread of the calling process, and those it starts later, to core ``cpu``.

    As ros2_control_node's ``cpu_affinity``: a loop kept on one core is not migrated, and it
    can be given a core of its own (``isolcpus``). A negative ``cpu`` leaves the affinity alone.

    :return: (done, message).
    """
    if cpu < 0:
        return False, 'any'
    try:
        for thread in os.listdir('/proc/self/task'):
            os.sched_setaffinity(int(thread), {cpu})
    except (AttributeError, OSError) as error:
        return False, f'cpu {cpu} refused ({error}): any'
    return True, str(cpu)
