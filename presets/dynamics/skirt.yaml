pass: dynamics
description: "skirt panels against the legs: the waist follows the hips' keys, the hem swings and is kept out of the legs' colliders at any speed, never flipping up past 70 degrees"
params: {stiffness: [0.8, 0.3], drag: 0.25, gravity: 1.0, hit_radius: 0.02,
         angle_limit: [30, 70], stretch: [0.0, 0.05], pin: [0.4, 0.0]}
