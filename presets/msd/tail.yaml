pass: msd
description: "tail, fin: k/m = 0.15 (paper Table 2)"
params: {k: 0.15, m: 1.0, d: 0.25}
