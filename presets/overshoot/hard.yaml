pass: overshoot
description: "impacts, punches: big overshoot that dies fast (paper Table 1)"
params: {strength: 0.35, frames: 2, decay: 0.80}
