pass: dynamics
description: "hair strands: light and lively, soft at the tips, swings wide and settles in about a second"
params: {stiffness: [0.5, 0.2], drag: 0.1, gravity: 0.3, hit_radius: 0.01}
