pass: dynamics
description: "bag strap, heavy braid, chain: droops, moves late and little, no bounce"
params: {stiffness: 0.4, drag: 0.6, gravity: 1.2, hit_radius: 0.03}
