"""The paper's Fig. 3 from Python: the exponent beta of v_ref2/v_inc2 ~ d_imp^-beta
against the impulse v_i, at probe distances d = 100 and 200 (twin separation)."""
import numpy as np

import gchain

impulses = [0.01, 0.1, 1.0, 3.0, 5.0, 10.0, 15.0]
sweep = gchain.scatter(impurity_depth=range(300, 1101, 200), probe_distance=[100, 200], impulse=impulses)
fits = gchain.fit(sweep)
r22 = np.array(fits["ratio"]) == "r22"
for d in (100, 200):
    rows = r22 & (fits["d"] == d)
    print(f"d = {d}: " + ", ".join(f"v_i {v:g}: beta {b:.3f} +- {e:.3f}"
                                   for v, b, e in zip(fits["v_i"][rows], fits["beta"][rows], fits["beta_error"][rows])))
try:
    import matplotlib.pyplot as plt
except ImportError:
    raise SystemExit("(install matplotlib to draw the figure)")
for d in (100, 200):
    rows = r22 & (fits["d"] == d)
    plt.errorbar(fits["v_i"][rows], fits["beta"][rows], fits["beta_error"][rows], marker="o", label=f"d = {d}")
plt.xscale("log")
plt.xlabel("impulse v_i")
plt.ylabel("beta (v_ref2/v_inc2 ~ d_imp^-beta)")
plt.legend()
plt.savefig("fig3.png", dpi=150)
print("wrote fig3.png")
