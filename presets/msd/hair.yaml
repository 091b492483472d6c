pass: msd
description: "hair, tail strands: underdamped, k/m = 0.40 (paper Table 2)"
params: {k: 0.20, m: 0.5, d: 0.15}
