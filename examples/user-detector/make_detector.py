"""Write `from_python.json`: a user detector for eha-mc, standard library only.

The detector is the paper's full-order residual generator (eq. 10) on the reduced model
G(s) = k / (M s^2 + c s + k), with M(s) = (w_f / (s + w_f))^2:

    r = M(s) G^-1(s) y - M(s) u,    F_hat = -k r    (N, positive opposing motion away
                                                     from neutral, like F_aero)

so, with the common denominator s^2 + 2 w_f s + w_f^2,

    F_hat = -w_f^2 (M s^2 + c s + k) / (s + w_f)^2 * y  +  k w_f^2 / (s + w_f)^2 * u.

Realised in observable canonical form (one A and C for both inputs; y and u in metres) and
written as a continuous filter: eha-mc discretises it by zero-order hold at the campaign's
T_s. Run:  python3 make_detector.py
"""

import json
import math

# Design model: the reduced plant at the paper's parameters (spec section 2).
M, C, K = 100.0, 26914.0, 265570.0  # kg, N s/m, N/m
W_F = 20.0  # rad/s, the filter's bandwidth (the first-order generator's K_f)

a1, a0 = 2.0 * W_F, W_F**2  # s^2 + a1 s + a0


def observable(b2, b1, b0):
    """B column and D entry of (b2 s^2 + b1 s + b0) / (s^2 + a1 s + a0)."""
    return [b1 - b2 * a1, b0 - b2 * a0], b2


b_y, d_y = observable(-W_F**2 * M, -W_F**2 * C, -W_F**2 * K)
b_u, d_u = observable(0.0, 0.0, K * W_F**2)

detector = {
    "time": "continuous",
    "a": [[-a1, 1.0], [-a0, 0.0]],
    "b": [[b_y[0], b_u[0]], [b_y[1], b_u[1]]],  # columns: y, then u
    "c": [[1.0, 0.0]],
    "d": [[d_y, d_u]],
}
with open("from_python.json", "w") as f:
    json.dump(detector, f, indent=2)

# The inline detector of campaign.toml: the first-order generator (eq. 11) at half the
# bandwidth, K_f = 10 1/s, discretised exactly at T_s = 1 ms.
T_S, K_F = 1e-3, 10.0
a = math.exp(-K_F * T_S)
print("[detectors.lowpass]")
print('time = "discrete"')
print(f"a = [[{a!r}]]")
print(f"b = [[{1.0 - a!r}, {-(1.0 - a)!r}]]")
print(f"c = [[{-K!r}]]")
print("d = [[0.0, 0.0]]")
