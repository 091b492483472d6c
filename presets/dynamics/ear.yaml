pass: dynamics
description: "ears, antennae: stiff and quick, a short flop on fast turns and landings"
params: {stiffness: 3.0, drag: 0.4, gravity: 0.05, hit_radius: 0.01}
