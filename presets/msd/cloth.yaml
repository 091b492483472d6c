pass: msd
description: "cloth, cape: moderate damping, k/m = 0.08 (paper Table 2)"
params: {k: 0.12, m: 1.5, d: 0.30}
