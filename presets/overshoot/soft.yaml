pass: overshoot
description: "hair, tail, cloth: gentle bounce, long slow settling (paper Table 1)"
params: {strength: 0.08, frames: 4, decay: 0.30}
