pass: smooth
description: "light: takes out frame-to-frame jitter (1-2 frame noise) and keeps fast hits"
params:
  width: 1.0
