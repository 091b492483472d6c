pass: dynamics
description: "cape strip, ribbon, sash: hangs under gravity, flows behind the motion, slow to settle"
params: {stiffness: [0.25, 0.08], drag: 0.08, gravity: 0.8, hit_radius: 0.02}
