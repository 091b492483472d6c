pass: dynamics
description: "animal tail: firm at the base, loose at the tip, a whip that trails the hips by a few frames"
params: {stiffness: [0.8, 0.3], drag: 0.15, gravity: 0.1, hit_radius: 0.02}
