"""
Loop-timing statistics from preallocated samples (the pendulum_control demo's approach).

The plant loop records one sample per cycle into fixed arrays (no allocation on the 1 kHz path)
and a summary is computed off that path. A cycle *overruns* when it starts later than its
absolute deadline by more than one period (a whole tick missed); it is *served* when the command
answering the previous state arrived before the cycle started.
"""

import numpy as np


class LoopStats:
    """
    Timing samples of the last ``capacity`` cycles.

    :param period_s: the nominal period.
    :param capacity: how many cycles a summary covers at most (a window, not the whole run).
    """

    def __init__(self, period_s, capacity=1000):
        self.period_s = float(period_s)
        self.capacity = int(capacity)
        self._periods = np.zeros(self.capacity)
        self._lateness = np.zeros(self.capacity)
        self._served = np.zeros(self.capacity, dtype=bool)
        self._age = np.zeros(self.capacity)
        self.reset()

    def reset(self):
        """Forget every sample (a new window)."""
        self._count = 0
        self.total_cycles = 0
        self.total_overruns = 0

    def record(self, period_s, lateness_s, served, command_age_s):
        """Record one cycle: measured period, lateness against its deadline, served, age."""
        i = self._count % self.capacity
        self._periods[i] = period_s
        self._lateness[i] = lateness_s
        self._served[i] = served
        self._age[i] = command_age_s
        self._count += 1
        self.total_cycles += 1
        if lateness_s > self.period_s:
            self.total_overruns += 1

    def summary(self):
        """Return the statistics of the samples held, as a dict of floats (empty if none)."""
        n = min(self._count, self.capacity)
        if n == 0:
            return {}
        periods, late = self._periods[:n], self._lateness[:n]
        return {
            'cycles': float(n),
            'period_mean_s': float(np.mean(periods)),
            'period_std_s': float(np.std(periods)),
            'period_min_s': float(np.min(periods)),
            'period_max_s': float(np.max(periods)),
            'lateness_max_s': float(np.max(late)),
            'overruns': float(np.count_nonzero(late > self.period_s)),
            'served_fraction': float(np.mean(self._served[:n])),
            'command_age_max_s': float(np.max(self._age[:n])),
            'total_cycles': float(self.total_cycles),
            'total_overruns': float(self.total_overruns),
        }

    def window_reset(self):
        """Start a new summary window, keeping the run totals."""
        self._count = 0


class LatencyHistogram:
    """
    Run-wide latency distribution in fixed bins: O(1) to record, exact to one bin.

    :param bin_s: bin width (1 us default); ``max_s``: the last bin collects everything above.
    """

    def __init__(self, bin_s=1e-6, max_s=0.1):
        self.bin_s = float(bin_s)
        self.counts = np.zeros(int(round(max_s / bin_s)) + 1, dtype=np.int64)
        self.count = 0
        self.max_s = 0.0

    def record(self, latency_s):
        """Add one latency sample (s)."""
        index = min(max(int(latency_s / self.bin_s), 0), self.counts.size - 1)
        self.counts[index] += 1
        self.count += 1
        if latency_s > self.max_s:
            self.max_s = latency_s

    def percentile(self, q):
        """Return the q-th percentile, q in [0, 100], as the upper edge of its bin, or None."""
        if self.count == 0:
            return None
        rank = max(int(np.ceil(q / 100.0 * self.count)), 1)
        index = int(np.searchsorted(np.cumsum(self.counts), rank))
        return (index + 1) * self.bin_s
