pass: msd
description: "body, arm: close to critically damped, k/m = 0.032 (paper Table 2)"
params: {k: 0.08, m: 2.5, d: 0.40}
