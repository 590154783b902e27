#!/usr/bin/env python3
"""The rational fit of the real-space Ewald force used by the mixed-precision pair kernels
(`EWALD_FORCE_NUMERATOR` and `EWALD_FORCE_DENOMINATOR` in engine/md/src/pair_kernels.rs).

With z = alpha r the force over r of q_i q_j erfc(alpha r)/r is q_i q_j [1/r^3 - alpha^3 h(z)],
h(z) = (erf z - (2/sqrt(pi)) z exp(-z^2)) / z^3, smooth and even in z. h is fitted as N(w)/D(w),
w = z^2, N of degree 7 and D of degree 6 with D(0) = 1, on z in [0, 5.5] (every Ewald tolerance
down to erfc(alpha r_c) = 1e-14), minimising the largest relative error: Loeb's linearisation
(N - h D, weighted by 1/(h D_previous)) with Lawson's reweighting towards the minimax solution.

    python3 engine/md/fits/ewald_force.py      # numpy only; prints the error and the f32 coefficients
"""
import math

import numpy as np

SQRT_PI = math.sqrt(math.pi)
Z_MAX = 5.5
NUMERATOR_DEGREE, DENOMINATOR_DEGREE = 7, 6


def h(z):
    """(erf z - (2/sqrt(pi)) z exp(-z^2)) / z^3; its series below z = 0.3 (cancellation)."""
    if z < 0.3:
        total, n = 0.0, 1
        while True:
            term = (-1) ** (n + 1) * z ** (2 * n - 2) * 2 * n / ((2 * n + 1) * math.factorial(n))
            total += term
            if abs(term) < 1e-18:
                return 2 / SQRT_PI * total
            n += 1
    return (math.erf(z) - 2 / SQRT_PI * z * math.exp(-z * z)) / z**3


def fit(z_max, numerator_degree, denominator_degree, iterations=300, nodes=4000):
    w_max = z_max * z_max
    k = np.arange(nodes)
    w = w_max * (1 - np.cos(np.pi * (k + 0.5) / nodes)) / 2  # Chebyshev nodes in w
    target = np.array([h(math.sqrt(x)) for x in w])
    s = w / w_max  # scaled variable: a well-conditioned least-squares problem
    weights, previous_denominator = np.ones(nodes), np.ones(nodes)
    powers_n = np.vstack([s**i for i in range(numerator_degree + 1)]).T
    powers_d = np.vstack([s**i for i in range(1, denominator_degree + 1)]).T
    for _ in range(iterations):
        a = np.hstack([powers_n, -target[:, None] * powers_d])
        scale = np.sqrt(weights) / (target * previous_denominator)
        c, *_ = np.linalg.lstsq(a * scale[:, None], target * scale, rcond=None)
        numerator = powers_n @ c[: numerator_degree + 1]
        denominator = 1 + powers_d @ c[numerator_degree + 1 :]
        error = numerator / denominator / target - 1
        previous_denominator = denominator
        weights = weights * np.abs(error)
        weights /= weights.sum()
    n = [c[i] / w_max**i for i in range(numerator_degree + 1)]
    d = [1.0] + [c[numerator_degree + i] / w_max**i for i in range(1, denominator_degree + 1)]
    return n, d, np.abs(error).max()


def main():
    n, d, error = fit(Z_MAX, NUMERATOR_DEGREE, DENOMINATOR_DEGREE)
    n32, d32 = np.array(n, dtype=np.float32), np.array(d, dtype=np.float32)
    z = np.linspace(1e-3, Z_MAX, 4001)
    w = z * z
    approx = np.polyval(n32[::-1].astype(float), w) / np.polyval(d32[::-1].astype(float), w)
    error32 = np.abs(approx / np.array([h(x) for x in z]) - 1).max()
    print(f"h(z) on [0, {Z_MAX}]: fit {error:.2e}, with f32 coefficients {error32:.2e}")
    print("numerator:  ", ", ".join(f"{x:.8e}" for x in n32))
    print("denominator:", ", ".join(f"{x:.8e}" for x in d32), "(pair_kernels.rs pads it with a zero)")


if __name__ == "__main__":
    main()
