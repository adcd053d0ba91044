"""Key performance indicators of a joint-angle response."""

import numpy as np


def response_time(t, q, *, fraction=0.01, settled_fraction=0.1):
    """Per joint, the time after which |q_i - q_i,final| stays within `fraction` of
    |q_i(0) - q_i,final| (the paper's "response time to 1 % of the steady state").

    q is (N, n) sampled at times t (N,); q_i,final is the last sample. Where q_i starts at
    its final value the band is `fraction` of its largest deviation instead. A joint that
    has not stayed inside its band for at least the last `settled_fraction` of the run
    has not settled: NaN.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float).reshape(len(t), -1)
    deviation = np.abs(q - q[-1])
    scale = np.where(deviation[0] > 0, deviation[0], deviation.max(axis=0))
    inside = deviation <= fraction * scale
    # Index of the first sample of the final run of samples inside the band.
    last_outside = np.where(~inside.all(axis=0), len(t) - 1 - np.argmax(~inside[::-1], axis=0), -1)
    start = last_outside + 1
    t_settle = t[np.minimum(start, len(t) - 1)]
    settled = t[-1] - t_settle >= settled_fraction * (t[-1] - t[0])
    return np.where(settled, t_settle, np.nan)


def peak(q):
    """Per joint, the signed value of largest magnitude."""
    q = np.asarray(q, dtype=float)
    return q[np.abs(q).argmax(axis=0), np.arange(q.shape[1])]
