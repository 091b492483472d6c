pass: smooth
description: "mocap: optical or inertial capture noise before a spring; softens motion faster than ~4 frames"
params:
  width: 2.0
