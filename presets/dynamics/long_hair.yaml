pass: dynamics
description: "long hair strands: rooted to the scalp's pose, loose and lively toward the tips, a little give at the ends, kept out of the head and shoulders' colliders at any speed"
params: {stiffness: [0.5, 0.1], drag: 0.12, gravity: 0.6, hit_radius: 0.015,
         angle_limit: [40, 120], stretch: [0.0, 0.08], pin: [0.5, 0.0]}
