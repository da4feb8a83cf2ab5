"""The polynomials of the learned leaves' sin/cos kernel (treespec/backend/templates/sincos.c.in).

On |r| <= pi/4, sin r = r + r^3 S(r^2) and cos r = 1 - r^2/2 + r^4 C(r^2), with S and C
of degree 5 (sin of degree 13, cos of degree 14 in r). Each is fitted by least squares on
the absolute error at 200 Chebyshev nodes in u = r^2 on [0, (pi/4)^2], in 50-digit
arithmetic (mpmath), then rounded to double; the script prints the coefficients and the
largest error of the double-precision Horner evaluation against mpmath on 4001 points.
Usage: python tools/fit_sincos.py
"""

from __future__ import annotations

import mpmath as mp
import numpy as np

mp.mp.dps = 50
R = mp.pi / 4
NODES = 200
TERMS = 6


def fit(target, scale) -> list[float]:
    """c minimising sum_u (target(r) - scale(r) sum_j c_j u^j)^2 over the nodes, r = sqrt(u)."""
    us = [R**2 * (1 + mp.cos(mp.pi * (k + 0.5) / NODES)) / 2 for k in range(NODES)]
    A = mp.matrix([[scale(mp.sqrt(u)) * u**j for j in range(TERMS)] for u in us])
    b = mp.matrix([target(mp.sqrt(u)) for u in us])
    c = mp.lu_solve(A.T * A, A.T * b)
    return [float(c[j]) for j in range(TERMS)]


def horner(c: list[float], u: float) -> float:
    p = 0.0
    for cj in reversed(c):
        p = p * u + cj
    return p


def main() -> None:
    s = fit(lambda r: mp.sin(r) - r, lambda r: r**3)
    c = fit(lambda r: mp.cos(r) - 1 + r**2 / 2, lambda r: r**4)
    xs = np.linspace(-float(R), float(R), 4001)
    err_s = max(abs(float(mp.sin(mp.mpf(x)) - (x + x * (x * x) * horner(s, x * x)))) for x in xs)
    err_c = max(abs(float(mp.cos(mp.mpf(x)) - (1.0 + x * x * (-0.5 + x * x * horner(c, x * x)))))
                for x in xs)
    print("S:", ", ".join(f"{v:.16e}" for v in s))
    print("C:", ", ".join(f"{v:.16e}" for v in c))
    print(f"largest error in double: sin {err_s:.2e}, cos {err_c:.2e}")


if __name__ == "__main__":
    main()
