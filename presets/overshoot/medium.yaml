pass: overshoot
description: "arms, body: moderate bounce and damping (paper Table 1)"
params: {strength: 0.15, frames: 3, decay: 0.50}
